"""The schema of ``run.json`` as a report reads it: every key it uses, with its type and range.

A run directory may come from another machine or another person, so what the report takes
from ``run.json`` is validated here before any of it is used; other keys are kept as they
are (``extra="allow"``). ``NaN`` statistics are written as ``null``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from commsnav.core.errors import DataError
from commsnav.core.mission.spec import NAME_PATTERN, ROBOT_ID_PATTERN

Finite = Annotated[float, Field(allow_inf_nan=False)]
Seconds = Annotated[float, Field(ge=0.0, le=1.0e7, allow_inf_nan=False)]
Share = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
Line = Annotated[str, Field(max_length=4096, pattern=NAME_PATTERN)]
RobotId = Annotated[str, Field(pattern=ROBOT_ID_PATTERN)]


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)


class MetaRobot(_Open):
    """A robot as run.json lists it."""

    id: RobotId
    role: Annotated[str, Field(max_length=32)] = "support"


class MetaFlow(_Open):
    """A flow as run.json lists it."""

    label: Annotated[str, Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_-]+$")]
    a_min: Annotated[float, Field(gt=0.0, le=1.0)]
    rate_unit: Literal["share of the stream", "frames per slot"] = "frames per slot"


class MetaFlowStatistics(_Open):
    """One flow's statistics in the outcome (``null`` where there were too few samples)."""

    flow: Annotated[str, Field(max_length=80)]
    a_min: Annotated[float, Field(gt=0.0, le=1.0)]
    mean_rate: Finite | None = None
    min_rate: Finite | None = None
    time_below: Seconds
    fraction_above: Share | None = None


class MetaOutcome(_Open):
    """How the trial ended (docs/run-format.md)."""

    task_done: bool
    time_to_goal: Seconds | None = None
    duration: Seconds
    collisions: Annotated[int, Field(ge=0)]
    sensing_distance: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    flows: list[MetaFlowStatistics]
    below_near: dict[str, dict[str, Seconds]] | None = None


Count = Annotated[int, Field(ge=0, le=10**12)]


class MetaCounters(_Open):
    """One robot's medium counters (docs/run-format.md)."""

    data_slots: Count = 0
    control_slots: Count = 0
    deferred: Count = 0
    collisions: Count = 0
    control_dropped: Count = 0


class MetaMedium(_Open):
    """The simulated medium's settings and counters (only the counters are read)."""

    counters: dict[RobotId, MetaCounters] | None = None


class RunMeta(_Open):
    """What a report reads from run.json."""

    system: Annotated[str, Field(min_length=1, max_length=64, pattern=NAME_PATTERN)]
    trial: Annotated[int, Field(ge=0, le=1_000_000)] = 0
    window: Annotated[float, Field(gt=0.0, le=600.0)] = 2.0
    robots: list[MetaRobot] = Field(min_length=1, max_length=64)
    flows: list[MetaFlow] = Field(min_length=1, max_length=64)
    task_robot: RobotId
    status: Line | None = None
    mission: Line | None = None
    mission_file: Line | None = None
    mission_digest: Line | None = None
    events: list[dict[str, Any]] = Field(default_factory=list)
    outcome: MetaOutcome | None = None
    final_t: Seconds | None = None
    final_formation: list[tuple[Finite, Finite]] | None = None
    final_alpha: list[list[list[Finite]]] | None = None
    medium: MetaMedium | None = None

    @model_validator(mode="after")
    def _consistent(self) -> RunMeta:
        ids = [r.id for r in self.robots]
        if len(set(ids)) != len(ids):
            raise ValueError("robot ids are not unique")
        if self.task_robot not in ids:
            raise ValueError(f"task_robot {self.task_robot!r} is not one of the robots")
        labels = [f.label for f in self.flows]
        if len(set(labels)) != len(labels):
            raise ValueError("flow labels are not unique")
        if self.final_formation is not None and len(self.final_formation) != len(ids):
            raise ValueError("final_formation must have one [x, y] per robot")
        n, k = len(ids), len(labels)
        alpha = self.final_alpha
        if alpha is not None and (len(alpha) != n or any(len(row) != n for row in alpha)
                                  or any(len(cell) != k for row in alpha for cell in row)):
            raise ValueError(f"final_alpha must have shape (N={n}, N={n}, K={k}): robots x robots x flows")
        return self


def check_meta(data: Any, path: Any) -> dict[str, Any]:
    """Validate run.json content; return it as a dict (unknown keys kept).

    Raises:
        DataError: naming the first key that is missing or of the wrong type or range.
    """
    if not isinstance(data, dict):
        raise DataError(path, 0, f"expected a JSON object, got {type(data).__name__}")
    try:
        RunMeta.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "(top)"
        given = err.get("input")
        shown = "" if isinstance(given, dict | list) or given is None else f", got {given!r}"[:80]
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] == "missing":
            raise DataError(path, 0, f"key '{where}' missing") from None
        if not err["loc"]:
            raise DataError(path, 0, msg) from None
        raise DataError(path, 0, f"key '{where}': {msg}{shown}") from None
    return data
