"""A patrol of a few laps in simulation: the hybrid system completes it, laps counted."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from commsnav.core.control.configs import WaypointSchedule
from commsnav.core.metrics import flow_statistics
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.task import resolve_task, start_progress, update_progress
from commsnav.core.patrol_metrics import below_summary, time_below_near
from commsnav.core.planner import plan_mission
from commsnav.core.sim.runner import run_to_end, simulate
from commsnav.core.sim.systems import make_team
from helpers import ROOT, old_simulator


@pytest.fixture(scope="module")
def two_laps(tmp_path_factory):
    data = yaml.safe_load((ROOT / "missions" / "levine-patrol.yaml").read_text())
    data["map"] = str(ROOT / "maps" / "levine-grw.yaml")
    data["task"]["patrol"]["laps"] = 2
    data["simulation"]["duration"] = 600.0
    path = tmp_path_factory.mktemp("patrol") / "two-laps.yaml"
    path.write_text(yaml.safe_dump(data))
    mission = old_simulator(load_mission(path))
    plan = plan_mission(mission, seed=0)
    return mission, WaypointSchedule.from_plan(plan)


def test_hybrid_completes_a_two_lap_patrol(two_laps):
    mission, wp = two_laps
    ticks = []
    team = make_team("hybrid", mission, wp)
    out = run_to_end(simulate(mission, team, np.random.default_rng(0)), ticks.append)
    task = resolve_task(mission)
    progress = start_progress(task)
    for tick in ticks:  # the task's own progress rule, replayed on the logged positions
        progress = update_progress(task, progress, tick.t, tick.positions)
    assert progress.laps_done == 2 and progress.done
    assert [i for _, i in progress.visits] == list(range(len(task.names))) * 2
    # measured: done at ~405 s, rate above a_min > 99 % of the time, mean ~0.64, no collision
    assert out.task_done and out.time_to_goal < 550
    assert out.collisions == 0
    (flow,) = out.flows
    assert flow.fraction_above > 0.9
    t = np.array([tk.t for tk in ticks])
    rate = np.array([tk.rates[0] for tk in ticks])
    xy = np.array([tk.positions[task.robots[0]] for tk in ticks])
    window = mission.spec.simulation.window
    near = time_below_near(t, rate, 0.3, window, xy, task.goals, task.names)
    assert sum(near.values()) == pytest.approx(flow_statistics(t, rate, 0.3, window, "f").time_below)
    assert set(near) <= set(task.names)


def test_below_summary_text():
    assert below_summary({"A": 7.0, "E": 3.0}, 0.031) == (
        "below a_min 3.1% of the time: 70% near A, 30% near E")
    assert below_summary({}, 0.0) == "never below a_min"
