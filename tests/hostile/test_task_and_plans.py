"""A plan is sound only if it completes the mission's task; a robot has one goal."""

from __future__ import annotations

import json

import pytest

from hostile_kit import mission_data, refused, write_mission


def _edited_plan(tee_plan, tmp_path, edit):
    data = json.loads(tee_plan.read_text())
    edit(data)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))
    return path


def _cut_short(data, keep):
    for key in ("times", "formations", "alpha", "slack"):
        if key in data and isinstance(data[key], list):
            data[key] = data[key][:keep]


@pytest.mark.parametrize("command", ["simulate", "deploy"])
def test_a_plan_that_stops_short_of_the_goal_is_refused(run_cli, tmp_path, tee_plan, command):
    plan = _edited_plan(tee_plan, tmp_path, lambda d: _cut_short(d, 2))
    extra = ["--duration", "1"] if command == "simulate" else ["--dry-run", "--duration", "1"]
    res = run_cli(command, "lab-tee", "--plan", plan, *extra, "-o", tmp_path / "out")
    refused(res, "robot 'scout' ends", "task.goals[0]", "short by", "does not complete the task")
    assert not (tmp_path / "out").exists()


def test_the_whole_plan_is_still_accepted(run_cli, tmp_path, tee_plan):
    res = run_cli("simulate", "lab-tee", "--plan", tee_plan, "--duration", "0.5", "-o", tmp_path / "out")
    assert res.code == 0, res.err


def test_a_patrol_plan_that_skips_a_location_is_refused(tmp_path):
    import numpy as np

    from commsnav.core.mission.loader import load_mission
    from commsnav.core.planner.plan_check import _task_undone

    mission = load_mission("levine-patrol")
    task = mission.spec.task.patrol
    i = mission.ids.index(task.robot)
    points = [mission.point(n) for n in task.sequence]
    forms = np.repeat(mission.starts[None], len(points), axis=0).astype(float)
    forms[:, i] = points
    assert _task_undone(forms, mission) is None  # through every location
    once = [k for k, n in enumerate(task.sequence) if task.sequence.count(n) == 1][-1]  # E, visited once
    problem = _task_undone(np.delete(forms, once, axis=0), mission)
    assert problem and f"task.patrol.sequence[{once}] '{task.sequence[once]}'" in problem, problem


def test_the_route_distance_is_to_the_segments_not_only_the_waypoints():
    import numpy as np

    from commsnav.core.planner.plan_check import _distance_to_route

    route = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert _distance_to_route(np.array([5.0, 0.3]), route) == pytest.approx(0.3)
    assert _distance_to_route(np.array([-3.0, 4.0]), route) == pytest.approx(5.0)
    assert _distance_to_route(np.array([1.0, 1.0]), route[:1]) == pytest.approx(2 ** 0.5)


def test_two_goals_for_one_robot_are_refused(run_cli, tmp_path):
    data = mission_data()
    goal = data["task"]["goals"][0]
    data["task"]["goals"] = [goal, {**goal, "at": "west"}]
    res = run_cli("validate", write_mission(tmp_path / "m.yaml", data))
    refused(res, "task.goals[1].robot", "has a goal already (task.goals[0])")


@pytest.mark.parametrize(("key", "value", "word"), [
    ("confidence", 0.8, "confidence"), ("a_min", 0.11, "a_min"),
])
def test_ignore_digest_still_refuses_a_plan_for_other_flows(run_cli, tmp_path, tee_plan, key, value, word):
    data = mission_data()
    assert data["flows"][0].get(key) != value
    data["flows"][0][key] = value
    mission = write_mission(tmp_path / "other.yaml", data)
    res = run_cli("simulate", mission, "--plan", tee_plan, "--ignore-digest", "--duration", "0.5",
                  "-o", tmp_path / "out")
    refused(res, "the plan does not fit this mission", "flows[0]", f"{word} {value}")
