"""Patrol plans (paper section 5): support stations, deployment, then laps of the route.

The pipeline (:func:`plan_patrol`, called by :func:`commsnav.core.planner.plan_mission` for a
patrol task):

1. the route (:mod:`.patrol_route`): shortest collision-free paths through the sequence,
   the closing leg included, sampled every ``resolution`` metres;
2. the placement (:mod:`.placement`): fixed stations that serve every sample of the lap,
   with the least travel from the supports' starts; when none exists, stations per run of
   consecutive legs (the supports move between legs, the patrol robot waiting at the
   location), and when a leg cannot be served at all, :class:`InfeasibleError` naming the
   patrol location where the flow fails;
3. deployment: the support robots move to their first stations with the planner's RRT
   (straight moves when those are valid) while the patrol robot waits at its start, then the
   patrol robot drives the approach leg to the first location (if that shortest path is not
   valid with the supports at their stations, the RRT plans the patrol robot's approach);
4. the lap: the patrol robot along every leg, the supports static (or moving between runs);
   every leg segment is checked with :meth:`Validity.motion_ok`, exactly as the goal
   planner's motions, so the plan carries the same guarantees (docs/plan-format.md);
5. waypoints (1 m step, routing at each) of the deployment and of one lap; the lap is
   repeated for the mission's laps (every lap starts and ends with the same formation).

Pure: no printing, no files, randomness only from the generator passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.errors import PlanningError
from commsnav.core.mission import Mission
from commsnav.core.planner import placement as pl
from commsnav.core.planner import rrt, waypoints
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.patrol_route import PatrolRoute, patrol_route
from commsnav.core.planner.plan import PlanLeg, PlanPatrol, PlanStations
from commsnav.core.planner.validity import Validity, infeasible_error

Tick = Callable[[str], None]

PLACEMENT_SHARE = 0.5  # the placement may use this share of the time limit


@dataclass(frozen=True)
class PatrolOutcome:
    """What the patrol pipeline hands to the plan assembly.

    Attributes:
        waypoints: the timed waypoints of the whole deployment and every lap.
        patrol: the plan's ``patrol`` block.
        checkers: every validity checker used (for the statistics).
        times: seconds per stage: charts, placement, rrt, shortcut.
        slack: lowest placement slack over the route.
        path_length: metres travelled by all robots, every lap included.
        raw_path_length: the same before shortcutting the deployment.
    """

    waypoints: waypoints.Waypoints
    patrol: PlanPatrol
    checkers: tuple[Validity, ...]
    times: tuple[float, float, float, float]
    slack: float
    path_length: float
    raw_path_length: float


def place_supports(validity: Validity, route: PatrolRoute, team: rrt.TeamChart,
                   budget: Budget) -> pl.PlacementResult:
    """Fixed stations if possible, else stations per run of consecutive legs.

    Raises:
        InfeasibleError: a leg that no placement serves; the context names the patrol
            location (or the place on the route) where the flow fails.
    """
    mission = validity.mission
    support = tuple(i for i in mission.mobile if i != route.robot)
    if not support:
        return _no_support(validity, route)
    cand = pl.candidate_stations(validity, route, support, team)
    if not len(cand):
        raise PlanningError("patrol: no free space for the support robots' stations away "
                            "from the patrol route")
    search = pl.PlacementSearch(validity, route, support, cand, budget)
    search.budget = budget.share(0.5)  # half the time to find a fixed one
    n_legs = len(route.legs)
    origins = mission.starts[list(support)]
    fixed = search.search(tuple(range(n_legs)), origins, [])
    search.budget = budget
    runs: list[tuple[tuple[int, ...], tuple[int, ...]]] = []  # (legs, candidate per robot)
    if not isinstance(fixed, pl.Unserved):
        runs.append((tuple(range(n_legs)), fixed))
    j = 0 if not runs else n_legs
    while j < n_legs:  # no fixed placement: the longest runs of legs, one after the other
        best: tuple[int, ...] | None = None
        k = j
        while k < n_legs:
            got = search.search(tuple(range(j, k + 1)), origins, [] if best is None else [best])
            if isinstance(got, pl.Unserved):
                if best is None:
                    raise _unserved(validity, route, search, got)
                break
            best, k = got, k + 1
        assert best is not None
        runs.append((tuple(range(j, k)), best))
        origins, j = cand[list(best)], k
    return _result(search, route, support, runs, mission.starts[list(support)])


def _result(search: pl.PlacementSearch, route: PatrolRoute, support: tuple[int, ...],
            runs: list[tuple[tuple[int, ...], tuple[int, ...]]], starts: FloatArray
            ) -> pl.PlacementResult:
    out, origins = [], starts
    for legs, choice in runs:
        idx = np.flatnonzero(np.isin(route.sample_leg, legs)).astype(np.int64)
        stations = search.cand[list(choice)]
        slack = float(search.slacks(stations, idx).min())
        out.append(pl.Placement(stations, legs, slack, search.travel_of(choice, origins)))
        origins = stations
    return pl.PlacementResult(support, tuple(out), len(search.cand), search.evaluations,
                              len(route.samples))


def _no_support(validity: Validity, route: PatrolRoute) -> pl.PlacementResult:
    base = np.repeat(validity.mission.starts[None], len(route.samples), axis=0)
    base[:, route.robot] = route.samples
    for k, f in enumerate(base):
        result = validity.route(f)
        if not result.feasible:
            raise infeasible_error(validity, route.where(route.samples[k]), result)
    legs = tuple(range(len(route.legs)))
    return pl.PlacementResult((), (pl.Placement(np.zeros((0, 2)), legs, 0.0, 0.0),), 0, 0,
                              len(route.samples))


def _unserved(validity: Validity, route: PatrolRoute, search: pl.PlacementSearch,
              got: pl.Unserved) -> Exception:
    if got.timed_out:
        return PlanningError(f"patrol: no placement serving {route.where(route.samples[got.sample])}"
                             " found within the time limit; try a longer --time-limit")
    f = search.formations(got.stations, np.array([got.sample]))[0]
    return infeasible_error(validity, route.where(route.samples[got.sample]), validity.route(f))


def plan_patrol(mission: Mission, validity: Validity, gen: np.random.Generator,
                budget: Budget, algorithm: str, tick: Tick) -> PatrolOutcome:
    """The patrol pipeline of the module docstring.

    Args:
        mission: the mission (its task is a patrol).
        validity: the whole team's validity checker (start formation already checked).
        gen: the planner's generator.
        budget: the plan's time budget (its start is when planning began).
        algorithm: ``rrtconnect`` or ``rrtstar``.
        tick: progress callback, called with the stage name.
    """
    from commsnav.core.planner.pipeline import SHORTCUT_ATTEMPTS

    t0 = budget.start
    tick("charts")
    route = patrol_route(mission)
    starts = mission.starts
    roots = np.repeat(route.points[:1], len(mission.mobile), axis=0)
    team = rrt.team_chart(mission.map, starts, mission.mobile, validity.radius, roots)
    t_chart = budget.now()
    tick("placement")
    placed = place_supports(validity, route, team, budget.until(
        t0 + PLACEMENT_SHARE * budget.limit))
    t_place = budget.now()
    tick("rrt")
    sup, robot = list(placed.support), route.robot
    mover = Validity(mission, solver=validity.solver, movers=(robot,))
    checkers = [validity, mover]

    def at(stations: FloatArray, where: FloatArray) -> FloatArray:
        f = starts.copy()
        f[sup] = stations
        f[robot] = where
        return f

    def move(a: FloatArray, b: FloatArray) -> FloatArray:
        path, v = _move_supports(mission, validity, a, b, gen, budget, algorithm, tick)
        checkers.append(v)
        return path

    first = placed.placements[0].stations
    deploy = move(starts, at(first, starts[robot]))
    approach = _drive(mover, at(first, starts[robot]), route.approach)
    if approach is None:  # the shortest path is not valid: plan the approach with the RRT
        approach = move(deploy[-1], at(first, route.points[0]))
    prefix = np.concatenate([deploy, approach[1:]])
    lap, spans = _lap(route, placed, at, mover, move)
    t_rrt = budget.now()
    tick("shortcut")
    raw = rrt.path_length(prefix)
    prefix = rrt.shortcut(prefix, validity, gen, SHORTCUT_ATTEMPTS, tick=lambda: tick("shortcut"))
    t_short = budget.now()
    tick("waypoints")
    pre = waypoints.make_waypoints(prefix, validity, mission.spec.planner.waypoint_step)
    one = waypoints.make_waypoints(lap, validity, mission.spec.planner.waypoint_step)
    wps, patrol = _repeat(mission, route, placed, pre, one, lap, spans, t_place - t_chart)
    lengths = (rrt.path_length(prefix), rrt.path_length(lap) * patrol.laps)
    return PatrolOutcome(
        wps, patrol, tuple(checkers),
        (t_chart - t0, t_place - t_chart, t_rrt - t_place, t_short - t_rrt),
        min(p.slack for p in placed.placements), sum(lengths), raw + lengths[1],
    )


def _drive(mover: Validity, start: FloatArray, polyline: FloatArray) -> FloatArray | None:
    """Formations of the patrol robot along a polyline, or None if a segment is invalid."""
    robot = int(mover.mobile[0])
    out = [start]
    for p in polyline[1:]:
        f = out[-1].copy()
        f[robot] = p
        if not mover.motion_ok(out[-1], f):
            return None
        out.append(f)
    return np.stack(out)


def _lap(route: PatrolRoute, placed: pl.PlacementResult,
         at: Callable[[FloatArray, FloatArray], FloatArray], mover: Validity,
         move: Callable[[FloatArray, FloatArray], FloatArray]
         ) -> tuple[FloatArray, list[tuple[int, int]]]:
    """One lap's formations, and the indices in it of every leg's first and last vertex."""
    runs = {p.legs[0]: p.stations for p in placed.placements}
    lap = [at(placed.placements[0].stations, route.points[0])]
    spans = []
    for j, leg in enumerate(route.legs):
        if j in runs and j > 0:  # the supports move to the next run's stations
            lap.extend(move(lap[-1], at(runs[j], route.points[j]))[1:])
        start = len(lap) - 1
        part = _drive(mover, lap[-1], leg)
        if part is None:
            raise PlanningError(f"patrol leg {route.leg_name(j)}: the route is not valid with "
                                "the supports at their stations (a placement check disagrees)")
        lap.extend(part[1:])
        spans.append((start, len(lap) - 1))
    if not placed.fixed:
        lap.extend(move(lap[-1], lap[0])[1:])
    return np.stack(lap), spans


def _move_supports(mission: Mission, validity: Validity, a: FloatArray, b: FloatArray,
                   gen: np.random.Generator, budget: Budget, algorithm: str, tick: Tick
                   ) -> tuple[FloatArray, Validity]:
    """A valid path of formations from a to b moving the robots that differ (RRT if needed)."""
    from commsnav.core.planner.pipeline import plan_path  # the goal planner's RRT stage

    moving = tuple(i for i in mission.mobile if np.linalg.norm(b[i] - a[i]) > 1e-9)
    v = Validity(mission, solver=validity.solver, movers=moving or None)
    if not moving:
        return a[None].copy(), v
    if v.motion_ok(a, b):
        return np.stack([a, b]), v
    radii = v.radius
    team = rrt.team_chart(mission.map, a, moving, radii, b[list(moving)])
    path = plan_path(v, team, a, b[None], algorithm, gen, budget, lambda: tick("rrt"))
    if np.linalg.norm(path[-1] - b) > 1e-9:  # the chart's image of the station
        if not v.motion_ok(path[-1], b):
            raise PlanningError("patrol: a support robot cannot reach its station exactly")
        path = np.concatenate([path, b[None]])
    from commsnav.core.planner.pipeline import SHORTCUT_ATTEMPTS

    return rrt.shortcut(path, v, gen, SHORTCUT_ATTEMPTS, tick=lambda: tick("rrt")), v


def _vertex_waypoints(path: FloatArray, forms: FloatArray) -> list[int]:
    """Index in ``forms`` of every vertex of ``path`` (the waypoints keep every vertex)."""
    out, w = [], 0
    for p in path:
        while np.max(np.abs(forms[w] - p)) > 1e-9:
            w += 1
        out.append(w)
    return out


def _repeat(mission: Mission, route: PatrolRoute, placed: pl.PlacementResult,
            pre: waypoints.Waypoints, one: waypoints.Waypoints, lap: FloatArray,
            spans: list[tuple[int, int]], placement_time: float
            ) -> tuple[waypoints.Waypoints, PlanPatrol]:
    """The deployment's waypoints, then one lap's repeated ``laps`` times."""
    laps = int(mission.spec.task.patrol.laps) if mission.spec.task.patrol else 1
    forms = np.concatenate([pre.formations] + [one.formations[1:]] * laps)
    alpha = np.concatenate([pre.alpha] + [one.alpha[1:]] * laps)
    slack = np.concatenate([pre.slack] + [one.slack[1:]] * laps)
    speeds = np.array([r.max_speed for r in mission.spec.robots], dtype=np.float64)
    wps = waypoints.Waypoints(waypoints.step_times(forms, speeds), forms, alpha, slack)
    per_lap = len(one.formations) - 1
    base = len(pre.formations) - 1
    at_vertex = _vertex_waypoints(lap, one.formations)
    n = len(route.names)
    legs = [PlanLeg(origin=route.names[j], target=route.names[(j + 1) % n], lap=k,
                    start=base + k * per_lap + at_vertex[a], end=base + k * per_lap + at_vertex[b])
            for k in range(laps) for j, (a, b) in enumerate(spans)]
    ids = mission.ids
    patrol = PlanPatrol(
        robot=ids[route.robot], sequence=list(route.names), laps=laps,
        lap_length=route.lap_length, support=[ids[i] for i in placed.support], fixed=placed.fixed,
        stations=[PlanStations(legs=list(p.legs), positions=[(float(x), float(y))
                                                             for x, y in p.stations],
                               slack=p.slack, travel=p.travel) for p in placed.placements],
        lap_starts=[base + k * per_lap for k in range(laps + 1)], legs=legs,
        samples=placed.samples, candidates=placed.candidates, placement_time=placement_time,
    )
    return wps, patrol
