"""Goal formation search: shortest paths, relays at the corners, the fewest robots moved."""

from __future__ import annotations

import time

import numpy as np
import pytest
import yaml

from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.team import routing_spec
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.goal import find_goal_formations, shortest_path
from commsnav.core.planner.routes import robot_regions
from commsnav.core.planner.validity import Validity
from commsnav.core.routing.oracle import solve_cvxpy


@pytest.fixture(scope="module")
def corner():
    mission = load_mission("levine-corner")
    v = Validity(mission)
    regions = robot_regions(mission.map, mission.starts, mission.mobile, v.radius)
    return mission, v, regions


def test_shortest_path_bends_at_the_inner_corner(corner):
    mission, _, _ = corner
    path = shortest_path(mission.map.eroded(0.3), np.array([0.8, 1.0]), np.array([23.75, 12.0]))
    assert np.allclose(path[0], [0.8, 1.0]) and np.allclose(path[-1], [23.75, 12.0])
    bends = path[1:-1]
    assert len(bends) >= 1 and np.all(np.linalg.norm(bends - [23.0, 2.0], axis=1) < 0.6)
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert 32.0 < length < 33.0  # hugging the corner: 22.2 m + 10.0 m plus the bend


def test_levine_goal_formation(corner):
    mission, v, regions = corner
    t0 = time.monotonic()
    found = find_goal_formations(v, regions, Budget(10.0))
    assert time.monotonic() - t0 < 2.0
    best = found.formations[0]
    goal = np.array(mission.point("goal"))
    assert np.linalg.norm(best[mission.index("sensing")] - goal) <= 0.5
    assert found.slack >= mission.spec.planner.margin
    # independent check of the routing with the cvxpy oracle
    mean, var = mission.channel().matrices(best)
    oracle = solve_cvxpy(routing_spec(mission), mean, var, mission.spec.planner.margin)
    assert oracle.slack == pytest.approx(found.slack, abs=1e-4)
    relays = best[[mission.index(r) for r in ("support1", "support2", "support3")]]
    assert np.min(np.linalg.norm(relays - [23.0, 2.0], axis=1)) < 1.0  # one hugs the corner
    assert found.formations.shape[1:] == (len(mission.ids), 2)
    assert v.formation_ok(best)


def test_only_the_relays_needed_move(tmp_path):
    (tmp_path / "room.yaml").write_text(yaml.safe_dump(
        {"name": "room", "free": [[0, 0, 30, 8]], "locations": {"goal": [14.0, 4.0]}}))
    robots = [{"id": "ap", "role": "access_point", "start": [1.0, 4.0]},
              {"id": "sensing", "role": "sensing", "start": [2.5, 4.0]}]
    robots += [{"id": f"s{k}", "role": "support", "start": [1.0 + k, 1.0]} for k in range(1, 6)]
    (tmp_path / "m.yaml").write_text(yaml.safe_dump({
        "name": "few", "map": "room.yaml", "robots": robots,
        "flows": [{"source": "sensing", "destination": "ap", "a_min": 0.5}],
        "task": {"goals": [{"robot": "sensing", "at": "goal"}]},
        "channel": {"model": "fink", "l0_dbm": -43.0, "variance": "saturating"},
    }))
    mission = load_mission(tmp_path / "m.yaml")
    v = Validity(mission)
    regions = robot_regions(mission.map, mission.starts, mission.mobile, v.radius)
    found = find_goal_formations(v, regions, Budget(10.0))
    assert mission.index("sensing") in found.movers
    assert len(found.movers) <= 3  # 14 m needs at most one relay (+ one spare)
    idle = [i for i in mission.mobile if i not in found.movers]
    assert np.allclose(found.formations[0][idle], mission.starts[idle])
