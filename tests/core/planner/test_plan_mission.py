"""End-to-end planner tests; every plan is re-verified by an independent oracle.

The oracle shares nothing with :mod:`commsnav.core.planner.validity`: geometry with plain
shapely distances and containment, robot separation by dense sampling, and the routing with
the cvxpy statement of :mod:`commsnav.core.routing.oracle` (not the Clarabel hot path).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from plan_oracle import oracle_check

from commsnav.core.errors import InfeasibleError, PlanningError
from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import plan_mission


def write_mission(root: Path, robots, goal, free=((0.0, 0.0, 40.0, 6.0),), **extra) -> Path:
    """A small mission in a rectangular room with a fink channel like levine-corner's."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "room.yaml").write_text(yaml.safe_dump(
        {"name": "room", "free": [list(f) for f in free], "locations": {"goal": list(goal)}}))
    mission = {
        "name": "room-test", "map": "room.yaml",
        "robots": [{"id": rid, "role": role, "start": list(start)} for rid, role, start in robots],
        "flows": [{"source": "sensing", "destination": "ap", "a_min": 0.5, "confidence": 0.8}],
        "task": {"goals": [{"robot": "sensing", "at": "goal", "tolerance": 0.5}]},
        "channel": {"model": "fink", "l0_dbm": -43.0, "variance": "saturating"},
        "planner": {"time_limit": 20.0},
    }
    mission.update(extra)
    path = root / "mission.yaml"
    path.write_text(yaml.safe_dump(mission, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def corner():
    return load_mission("levine-corner")


@pytest.fixture(scope="module")
def corner_plan(corner):
    return plan_mission(corner, seed=3)


def test_levine_corner_plans_and_the_oracle_agrees(corner, corner_plan):
    checked = oracle_check(corner, corner_plan)
    assert checked > 100
    forms = corner_plan.formations_array()
    # around the corner: sensing ends up the east corridor, a relay near the inner corner
    assert forms[-1, corner.index("sensing"), 1] > 10.0
    relays = forms[-1, [corner.index(r) for r in ("support1", "support2", "support3")]]
    assert np.min(np.linalg.norm(relays - [23.0, 2.0], axis=1)) < 1.5
    s = corner_plan.statistics
    assert s.routing_solves > 0 and s.cheap_acceptances > 0 and s.formations_checked > 0
    assert s.path_length <= s.raw_path_length + 1e-9


def test_same_seed_same_plan(corner, corner_plan):
    again = plan_mission(corner, seed=3)
    assert again.formations == corner_plan.formations and again.times == corner_plan.times
    assert again.alpha == corner_plan.alpha
    other = plan_mission(corner, seed=4)
    assert other.formations != corner_plan.formations


def test_rng_seed_is_recorded(corner):
    plan = plan_mission(corner, rng=np.random.default_rng(7))
    assert plan_mission(corner, seed=plan.planner.seed).formations == plan.formations


def test_rrtstar_plans_a_small_mission(tmp_path):
    path = write_mission(tmp_path, [("ap", "access_point", (1.0, 3.0)),
                                    ("relay", "support", (2.5, 2.0)),
                                    ("sensing", "sensing", (2.5, 4.0))], goal=(24.0, 3.0))
    mission = load_mission(path)
    plan = plan_mission(mission, seed=1, algorithm="rrtstar")
    assert plan.planner.algorithm == "rrtstar"
    oracle_check(mission, plan)


def test_start_formation_infeasible_names_flow_robot_shortfall(tmp_path):
    path = write_mission(tmp_path, [("ap", "access_point", (1.0, 3.0)),
                                    ("relay", "support", (2.5, 3.0)),
                                    ("sensing", "sensing", (35.0, 3.0))], goal=(30.0, 3.0))
    with pytest.raises(InfeasibleError) as info:
        plan_mission(load_mission(path), seed=0)
    err = info.value
    assert err.context == "start formation" and err.flow == "sensing -> ap"
    assert err.robot in ("sensing", "relay", "ap") and err.shortfall > 0
    assert str(err).startswith("start formation infeasible: flow sensing -> ap fails at ")


def test_goal_formation_infeasible_names_flow_robot_shortfall(tmp_path):
    path = write_mission(tmp_path, [("ap", "access_point", (1.0, 3.0)),
                                    ("sensing", "sensing", (2.5, 3.0))], goal=(38.0, 3.0))
    with pytest.raises(InfeasibleError) as info:
        plan_mission(load_mission(path), seed=0)
    assert info.value.context == "goal formation" and info.value.shortfall > 0
    assert "flow sensing -> ap fails at" in str(info.value)


def test_no_plan_in_time_is_a_planning_error(corner):
    with pytest.raises((PlanningError, InfeasibleError)):
        plan_mission(corner, seed=0, time_limit=1e-3)  # less than building the charts


def test_idle_robots_stay_and_plan_is_valid(tmp_path):
    robots = [("ap", "access_point", (1.0, 3.0)), ("sensing", "sensing", (3.0, 3.0))]
    robots += [(f"s{k}", "support", (2.0 + k, 1.2)) for k in range(1, 6)]
    mission = load_mission(write_mission(tmp_path, robots, goal=(20.0, 3.0)))
    plan = plan_mission(mission, seed=0)
    oracle_check(mission, plan)
    moved = np.linalg.norm(plan.formations_array()[-1] - mission.starts, axis=1) > 1e-9
    assert moved[mission.index("sensing")] and moved.sum() < len(robots) - 1


def test_start_closer_to_a_wall_than_the_clearance(tmp_path):
    path = write_mission(tmp_path, [("ap", "access_point", (1.0, 3.0)),
                                    ("relay", "support", (3.0, 0.25)),  # needs 0.28 to move
                                    ("sensing", "sensing", (2.5, 4.0))], goal=(20.0, 3.0))
    mission = load_mission(path)
    plan = plan_mission(mission, seed=0)
    assert np.allclose(plan.formations_array()[0], mission.starts)
    oracle_check(mission, plan)


def test_simplify_time_never_lengthens_the_path(corner):
    base = plan_mission(corner, seed=5)
    spec = corner.spec.model_copy(update={"planner": corner.spec.planner.model_copy(
        update={"simplify_time": 0.5})})
    longer = plan_mission(type(corner)(spec, corner.map, corner.source, corner.digest), seed=5)
    assert longer.statistics.path_length <= base.statistics.path_length + 1e-9
    oracle_check(corner, longer)


def test_planning_prints_nothing_and_leaks_nothing(tmp_path):
    code = ("from commsnav.core.mission.loader import load_mission\n"
            "from commsnav.core.planner import plan_mission\n"
            "plan_mission(load_mission('levine-corner'), seed=0)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout == ""
    assert "leaked" not in done.stderr and "Error" not in done.stderr


def test_plan_routes_have_no_circulation(corner, corner_plan):
    # every waypoint's routing comes from RoutingSolver, which cancels circulations; the
    # cleaned routing still meets the literal cvxpy statement with the plan's slack
    from cycles import cyclic_flows

    from commsnav.core.mission.team import routing_spec
    from commsnav.core.routing.oracle import violation

    forms, alpha, slack = corner_plan.formations_array(), corner_plan.alpha_array(), corner_plan.slack
    channel, spec = corner.channel(), routing_spec(corner)
    picks = set(np.linspace(0, len(forms) - 1, 6).round().astype(int).tolist())
    for w in range(len(forms)):
        mean, var = channel.matrices(forms[w])
        assert cyclic_flows(alpha[w], mean) == [], w
        if w in picks:
            assert violation(spec, mean, var, alpha[w], slack[w]) <= 1e-6, w
