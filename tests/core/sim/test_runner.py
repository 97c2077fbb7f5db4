"""The simulator end to end: determinism, the hybrid on the corner mission, events.

The measured behaviour of the systems is checked in the simulator as it was before issue 10
(``old_simulator``: the ideal network, free control, no mismatch, the missions' old radio),
which stays selectable; the new world's own tests are in test_world.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from commsnav.core.control.configs import WaypointSchedule
from commsnav.core.metrics import flow_statistics
from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import plan_mission
from commsnav.core.sim.systems import make_team
from helpers import ROOT, old_simulator
from run_checks import IDEAL_BAND, UPPER, checked_run


@pytest.fixture(scope="module")
def corner():
    mission = load_mission("levine-corner")
    plan = plan_mission(mission, seed=0)
    return mission, WaypointSchedule.from_plan(plan)


@pytest.fixture(scope="module")
def old_corner():
    mission = old_simulator(load_mission("levine-corner"))
    plan = plan_mission(mission, seed=0)
    return mission, WaypointSchedule.from_plan(plan)


def run(mission, waypoints, system, seed=0, duration=None, linger=0.0, band=None):
    """A run whose logged poses, statistics and (with ``band``) delivered rate are checked."""
    return checked_run(mission, make_team(system, mission, waypoints), seed, duration, linger, band)


def test_same_seed_same_run(corner):
    mission, wp = corner
    a, out_a = run(mission, wp, "hybrid", seed=3, duration=15, band=(0.0, UPPER))
    b, out_b = run(mission, wp, "hybrid", seed=3, duration=15)
    assert len(a) == len(b)
    for ta, tb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ta.positions, tb.positions)
        np.testing.assert_array_equal(ta.rates, tb.rates)
    assert out_a.to_dict().__repr__() == out_b.to_dict().__repr__()
    c, _ = run(mission, wp, "hybrid", seed=4, duration=15)
    assert any(not np.array_equal(x.rates, y.rates) for x, y in zip(a, c, strict=True))


def test_hybrid_reaches_the_goal_keeping_the_rate(old_corner):
    mission, wp = old_corner
    ticks, out = run(mission, wp, "hybrid", seed=0, band=IDEAL_BAND)
    goal = np.array(mission.map.locations["goal"])
    # measured: goal at ~80 s, rate above a_min 98-99 % of the time, mean rate ~0.75
    assert out.task_done and out.time_to_goal < 150
    # the goal is reached between rounds: the last round's position is up to one round's travel
    # (0.5 m/s x 0.1 s) short of the tolerance
    assert np.linalg.norm(ticks[-1].positions[4] - goal) <= 0.5 + 0.05
    (flow,) = out.flows
    assert flow.fraction_above > 0.85
    assert flow.mean_rate > 0.6
    assert out.collisions == 0
    # the statistics are those of the logged samples
    t = np.array([tk.t for tk in ticks])
    r = np.array([tk.rates[0] for tk in ticks])
    fps = np.array([tk.delivered_fps[0] for tk in ticks])
    assert flow.rate_unit == "share of the stream"  # the bundled corner streams 15 frames/s
    assert flow_statistics(t, r, 0.5, mission.spec.simulation.window, flow.flow, flow.rate_unit, fps) == flow


def test_distributed_gets_stuck_before_the_corner(old_corner):
    """The paper's claim for the purely distributed system: a local minimum in a complex map."""
    mission, wp = old_corner
    ticks, out = run(mission, wp, "distributed", seed=0, duration=150)
    assert not out.task_done
    assert ticks[-1].positions[4, 1] < 2.5  # never turned into the east corridor


def test_centralized_executes_the_plan(old_corner):
    mission, wp = old_corner
    ticks, out = run(mission, wp, "centralized", seed=0, band=IDEAL_BAND)
    assert out.task_done and out.collisions == 0
    waypoints = [int(tk.waypoint[0]) for tk in ticks]
    assert waypoints == sorted(waypoints)  # synchronised: one index for the whole team
    assert all(len(set(tk.waypoint.tolist())) == 1 for tk in ticks)


def test_stall_freezes_exactly_that_robot_for_its_duration():
    mission = old_simulator(load_mission("levine-stall"))
    plan = plan_mission(mission, seed=0)
    wp = WaypointSchedule.from_plan(plan)
    ticks, out = run(mission, wp, "hybrid", seed=0, linger=400.0)
    stalled = np.array([tk.stalled for tk in ticks])
    t = np.array([tk.t for tk in ticks])
    assert stalled[:, [0, 1, 3, 4]].sum() == 0
    on = t[stalled[:, 2]]
    assert on.size > 0
    start, end = on.min(), on.max()
    dt_round = t[1] - t[0]
    assert end - start == pytest.approx(120.0 - dt_round, abs=dt_round + 1e-9)
    frozen = np.array([tk.positions[2] for tk in ticks if start <= tk.t <= end])
    assert np.ptp(frozen, axis=0).max() == 0.0
    # the stall triggered where the mission says: support2 within 1 m of C
    first = next(tk for tk in ticks if tk.stalled[2])
    assert np.linalg.norm(first.positions[2] - np.array(mission.map.locations["C"])) <= 1.0 + 0.05
    assert any("stall" in n for tk in ticks for n in tk.notices)


def test_robot_failure_is_survived_or_reported(tmp_path):
    data = yaml.safe_load((ROOT / "missions" / "levine-corner.yaml").read_text())
    data["map"] = str(ROOT / "maps" / "levine-grw.yaml")
    data["simulation"] = {"duration": 60.0, "events": [
        {"type": "failure", "robot": "support3", "trigger": {"at_time": 20.0}}
    ]}
    path = tmp_path / "fail.yaml"
    path.write_text(yaml.safe_dump(data))
    mission = load_mission(path)
    plan = plan_mission(mission, seed=0)
    wp = WaypointSchedule.from_plan(plan)
    ticks, out = run(mission, wp, "hybrid", seed=0, band=(0.0, UPPER))  # the failed robot carries nothing
    after = [tk for tk in ticks if tk.t >= 20.0]
    assert all(tk.failed[3] for tk in after)
    assert np.ptp(np.array([tk.positions[3] for tk in after]), axis=0).max() == 0.0
    # a failed robot's radio is dead: from the round after its failure it neither sends nor hears
    first, last = after[1].medium, after[-1].medium
    for name in first.NAMES:
        assert getattr(first, name)[3] == getattr(last, name)[3], name
    assert last.data_slots.sum() > first.data_slots.sum()  # while the others go on
    assert any("fail" in n for tk in ticks for n in tk.notices)
    assert out.duration <= 60.0 and len(out.flows) == 1
