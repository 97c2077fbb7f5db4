"""Patrol plans (paper section 5): placement, laps, fallback, errors; re-verified independently.

The oracle shares nothing with the planner's checks: the route is re-sampled from the plan's
own waypoints every 0.1 m with numpy, geometry is plain shapely (containment, distances),
and the routing is the cvxpy statement of :mod:`commsnav.core.routing.oracle`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from plan_oracle import oracle_check
from shapely.geometry import LineString, Point

from commsnav.core.errors import InfeasibleError
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.team import routing_spec
from commsnav.core.planner import Plan, plan_mission
from commsnav.core.routing.oracle import DppRoutingSolver

TOL = 1e-6
ORACLE_STEP = 0.1  # m between independently checked points along the patrol route


def hall_mission(root: Path, name: str, free, locations, robots, sequence, laps=2,
                 l0_dbm=-43.0) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / f"{name}-map.yaml").write_text(yaml.safe_dump(
        {"name": name, "free": [list(f) for f in free], "locations": locations}))
    mission = {
        "name": name, "map": f"{name}-map.yaml",
        "robots": [{"id": rid, "role": role, "start": list(start)} for rid, role, start in robots],
        "flows": [{"source": "leader", "destination": "ap", "a_min": 0.3, "confidence": 0.8}],
        "task": {"patrol": {"robot": "leader", "sequence": sequence, "laps": laps}},
        "channel": {"model": "fink", "l0_dbm": l0_dbm, "variance": "saturating"},
    }
    path = root / f"{name}.yaml"
    path.write_text(yaml.safe_dump(mission, sort_keys=False))
    return path


def lap_points(plan: Plan, lap: int = 0, step: float = ORACLE_STEP) -> np.ndarray:
    """The patrol robot's positions along one lap of waypoints, every ``step`` metres."""
    robot = plan.ids.index(plan.patrol.robot)
    a, b = plan.patrol.lap_starts[lap], plan.patrol.lap_starts[lap + 1]
    xy = plan.formations_array()[a:b + 1, robot]
    out = [xy[:1]]
    for p, q in zip(xy[:-1], xy[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(q - p) / step)))
        out.append(p + np.linspace(0.0, 1.0, n + 1)[1:, None] * (q - p))
    return np.concatenate(out)


def oracle_serves(mission, plan: Plan, points: np.ndarray, stations: np.ndarray) -> float:
    """Assert geometry and routing with the supports at ``stations``; the lowest slack."""
    spec, p = mission.spec, mission.spec.planner
    free, boundary = mission.map.free, mission.map.free.boundary
    robots = spec.robots
    robot = plan.ids.index(plan.patrol.robot)
    support = [plan.ids.index(r) for r in plan.patrol.support]
    need = robots[robot].radius + p.clearance
    dpp = DppRoutingSolver(routing_spec(mission))
    channel = mission.channel()
    base = mission.starts.copy()
    base[support] = stations
    others = [i for i in range(len(robots)) if i != robot]
    for i in support:
        assert free.contains(Point(base[i])) and boundary.distance(Point(base[i])) >= (
            robots[i].radius + p.clearance - TOL)
    for a in others:
        for b in others:
            if a < b and (a in support or b in support):
                assert np.linalg.norm(base[a] - base[b]) >= p.safe_distance - TOL
    route = LineString(points)
    assert free.contains(route) and boundary.distance(route) >= need - TOL
    lowest = np.inf
    for x in points:
        f = base.copy()
        f[robot] = x
        sep = np.linalg.norm(base[others] - x, axis=1)
        assert sep.min() >= p.safe_distance - TOL, x
        result = dpp.solve(*channel.matrices(f), p.margin)
        assert result.slack >= p.margin - 1e-5, (x, result.slack)
        lowest = min(lowest, result.slack)
    return float(lowest)


@pytest.fixture(scope="module")
def patrol():
    mission = load_mission("levine-patrol")
    return mission, plan_mission(mission, seed=0)


def test_levine_patrol_stations_serve_every_point_of_the_route(patrol):
    mission, plan = patrol
    info = plan.patrol
    assert info.fixed and len(info.stations) == 1 and info.laps == 20
    stations = np.asarray(info.stations[0].positions)
    points = lap_points(plan)
    assert len(points) > 800  # ~85 m every 0.1 m
    lowest = oracle_serves(mission, plan, points, stations)
    assert lowest == pytest.approx(info.stations[0].slack, abs=2e-3)
    # the route visits the sequence in order, within tolerance, and closes the lap
    tol = mission.spec.task.patrol.tolerance
    k = 0
    for x in points:
        if np.linalg.norm(x - mission.point(info.sequence[k % len(info.sequence)])) <= tol:
            k += 1
    assert k >= len(info.sequence)
    assert np.allclose(points[0], points[-1]) and np.allclose(points[0], mission.point("A"))


def test_levine_patrol_plan_repeats_laps_with_static_supports(patrol):
    mission, plan = patrol
    info = plan.patrol
    forms, times = plan.formations_array(), plan.times_array()
    support = [plan.ids.index(r) for r in info.support]
    first = info.lap_starts[0]
    assert info.lap_starts[-1] == len(forms) - 1 and len(info.lap_starts) == info.laps + 1
    assert np.allclose(forms[first:, support], np.asarray(info.stations[0].positions)[None])
    per = np.diff(info.lap_starts)
    assert np.all(per == per[0])
    lap0 = forms[info.lap_starts[0]:info.lap_starts[1] + 1]
    last = forms[info.lap_starts[-2]:]
    assert np.allclose(lap0, last) and np.allclose(plan.alpha_array()[info.lap_starts[1]:
                                                                      info.lap_starts[2] + 1],
                                                   plan.alpha_array()[first:info.lap_starts[1] + 1])
    moves = np.linalg.norm(np.diff(forms, axis=0), axis=-1)
    assert moves.max() <= mission.spec.planner.waypoint_step + 1e-9
    speeds = np.array([r.max_speed for r in mission.spec.robots])
    assert np.allclose(np.diff(times), np.max(moves / speeds, axis=1))
    assert min(plan.slack) >= mission.spec.planner.margin - 1e-9
    assert len(info.legs) == info.laps * len(info.sequence)
    for leg in info.legs[:len(info.sequence)]:
        robot = plan.ids.index(info.robot)
        assert np.linalg.norm(forms[leg.start, robot] - mission.point(leg.origin)) < 1e-9
        assert np.linalg.norm(forms[leg.end, robot] - mission.point(leg.target)) < 1e-9
    assert times[-1] > 3000  # 20 laps of ~85 m at 0.5 m/s
    assert Plan.from_dict(plan.to_dict()).to_dict() == plan.to_dict()


def test_levine_patrol_deployment_is_valid(patrol):
    mission, plan = patrol
    forms = plan.formations_array()
    end = plan.patrol.lap_starts[0]
    free, boundary = mission.map.free, mission.map.free.boundary
    p = mission.spec.planner
    dpp = DppRoutingSolver(routing_spec(mission))
    channel = mission.channel()
    for w in range(end):
        a, b = forms[w], forms[w + 1]
        for i in mission.mobile:
            seg = LineString([a[i], b[i]]) if np.linalg.norm(b[i] - a[i]) > 0 else Point(a[i])
            r = mission.spec.robots[i].radius + (p.clearance if w > 0 else 0.0)
            assert free.contains(seg) and boundary.distance(seg) >= r - TOL
        for t in np.linspace(0.0, 1.0, 11):
            f = a + t * (b - a)
            d = np.linalg.norm(f[:, None] - f[None], axis=2) + np.eye(len(f)) * 1e9
            assert d.min() >= p.safe_distance - TOL
            assert dpp.solve(*channel.matrices(f), p.margin).slack >= p.margin - 1e-5


def runs_of(plan: Plan, lap: int = 0):
    """(stations, leader points) of every run of one lap: what the robots do between moves."""
    robot = plan.ids.index(plan.patrol.robot)
    support = [plan.ids.index(r) for r in plan.patrol.support]
    a, b = plan.patrol.lap_starts[lap], plan.patrol.lap_starts[lap + 1]
    forms = plan.formations_array()[a:b + 1]
    out = []
    for w in range(len(forms) - 1):
        f, g = forms[w], forms[w + 1]
        moved = np.linalg.norm(g - f, axis=1) > 1e-9
        if moved[support].any():  # the supports move only while the patrol robot waits
            assert not moved[robot], w
            continue
        if not out or not np.allclose(out[-1][0], f[support]):
            out.append((f[support], [f[robot]]))
        out[-1][1].append(g[robot])
    return [(st, np.array(pts)) for st, pts in out]


def test_fallback_moves_supports_between_runs(tmp_path):
    # one relay cannot serve both ends of a 60 m hall at once, but it can serve each half
    path = hall_mission(
        tmp_path, "halves", [(0.0, 0.0, 60.0, 4.0)],
        {"W": [2.0, 1.0], "mid": [31.0, 1.0], "E": [58.0, 1.0]},
        [("ap", "access_point", (30.0, 3.0)), ("relay", "support", (28.5, 3.0)),
         ("leader", "sensing", (31.5, 3.0))], ["W", "mid", "E", "mid"])
    mission = load_mission(path)
    plan = plan_mission(mission, seed=0)
    info = plan.patrol
    assert not info.fixed and len(info.stations) >= 2
    # the runs cover the lap in order
    assert info.stations[0].start == 0.0
    assert info.stations[-1].end == pytest.approx(info.lap_length)
    for one, two in zip(info.stations[:-1], info.stations[1:], strict=True):
        assert one.end == pytest.approx(two.start) and one.start < one.end
    xs = [np.asarray(g.positions)[0, 0] for g in info.stations]
    assert min(xs) < 30.0 < max(xs)  # a station on each side of the access point
    runs = runs_of(plan)
    assert len(runs) == len(info.stations)
    for (stations, points), group in zip(runs, info.stations, strict=True):
        assert np.allclose(stations, group.positions)
        pts = np.concatenate([points[:1]] + [p + np.linspace(0, 1, 6)[1:, None] * (q - p)
                                             for p, q in zip(points[:-1], points[1:],
                                                             strict=True)])
        oracle_serves(mission, plan, pts, stations)  # every <= 0.2 m
    assert min(plan.slack) >= mission.spec.planner.margin - 1e-9


def test_a_leg_that_no_fixed_placement_serves_is_split_and_verified(tmp_path):
    """W -> E along a 30 m hall, the access point in the middle, one relay (issue 12.5)."""
    path = hall_mission(
        tmp_path, "hall", [(0.0, 0.0, 30.0, 2.4)], {"W": [1.5, 1.2], "E": [28.5, 1.2]},
        [("ap", "access_point", (15.0, 2.0)), ("relay", "support", (13.5, 2.0)),
         ("leader", "sensing", (16.5, 2.0))], ["W", "E"], laps=1, l0_dbm=-53.0)
    mission = load_mission(path)
    # independently: no station on a 0.5 m grid serves both ends of the leg
    dpp = DppRoutingSolver(routing_spec(mission))
    channel, margin = mission.channel(), mission.spec.planner.margin
    relay, leader = mission.index("relay"), mission.index("leader")
    for x in np.arange(0.5, 30.0, 0.5):
        for y in (0.4, 1.2, 2.0):
            worst = np.inf
            for end in ("W", "E"):
                f = mission.starts.copy()
                f[relay], f[leader] = (x, y), mission.point(end)
                worst = min(worst, dpp.solve(*channel.matrices(f), margin).slack)
            assert worst < margin, (x, y)
    plan = plan_mission(mission, seed=0)
    info = plan.patrol
    assert not info.fixed
    leg = float(np.linalg.norm(np.subtract(mission.point("E"), mission.point("W"))))
    inside = [g.end for g in info.stations[:-1] if 1.0 < g.end < leg - 1.0]
    assert inside  # a hand-over in the middle of the leg W -> E
    assert oracle_check(mission, plan) > len(plan.times)  # geometry, routing every 0.1 m
    assert len(runs_of(plan)) == len(info.stations)


def test_unservable_patrol_names_the_location(tmp_path):
    path = hall_mission(
        tmp_path, "far", [(0.0, 0.0, 60.0, 2.0)], {"near": [10.0, 1.0], "far": [58.0, 1.0]},
        [("ap", "access_point", (1.0, 1.0)), ("relay", "support", (2.5, 0.5)),
         ("leader", "sensing", (2.5, 1.5))], ["near", "far"])
    with pytest.raises(InfeasibleError) as info:
        plan_mission(load_mission(path), seed=0)
    err = info.value
    assert err.context == "patrol location far" and err.flow == "leader -> ap"
    assert err.shortfall > 0 and err.robot in ("leader", "relay", "ap")
    assert str(err).startswith("patrol location far infeasible: flow leader -> ap fails at ")
