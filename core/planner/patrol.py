"""Patrol plans (paper section 5): support stations, deployment, then laps of the route.

The pipeline (:func:`plan_patrol`, called by :func:`commsnav.core.planner.plan_mission` for a
patrol task):

1. the route (:mod:`.patrol_route`): shortest collision-free paths through the sequence,
   the closing leg included, sampled every ``resolution`` metres;
2. the placement (:mod:`.patrol_runs`): fixed stations that serve every sample of the lap,
   with the least travel from the supports' starts; when none exists, stations per *run*
   of the route (a run may end anywhere on a leg: the patrol robot waits there while the
   supports move to the next run's stations); the approach gets the lap's first stations,
   or runs of its own; a point that no placement is found to serve raises
   :class:`InfeasibleError` naming it;
3. deployment: the support robots move to their first stations (straight when valid, else
   the goal planner's RRT over the moving supports' route charts, :mod:`.routes`) while the
   patrol robot waits at its start, then the patrol robot drives the approach to the first
   location (the supports moving between the approach's runs, if it has several);
4. the lap: the patrol robot along every leg, the supports static (or moving between runs,
   and back to the first run's stations at the lap's end); every piece of the route is
   checked with :meth:`Validity.motion_ok`, exactly as the goal planner's motions, so the
   plan carries the same guarantees (docs/plan-format.md);
5. waypoints (:mod:`.waypoints`: the farthest valid formation, at most
   ``planner.waypoint_step`` away, routing at each; every leg's ends and every vertex where
   the moving robots change kept) of the deployment
   and of one lap; the lap is repeated for the mission's laps (every lap starts and ends
   with the same formation).

Pure: no printing, no files, randomness only from the generator passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.errors import PlanningError
from commsnav.core.metrics import path_length
from commsnav.core.mission import Mission
from commsnav.core.planner import placement as pl
from commsnav.core.planner import routes, rrt, waypoints
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.patrol_route import PatrolRoute, patrol_route
from commsnav.core.planner.patrol_runs import place_supports
from commsnav.core.planner.plan import PlanLeg, PlanPatrol, PlanStations
from commsnav.core.planner.validity import Validity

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
    regions = routes.robot_regions(mission.map, starts, mission.mobile, validity.radius)
    t_chart = budget.now()
    tick("placement")
    placed = place_supports(validity, route, regions, budget.until(
        t0 + PLACEMENT_SHARE * budget.limit))
    t_place = budget.now()
    tick("rrt")
    sup, robot = list(placed.support), route.robot
    mover = Validity(mission, solver=validity.solver, movers=(robot,))
    checkers = [validity, mover]
    points = np.concatenate([route.samples, route.approach_samples])
    vertex = np.concatenate([route.vertex, route.approach_vertex])

    def at(stations: FloatArray, where: FloatArray) -> FloatArray:
        f = starts.copy()
        f[sup] = stations
        f[robot] = where
        return f

    def move(a: FloatArray, stations: FloatArray) -> list[FloatArray]:
        b = a.copy()
        b[sup] = stations
        path, v = _move_supports(mission, validity, regions, a, b, gen, budget, algorithm, tick)
        checkers.append(v)
        return list(path[1:])

    def drive(out: list[FloatArray], first: int, last: int) -> None:
        """The patrol robot from sample first to last (every vertex of the route between)."""
        for k in range(first + 1, last + 1):
            if not (vertex[k] or k == last):
                continue
            f = out[-1].copy()
            f[robot] = points[k]
            if np.max(np.abs(f - out[-1])) <= 0.0:
                continue
            if not mover.motion_ok(out[-1], f):
                raise PlanningError(f"patrol: the route near {route.where(points[k])} is not "
                                    "valid with the supports at their stations (a placement "
                                    "check disagrees)")
            out.append(f)

    lap_first = placed.placements[0].stations
    pre_runs = placed.approach
    prefix = [starts]
    prefix += move(starts, (pre_runs[0].stations if pre_runs else lap_first))
    if not pre_runs:
        drive(prefix, len(route.samples), len(points) - 1)
    for k, run in enumerate(pre_runs):
        drive(prefix, run.first, run.last)
        after = pre_runs[k + 1].stations if k + 1 < len(pre_runs) else lap_first
        prefix += move(prefix[-1], after)
    lap, spans = _lap(route, placed, at, move, drive)
    t_rrt = budget.now()
    tick("shortcut")
    path = np.stack(prefix)
    raw = path_length(path)
    path = rrt.shortcut(path, validity, gen, SHORTCUT_ATTEMPTS, tick=lambda: tick("shortcut"))
    t_short = budget.now()
    tick("waypoints")
    step = mission.spec.planner.waypoint_step
    pre = waypoints.make_waypoints(path, validity, step, keep=_handovers(path))
    one = waypoints.make_waypoints(lap, validity, step,
                                   keep=sorted(set(_leg_ends(spans)) | set(_handovers(lap))))
    wps, patrol = _repeat(mission, route, placed, pre, one, lap, spans, t_place - t_chart)
    lengths = (path_length(path), path_length(lap) * patrol.laps)
    return PatrolOutcome(
        wps, patrol, tuple(checkers),
        (t_chart - t0, t_place - t_chart, t_rrt - t_place, t_short - t_rrt),
        min(p.slack for p in (*placed.placements, *placed.approach)), sum(lengths),
        raw + lengths[1],
    )


Drive = Callable[[list[FloatArray], int, int], None]
Move = Callable[[FloatArray, FloatArray], list[FloatArray]]


def _lap(route: PatrolRoute, placed: pl.PlacementResult,
         at: Callable[[FloatArray, FloatArray], FloatArray], move: Move, drive: Drive
         ) -> tuple[FloatArray, list[tuple[int, int]]]:
    """One lap's formations, and the indices in it of every leg's first and last vertex.

    The supports move to the next run's stations where a run ends (the patrol robot
    waiting there); a run that ends where a leg ends hands over before the next leg starts.
    """
    runs = placed.placements
    handover = {r.last: runs[k + 1].stations for k, r in enumerate(runs[:-1])}
    lap = [at(runs[0].stations, route.samples[0])]
    spans = []
    for j in range(len(route.legs)):
        idx = np.flatnonzero(route.sample_leg == j)
        lo, hi = int(idx[0]), int(idx[-1])
        if lo in handover:
            lap += move(lap[-1], handover[lo])
        start = len(lap) - 1
        inner = sorted(k for k in handover if lo < k < hi)
        a = lo
        for k in inner:
            drive(lap, a, k)
            lap += move(lap[-1], handover[k])
            a = k
        drive(lap, a, hi)
        spans.append((start, len(lap) - 1))
        if hi in handover:
            lap += move(lap[-1], handover[hi])
    if len(runs) > 1:  # back to the first run's stations: every lap starts the same
        lap += move(lap[-1], runs[0].stations)
    return np.stack(lap), spans


def _move_supports(mission: Mission, validity: Validity, regions: routes.Regions,
                   a: FloatArray, b: FloatArray, gen: np.random.Generator, budget: Budget,
                   algorithm: str, tick: Tick) -> tuple[FloatArray, Validity]:
    """A valid path of formations from a to b moving the robots that differ (RRT if needed).

    The RRT plans over the moving robots' route charts (:func:`routes.route_team`).
    """
    from commsnav.core.planner.pipeline import SHORTCUT_ATTEMPTS, plan_path

    moving = tuple(i for i in mission.mobile if np.linalg.norm(b[i] - a[i]) > 1e-9)
    v = Validity(mission, solver=validity.solver, movers=moving or None)
    if not moving:
        return a[None].copy(), v
    if v.motion_ok(a, b):
        return np.stack([a, b]), v
    team = routes.route_team(regions, a, b, moving)
    path = plan_path(v, team, a, b[None], algorithm, gen, budget, lambda: tick("rrt"))
    if np.linalg.norm(path[-1] - b) > 1e-9:  # the chart's image of the station
        if not v.motion_ok(path[-1], b):
            raise PlanningError("patrol: a support robot cannot reach its station exactly")
        path = np.concatenate([path, b[None]])
    return rrt.shortcut(path, v, gen, SHORTCUT_ATTEMPTS, tick=lambda: tick("rrt")), v


def _handovers(path: FloatArray) -> list[int]:
    """The vertices where the set of moving robots changes (kept as waypoints).

    The supports move only while the patrol robot waits (and the other way round); keeping
    these vertices keeps the phases apart when the waypoint generator cuts across vertices.
    """
    moving = np.linalg.norm(np.diff(path, axis=0), axis=-1) > 1e-9  # (P-1, N)
    out, last = [], None
    for p in range(len(moving)):
        if not moving[p].any():
            continue
        if last is not None and (moving[p] != last).any():
            out.append(p)  # vertex p starts segment p
        last = moving[p]
    return out


def _leg_ends(spans: list[tuple[int, int]]) -> list[int]:
    """The lap vertices where a leg starts or ends (kept as waypoints), increasing."""
    return sorted({v for span in spans for v in span})


def _vertex_waypoints(path: FloatArray, forms: FloatArray, vertices: list[int]
                      ) -> dict[int, int]:
    """Index in ``forms`` of each of ``path``'s ``vertices`` (increasing; all waypoints)."""
    out, w = {}, 0
    for v in vertices:
        while np.max(np.abs(forms[w] - path[v])) > 1e-9:
            w += 1
        out[v] = w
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
    at_vertex = _vertex_waypoints(lap, one.formations, _leg_ends(spans))
    n = len(route.names)
    legs = [PlanLeg(origin=route.names[j], target=route.names[(j + 1) % n], lap=k,
                    start=base + k * per_lap + at_vertex[a], end=base + k * per_lap + at_vertex[b])
            for k in range(laps) for j, (a, b) in enumerate(spans)]
    ids = mission.ids
    arc = np.concatenate([route.sample_arc, route.approach_arc])

    def stations(p: pl.Placement) -> PlanStations:
        return PlanStations(legs=list(p.legs), positions=[(float(x), float(y))
                                                          for x, y in p.stations],
                            slack=p.slack, travel=p.travel, start=float(arc[p.first]),
                            end=float(arc[p.last]))

    patrol = PlanPatrol(
        robot=ids[route.robot], sequence=list(route.names), laps=laps,
        lap_length=route.lap_length, support=[ids[i] for i in placed.support], fixed=placed.fixed,
        stations=[stations(p) for p in placed.placements],
        approach=[stations(p) for p in placed.approach],
        lap_starts=[base + k * per_lap for k in range(laps + 1)], legs=legs,
        samples=placed.samples, candidates=placed.candidates, placement_time=placement_time,
    )
    return wps, patrol
