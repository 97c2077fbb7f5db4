"""Several goals in different branches, passing, fast failures and the planner's clock.

Every plan is re-verified by the independent oracle (tests/plan_oracle.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from plan_oracle import oracle_check

from commsnav.core.errors import InfeasibleError, MissionError, PlanningError
from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import Budget, plan_mission

CHANNEL = {"model": "fink", "l0_dbm": -43.0, "path_loss_exponent": 2.52, "noise_dbm": -70.0,
           "variance": "saturating", "var_a": 0.2, "var_b": 6.0, "wall_loss_db": 6.0}


def write(root: Path, free, locations, robots, goals, a_min=0.25, **extra) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "map.yaml").write_text(yaml.safe_dump(
        {"name": "t", "free": [list(f) for f in free], "locations": locations}))
    sensing = [rid for rid, role, _ in robots if role == "sensing"]
    mission = {
        "name": "multi", "map": "map.yaml",
        "robots": [{"id": rid, "role": role, "start": list(start)} for rid, role, start in robots],
        "flows": [{"source": s, "destination": "ap", "a_min": a_min, "confidence": 0.8}
                  for s in sensing],
        "task": {"goals": [{"robot": r, "at": at, "tolerance": 0.5} for r, at in goals]},
        "channel": CHANNEL, "planner": {"margin": 0.05},
    }
    mission.update(extra)
    path = root / "mission.yaml"
    path.write_text(yaml.safe_dump(mission, sort_keys=False))
    return path


TEE = [(0.0, 0.0, 18.0, 2.0), (8.0, 2.0, 10.0, 11.0), (0.0, -1.0, 5.0, 3.0)]
TEE_ROBOTS = [("ap", "access_point", (0.8, 1.0)), ("a", "sensing", (2.0, -0.2)),
              ("b", "sensing", (2.0, 1.0)), ("r1", "support", (3.2, -0.2)),
              ("r2", "support", (3.2, 1.0)), ("r3", "support", (3.2, 2.2))]


def test_two_goals_in_different_branches_of_a_tee(tmp_path):
    path = write(tmp_path, TEE, {"east": [17.0, 1.0], "top": [9.0, 10.0]}, TEE_ROBOTS,
                 [("a", "east"), ("b", "top")])
    mission = load_mission(path)
    plan = plan_mission(mission, seed=0)
    final = plan.formations_array()[-1]
    assert np.linalg.norm(final[mission.index("a")] - [17.0, 1.0]) <= 0.5
    assert np.linalg.norm(final[mission.index("b")] - [9.0, 10.0]) <= 0.5
    assert oracle_check(mission, plan) > len(plan.times)


def test_a_robot_starting_behind_passes_the_others(tmp_path):
    """The sensing robot starts west of both relays but has the farthest goal."""
    robots = [("ap", "access_point", (0.8, 1.2)), ("s", "sensing", (2.0, 1.2)),
              ("r1", "support", (3.4, 0.6)), ("r2", "support", (3.4, 1.8))]
    path = write(tmp_path, [(0.0, 0.0, 30.0, 2.4)], {"far": [28.0, 1.2]}, robots,
                 [("s", "far")], a_min=0.5)
    mission = load_mission(path)
    plan = plan_mission(mission, seed=0)
    forms = plan.formations_array()
    s, r1, r2 = (mission.index(r) for r in ("s", "r1", "r2"))
    assert forms[0, s, 0] < min(forms[0, r1, 0], forms[0, r2, 0])
    moved = [r for r in (r1, r2) if np.linalg.norm(forms[-1, r] - forms[0, r]) > 1.0]
    assert moved and all(forms[-1, s, 0] > forms[-1, r, 0] + 1.0 for r in moved)
    oracle_check(mission, plan)


@pytest.mark.parametrize("gap, why", [(None, "walls separate it"), (0.4, "narrower than")])
def test_an_unreachable_goal_fails_before_any_search(tmp_path, gap, why):
    free = [(0.0, 0.0, 10.0, 2.0), (10.5, 0.0, 20.0, 2.0)]  # a wall from x=10 to 10.5
    if gap is not None:  # a slot too narrow for the disc (0.23 m radius + 0.05 clearance)
        free.append((10.0, 0.8, 10.5, 0.8 + gap))
    robots = [("ap", "access_point", (0.8, 1.0)), ("s", "sensing", (2.0, 1.0)),
              ("r1", "support", (3.2, 1.0))]
    mission = load_mission(write(tmp_path, free, {"beyond": [15.0, 1.0]}, robots,
                                 [("s", "beyond")]))
    stages = []
    with pytest.raises(PlanningError) as info:
        plan_mission(mission, seed=0, progress=lambda p: stages.append(p.stage))
    text = str(info.value)
    assert "robot s cannot reach its goal 'beyond'" in text and why in text
    assert "goal" not in stages and "rrt" not in stages  # failed before any search


def test_same_seed_same_plan_on_a_fake_clock(tmp_path):
    path = write(tmp_path, TEE, {"east": [17.0, 1.0], "top": [9.0, 10.0]}, TEE_ROBOTS,
                 [("a", "east"), ("b", "top")])
    mission = load_mission(path)

    def frozen() -> float:
        return 100.0  # time stands still: no stage can hit its deadline

    one = plan_mission(mission, seed=5, clock=frozen)
    two = plan_mission(mission, seed=5, clock=frozen)
    assert one.statistics.deadline_stages == [] and one.statistics.planning_time == 0.0
    assert one.formations == two.formations and one.alpha == two.alpha


def test_a_stage_cut_short_by_the_clock_is_recorded(tmp_path):
    mission = load_mission("levine-corner")
    now = [0.0]

    def racing() -> float:
        now[0] += 5.0  # every reading is 5 s later: the goal search's 40 % of 20 s ends at once
        return now[0]

    with pytest.raises((InfeasibleError, PlanningError)) as info:
        plan_mission(mission, seed=0, time_limit=20.0, clock=racing)
    text = str(info.value)  # the goal search or the RRT ran out of (fake) time, and says so
    assert "cut short by the time limit" in text or "no plan found within the time limit" in text


def test_budget_records_each_stage_that_ran_out_once():
    now = [0.0]
    budget = Budget(10.0, lambda: now[0])
    goal = budget.share(0.4)
    assert goal.deadline == 4.0 and not goal.expired("goal")
    now[0] = 5.0
    assert goal.expired("goal") and goal.expired("goal") and not budget.expired("rrt")
    assert budget.seconds(2.0).deadline == 7.0 and budget.seconds(100.0).deadline == 10.0
    now[0] = 11.0
    assert budget.expired("rrt") and budget.hits == ["goal", "rrt"]


def test_unknown_algorithm_and_absurd_resolution_are_mission_errors(tmp_path):
    mission = load_mission("levine-corner")
    with pytest.raises(MissionError) as info:
        plan_mission(mission, algorithm="prm")
    assert info.value.key_path == "planner.algorithm"
    path = write(tmp_path, TEE, {"east": [17.0, 1.0]}, TEE_ROBOTS[:3], [("a", "east")],
                 planner={"resolution": 1e-9})
    with pytest.raises(MissionError) as info:
        plan_mission(load_mission(path))
    assert info.value.key_path == "planner.resolution"


def test_ctrl_c_inside_the_rrt_stops_it(tmp_path):
    """KeyboardInterrupt raised in an OMPL callback ends the search (it once ran to the limit)."""
    path = write(tmp_path, TEE, {"east": [17.0, 1.0], "top": [9.0, 10.0]}, TEE_ROBOTS,
                 [("a", "east"), ("b", "top")])
    now, seen = [0.0], []

    def clock() -> float:
        now[0] += 0.01
        return now[0]

    def progress(p) -> None:
        seen.append(p.stage)
        if seen.count("rrt") == 2:  # the first is the stage's start, the second from OMPL
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        plan_mission(load_mission(path), seed=0, time_limit=1000.0, clock=clock,
                     progress=progress)
    assert now[0] < 100.0  # stopped at once, not at the (fake) time limit
