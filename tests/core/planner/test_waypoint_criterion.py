"""Waypoints by the paper's criterion (3.3) on real maps, re-verified by the oracle.

Hand-built paths (every segment accepted by the planner's motion check, asserted first) go
through :func:`make_waypoints` with the mission's :class:`Validity`; every move between
consecutive waypoints is then re-checked with :func:`plan_oracle.oracle_moves` (shapely
against the map, dense separation sampling, cvxpy routing every ``resolution`` metres),
code that shares nothing with the validity checker.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from plan_oracle import oracle_moves
from shapely.geometry import LineString

from commsnav.core.mission.loader import load_mission
from commsnav.core.planner.validity import Validity
from commsnav.core.planner.waypoints import make_waypoints, resample

STRONG = {"model": "fink", "l0_dbm": -20.0, "variance": "saturating"}


def mission_in(root: Path, the_map: dict, robots, channel=STRONG, step=1.0):
    """A mission on ``the_map`` with one flow sensing -> ap and ``planner.waypoint_step``."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "map.yaml").write_text(yaml.safe_dump({"name": "m", **the_map}))
    spec = {
        "name": "waypoints-test", "map": "map.yaml",
        "robots": [{"id": rid, "role": role, "start": list(start)} for rid, role, start in robots],
        "flows": [{"source": "sensing", "destination": "ap", "a_min": 0.5, "confidence": 0.8}],
        "task": {"goals": [{"robot": "sensing", "at": "goal", "tolerance": 0.5}]},
        "channel": channel, "planner": {"waypoint_step": step},
    }
    (root / "mission.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    return load_mission(root / "mission.yaml")


def waypoints_of(mission, path):
    """The generator's waypoints of a path whose every segment the planner accepts."""
    v = Validity(mission)
    assert all(v.motion_ok(a, b) for a, b in zip(path[:-1], path[1:], strict=True))
    forms = make_waypoints(path, v, mission.spec.planner.waypoint_step).formations
    assert oracle_moves(mission, forms) > 0
    moves = np.linalg.norm(np.diff(forms, axis=0), axis=-1)
    assert moves.max() <= mission.spec.planner.waypoint_step + 1e-9
    return forms, v


def polyline(points, pieces):
    """Vertices along a polyline, each leg cut into ``pieces`` segments (an RRT-like path)."""
    pts = [np.asarray(points[0], dtype=float)]
    for a, b in zip(points[:-1], points[1:], strict=True):
        for t in np.linspace(0.0, 1.0, pieces + 1)[1:]:
            pts.append(np.asarray(a) + t * (np.asarray(b) - np.asarray(a)))
    return np.stack(pts)


@pytest.mark.parametrize("step", [4.0, 100.0])
def test_a_straight_corridor_gives_waypoints_only_at_the_step_bound(tmp_path, step):
    the_map = {"free": [[0, 0, 30, 3]], "locations": {"goal": [24.5, 1.5]}}
    robots = [("ap", "access_point", (0.8, 1.5)), ("relay", "support", (3.0, 1.5)),
              ("sensing", "sensing", (4.5, 1.5))]
    mission = mission_in(tmp_path, the_map, robots, step=step)
    wiggle = 0.15 * np.sin(np.arange(21))  # an RRT's path is never quite straight
    sensing = np.stack([np.linspace(4.5, 24.5, 21), 1.5 + wiggle], axis=1)
    relay = sensing - [1.5, 0.0]
    path = np.stack([np.broadcast_to([0.8, 1.5], sensing.shape), relay, sensing], axis=1)
    forms, _ = waypoints_of(mission, path)
    # every hop but the last is the step bound, less a check's spacing and the wiggle
    assert len(forms) - 1 <= math.ceil(20.0 / (step - 0.2)) and len(forms) >= 2
    assert step < 20.0 or len(forms) == 2  # the whole corridor in one straight move
    assert len(forms) < len(resample(path, mission.spec.planner.resolution, step))


def test_a_corner_forces_a_waypoint_at_the_corner(tmp_path):
    the_map = {"free": [[0, 0, 20, 3], [17, 0, 20, 20]], "locations": {"goal": [18.5, 15.0]}}
    robots = [("ap", "access_point", (0.8, 1.5)), ("sensing", "sensing", (3.0, 1.5))]
    mission = mission_in(tmp_path, the_map, robots, step=100.0)
    sensing = polyline([(3.0, 1.5), (18.5, 1.5), (18.5, 15.0)], 7)
    path = np.stack([np.broadcast_to([0.8, 1.5], sensing.shape), sensing], axis=1)
    forms, v = waypoints_of(mission, path)
    assert len(forms) == 3  # start, one in the corner, goal
    x, y = forms[1, 1]
    assert 17.0 <= x <= 20.0 and 0.0 <= y <= 3.0
    assert not v.sweep_ok(path[0], path[-1])  # the straight move would cut the corner


def test_the_routing_along_the_straight_move_decides(tmp_path):
    """A wall's radio shadow: the straight move is collision free but the flow fails on it."""
    the_map = {"free": [[0, 0, 14, 8]], "walls": [[5, 2.5, 5, 5.5]],
               "locations": {"goal": [7.5, 7.5]}}
    robots = [("ap", "access_point", (1.0, 4.0)), ("sensing", "sensing", (7.5, 0.5))]
    channel = {"model": "fink", "l0_dbm": -43.0, "variance": "saturating", "wall_loss_db": 20.0}
    mission = mission_in(tmp_path, the_map, robots, channel=channel, step=100.0)
    sensing = polyline([(7.5, 0.5), (3.5, 1.5), (3.5, 6.5), (7.5, 7.5)], 3)
    path = np.stack([np.broadcast_to([1.0, 4.0], sensing.shape), sensing], axis=1)
    forms, v = waypoints_of(mission, path)
    a, b = path[0], path[-1]
    assert v.sweep_ok(a, b) and not v.motion_ok(a, b)  # free, but behind the wall's shadow
    assert 3 <= len(forms) < len(resample(path, mission.spec.planner.resolution, 100.0))
    assert not any(np.allclose(f, b) for f in forms[1:-1])


def test_robots_moving_together_keep_their_separation(tmp_path):
    """Two robots swap corners: each straight line is free, together they would collide."""
    the_map = {"free": [[0, 0, 10, 4]], "locations": {"goal": [2.0, 1.0]}}
    robots = [("ap", "access_point", (0.5, 2.0)), ("relay", "support", (2.0, 1.0)),
              ("sensing", "sensing", (8.0, 3.0))]
    mission = mission_in(tmp_path, the_map, robots, step=100.0)
    relay = polyline([(2.0, 1.0), (2.0, 3.0), (8.0, 3.0)], 2)
    sensing = polyline([(8.0, 3.0), (8.0, 1.0), (2.0, 1.0)], 2)
    path = np.stack([np.broadcast_to([0.5, 2.0], relay.shape), relay, sensing], axis=1)
    forms, v = waypoints_of(mission, path)
    a, b = path[0], path[-1]
    t = np.linspace(0.0, 1.0, 101)[:, None]
    gap = np.linalg.norm((a[1] + t * (b[1] - a[1])) - (a[2] + t * (b[2] - a[2])), axis=1)
    assert gap.min() < mission.spec.planner.safe_distance  # they would meet half way
    walls = mission.map.free.buffer(-0.3)  # each line alone clears the walls
    assert all(walls.contains(LineString([a[i], b[i]])) for i in (1, 2))
    assert not v.sweep_ok(a, b) and len(forms) >= 3


def test_a_plan_with_a_long_step_is_valid_by_the_oracle(tmp_path):
    """Through the planner: moves that cut across path vertices, re-verified end to end."""
    from plan_oracle import oracle_check

    from commsnav.core.planner import plan_mission

    the_map = {"free": [[0, 0, 20, 3], [17, 0, 20, 20]], "locations": {"goal": [18.5, 15.0]}}
    robots = [("ap", "access_point", (0.8, 1.5)), ("relay", "support", (2.5, 1.0)),
              ("sensing", "sensing", (4.0, 2.0))]
    mission = mission_in(tmp_path, the_map, robots, step=100.0)
    plan = plan_mission(mission, seed=0)
    assert oracle_check(mission, plan) > len(plan.times)
    assert len(plan.times) <= 6  # a corridor, a corner, a corridor (30 at the 1 m default)
    sensing = plan.formations_array()[1:-1, mission.index("sensing")]
    assert any(17.0 <= x <= 20.0 and y <= 3.0 for x, y in sensing)  # one at the corner
