"""The plan file: a frozen pydantic model, its plain-dict form and its JSON Schema.

``commsnav plan`` writes it as ``plan.json``; ``simulate`` and ``deploy`` read it back with
:meth:`Plan.from_dict`. Arrays are nested lists (JSON has no arrays of shape); the ``*_array``
methods give numpy views. ``docs/plan-format.md`` documents every field.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from commsnav.core.arrays import FloatArray
from commsnav.core.errors import DataError

PLAN_FORMAT = "commsnav-plan"
PLAN_VERSION = 1


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PlanMission(_Frozen):
    """Which mission the plan is for."""

    name: str = Field(description="Mission name.")
    digest: str = Field(description="SHA-256 of the mission and map files planned with.")


class PlanRobot(_Frozen):
    """A robot, in index order (the order of every array's robot axis)."""

    id: str
    role: Literal["access_point", "support", "sensing"]
    radius: float = Field(gt=0.0, description="Footprint radius, m.")
    max_speed: float = Field(gt=0.0, description="Speed limit used for the times, m/s.")
    static: bool = Field(description="Never moves.")


class PlanChannel(_Frozen):
    """The channel model the routing was computed with."""

    model: str = Field(description="Channel model name (fink or polynomial).")
    params: dict[str, float | str] = Field(description="The mission's channel parameters.")


class PlanFlow(_Frozen):
    """An end-to-end flow (the order of alpha's last axis)."""

    source: str
    destination: str
    a_min: float = Field(gt=0.0, le=1.0)
    confidence: float = Field(gt=0.5, lt=1.0)


class PlanSettings(_Frozen):
    """Planner settings the plan was made with."""

    algorithm: Literal["rrtconnect", "rrtstar"]
    seed: int = Field(description="Seed of the planner's generator: same seed, same plan "
                      "when statistics.deadline_stages is empty.")
    time_limit: float = Field(gt=0.0, description="Seconds allowed for the whole plan.")
    margin: float = Field(description="Required routing slack s at every checked formation.")
    confidence: float = Field(description="Confidence the routing was solved with (eq. 4).")
    resolution: float = Field(gt=0.0, description="Routing check step along motions, m.")
    clearance: float = Field(ge=0.0, description="Distance kept to walls beyond the radius, m.")
    safe_distance: float = Field(gt=0.0, description="Minimum distance between robots, m.")
    waypoint_step: float = Field(gt=0.0, description="Largest move between waypoints, m.")


class PlanStatistics(_Frozen):
    """How the plan was found."""

    planning_time: float = Field(ge=0.0, description="Seconds, all stages.")
    chart_time: float = Field(ge=0.0, description="Seconds building the free-space charts.")
    goal_time: float = Field(ge=0.0, description="Seconds searching the goal formations.")
    rrt_time: float = Field(ge=0.0, description="Seconds in OMPL.")
    simplify_time: float = Field(ge=0.0, description="Seconds shortcutting the path.")
    goal_slack: float = Field(description="Routing slack of the best goal formation.")
    formations_checked: int = Field(ge=0, description="Formations tested for validity.")
    motions_checked: int = Field(ge=0, description="Straight motions tested.")
    routing_checks: int = Field(ge=0, description="Routing feasibility decisions.")
    routing_solves: int = Field(ge=0, description="SOCPs solved (goal search, undecided "
                                "checks, waypoints).")
    cheap_rejections: int = Field(ge=0, description="Checks decided infeasible without the SOCP "
                                  "(cut bound).")
    cheap_acceptances: int = Field(ge=0, description="Checks decided feasible without the SOCP "
                                   "(tree certificate, warm start).")
    path_length: float = Field(ge=0.0, description="Distance travelled by all robots, m.")
    raw_path_length: float = Field(ge=0.0, description="The same before shortcutting, m.")
    deadline_stages: list[str] = Field(
        default_factory=list, description="Stages that stopped on their deadline (goal, "
        "placement, rrt, shortcut); empty means the plan depends only on mission and seed.")


class PlanStations(_Frozen):
    """Stations of the support robots for one run of a patrol lap (or of the approach)."""

    legs: list[int] = Field(description="Legs of the lap the run touches (leg j: sequence[j] "
                            "to sequence[j + 1], the last one closing the lap); empty for the "
                            "approach.")
    positions: list[tuple[float, float]] = Field(description="(M, 2) station of every "
                                                 "robot of patrol.support, m.")
    slack: float = Field(description="Lowest routing slack over the run's route samples.")
    travel: float = Field(ge=0.0, description="Shortest-path metres the supports travel to "
                          "these stations.")
    start: float = Field(default=0.0, ge=0.0, description="Metres along the lap (the "
                         "approach) where the run begins: the patrol robot waits there while "
                         "the supports move to these stations.")
    end: float | None = Field(default=None, description="Metres along the lap (the approach) "
                              "where the run ends; null: at the end of its last leg.")


class PlanLeg(_Frozen):
    """One leg of one lap of a patrol, as waypoint indices."""

    origin: str = Field(description="Location the leg starts at.")
    target: str = Field(description="Location it ends at.")
    lap: int = Field(ge=0, description="Lap, from 0.")
    start: int = Field(ge=0, description="Waypoint at which the patrol robot is at origin.")
    end: int = Field(ge=0, description="Waypoint at which it reaches target.")


class PlanPatrol(_Frozen):
    """The patrol of a patrol plan: route, support stations, laps and legs."""

    robot: str = Field(description="The patrol robot.")
    sequence: list[str] = Field(min_length=2, description="Locations, in order.")
    laps: int = Field(ge=1)
    lap_length: float = Field(ge=0.0, description="Route length of one lap, m.")
    support: list[str] = Field(description="The support robots, in the order of positions.")
    fixed: bool = Field(description="One set of stations serves the whole patrol.")
    stations: list[PlanStations] = Field(min_length=1, description="Stations of the lap's "
                                         "runs, in order (one when fixed).")
    approach: list[PlanStations] = Field(default_factory=list, description="Stations of the "
                                         "approach's runs, in order; empty when the first "
                                         "stations of the lap serve the approach.")
    lap_starts: list[int] = Field(description="Waypoint at which each lap starts (the robot "
                                  "at sequence[0]), and the last waypoint (laps + 1 entries).")
    legs: list[PlanLeg] = Field(description="Every leg of every lap, in order.")
    samples: int = Field(ge=0, description="Route samples every placement was checked at.")
    candidates: int = Field(ge=0, description="Candidate stations considered.")
    placement_time: float = Field(ge=0.0, description="Seconds placing the stations.")


class Plan(_Frozen):
    """A plan: timed formations with the routing at each waypoint (W waypoints, N robots)."""

    format: Literal["commsnav-plan"] = "commsnav-plan"
    version: Literal[1] = 1
    mission: PlanMission
    robots: list[PlanRobot] = Field(min_length=2)
    channel: PlanChannel
    flows: list[PlanFlow] = Field(min_length=1)
    planner: PlanSettings
    times: list[float] = Field(min_length=1, description="tau_w (W,), seconds, tau_0 = 0.")
    formations: list[list[tuple[float, float]]] = Field(description="(W, N, 2) positions, m.")
    alpha: list[list[list[list[float]]]] = Field(description="(W, N, N, K) routing shares.")
    slack: list[float] = Field(description="(W,) routing slack s at each waypoint.")
    statistics: PlanStatistics
    patrol: PlanPatrol | None = Field(default=None, description="Patrol plans only.")

    @model_validator(mode="after")
    def _shapes(self) -> Plan:
        w, n, k = len(self.times), len(self.robots), len(self.flows)
        if any(not math.isfinite(t) for t in self.times) or self.times[0] != 0.0:
            raise ValueError("times must be finite and start at 0")
        if any(b < a for a, b in zip(self.times[:-1], self.times[1:], strict=True)):
            raise ValueError("times must not decrease")
        if len(self.formations) != w or any(len(f) != n for f in self.formations):
            raise ValueError(f"formations must have shape (W={w}, N={n}, 2)")
        if np.asarray(self.alpha, dtype=float).shape != (w, n, n, k):
            raise ValueError(f"alpha must have shape (W={w}, N={n}, N={n}, K={k})")
        if len(self.slack) != w:
            raise ValueError(f"slack must have W={w} entries")
        ids = {r.id for r in self.robots}
        for f in self.flows:
            if f.source not in ids or f.destination not in ids:
                raise ValueError(f"flow {f.source} -> {f.destination} names an unknown robot")
        if self.patrol is not None:
            marks = self.patrol.lap_starts + [i for g in self.patrol.legs for i in (g.start, g.end)]
            if any(i >= w for i in marks):
                raise ValueError(f"patrol waypoint indices must be below W={w}")
            if not {self.patrol.robot, *self.patrol.support} <= ids:
                raise ValueError("patrol names an unknown robot")
        return self

    @property
    def ids(self) -> tuple[str, ...]:
        """Robot ids in index order."""
        return tuple(r.id for r in self.robots)

    def times_array(self) -> FloatArray:
        """tau_w as (W,)."""
        return np.asarray(self.times, dtype=np.float64)

    def formations_array(self) -> FloatArray:
        """Formations as (W, N, 2)."""
        return np.asarray(self.formations, dtype=np.float64)

    def alpha_array(self) -> FloatArray:
        """Routing as (W, N, N, K)."""
        return np.asarray(self.alpha, dtype=np.float64)

    def slack_array(self) -> FloatArray:
        """Slack as (W,)."""
        return np.asarray(self.slack, dtype=np.float64)

    def waypoints_of(self, robot: str) -> FloatArray:
        """One robot's waypoints (W, 2)."""
        return self.formations_array()[:, self.ids.index(robot)]

    def to_dict(self) -> dict[str, Any]:
        """The plan as plain JSON-ready data."""
        return self.model_dump(mode="json", exclude_none=True)

    @classmethod
    def from_dict(cls, data: Any, source: str = "plan") -> Plan:
        """Validate plain data (e.g. a parsed plan.json) into a plan.

        Args:
            data: the parsed JSON.
            source: the file it came from, for the error message.

        Raises:
            DataError: the data is not a valid plan.
        """
        if not isinstance(data, dict):
            raise DataError(source, 0, "a plan must be a JSON object")
        if data.get("format") != PLAN_FORMAT:
            raise DataError(source, 0, f"not a plan file (expected format '{PLAN_FORMAT}')")
        if data.get("version") != PLAN_VERSION:
            raise DataError(source, 0, f"plan version {data.get('version')!r} is not supported "
                                       f"(this commsnav reads version {PLAN_VERSION})")
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            err = exc.errors()[0]
            where = ".".join(str(p) for p in err["loc"]) or "plan"
            raise DataError(source, 0, f"{where}: {err['msg']}") from None


def plan_schema() -> dict[str, Any]:
    """The JSON Schema of plan files."""
    schema = Plan.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "commsnav plan"
    return schema
