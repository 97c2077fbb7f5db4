"""The simulation loop's clocks and bookkeeping (core/sim/runner.py), with the scripted team.

Companion of test_runner_loop.py: the round period in whole steps at any controller rate, the
medium's slots per second, the delivered-rate window, the localisation's correlation per
round, a drive refused by a wall, stall and failure together, the end of the run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from sim_script import AP, RELAY, SCOUT, K, N, Script, run, still

from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.variants import with_load
from commsnav.core.mission.world_spec import KinematicsSpec
from helpers import with_section, with_world


@pytest.fixture(scope="module")
def tee():
    return load_mission("lab-tee")


@pytest.mark.parametrize(("rate_hz", "every"), [(3.0, 7), (5.0, 4), (20.0, 1), (40.0, 1)])
def test_rounds_fall_on_the_step_nearest_the_controller_period(tee, rate_hz, every):
    """3 Hz with 0.05 s steps: a round every 7 steps (0.35 s, the nearest to 1/3 s); a
    controller faster than the step runs at every step."""
    mission = with_section(tee, "controller", rate_hz=rate_hz)
    ticks, _ = run(mission, Script(still()), duration=2.1)
    times = np.array([tk.t for tk in ticks])
    np.testing.assert_allclose(times, 0.05 * every * np.arange(len(times)), atol=1e-9)


def test_the_medium_carries_packet_rate_slots_per_second(tee):
    """The scout, a backlogged source, routes all its airtime to the ap: it sends in every slot
    of the run (50 slots/s here) unless it defers or carries control frames, never more."""
    alpha = np.zeros((N, N, K))
    alpha[SCOUT, AP, 0] = 1.0
    ticks, _ = run(with_load(tee, "saturate"), Script(still(), alpha=alpha), duration=2.0)
    c = ticks[-1].medium
    slots = 2.0 * tee.spec.simulation.packet_rate
    sent = c.data_slots[SCOUT] + c.control_slots[SCOUT] + c.deferred[SCOUT]
    assert 0.9 * slots <= sent <= slots + 1


def test_the_delivered_rate_is_averaged_over_the_mission_s_window(tee):
    """Routing on for the first second, then off: the logged rate falls to 0 exactly one window
    (2 s) after the last delivery, not before."""
    mission = with_world(tee, medium="ideal")

    @dataclasses.dataclass
    class OnThenOff(Script):
        def round(self, t, positions, alive, inboxes):
            self.alpha = np.zeros((N, N, K))
            if t < 1.0 - 1e-9:
                self.alpha[SCOUT, AP, 0] = 1.0
            return super().round(t, positions, alive, inboxes)

    ticks, _ = run(mission, OnThenOff(still()), duration=4.0)
    rate = {round(tk.t, 2): float(tk.rates[0]) for tk in ticks}
    window = mission.spec.simulation.window
    assert rate[0.9] > 0.8  # a 1 m link
    assert rate[round(1.0 + window - 0.2, 2)] > 0.0
    assert rate[round(1.0 + window + 0.1, 2)] == 0.0


def test_the_localisation_error_is_correlated_over_one_round_time(tee):
    """tau = 1 s and 0.1 s rounds: consecutive rounds' errors correlate by exp(-0.1)."""
    mission = with_world(tee, localisation={"std": 0.1, "correlation_time": 1.0})
    team = Script(still())
    ticks, _ = run(mission, team, duration=40.0)
    err = np.array([c[1] - tk.positions for c, tk in zip(team.calls, ticks, strict=True)])
    a, b = err[:-1].ravel(), err[1:].ravel()
    assert np.corrcoef(a, b)[0, 1] == pytest.approx(math.exp(-0.1), abs=0.04)


def drive_mission(tee):
    return with_world(tee, kinematics=KinematicsSpec(model="differential_drive"))


@pytest.mark.parametrize(("robot", "direction"), [(SCOUT, 1.0), (AP, -1.0)])
def test_a_drive_refused_by_a_wall_stays_and_drives_off_again(tee, robot, direction):
    """The scout east into the partition, the ap west into the end wall: refused, they stay
    outside the wall; told the other way they leave at once, without a jump (the drive keeps
    the pose the world kept, not the refused one)."""
    mission = drive_mission(tee)

    @dataclasses.dataclass
    class IntoAndBack(Script):
        def round(self, t, positions, alive, inboxes):
            self.velocity = still()
            self.velocity[robot] = [0.4 * direction * (1 if t < 3.0 else -1), 0.0]
            return super().round(t, positions, alive, inboxes)

    ticks, out = run(mission, IntoAndBack(still()), duration=5.0)
    x = np.array([tk.positions[robot] for tk in ticks])
    assert out.collisions >= 1
    assert mission.map.discs_free(x, 0.23 - 1e-9).all()
    step = np.linalg.norm(np.diff(x, axis=0), axis=1)
    assert step.max() <= 0.8 * 0.1 * 1.5  # never faster than its wheels allow
    at_wall = x[round(3.0 / 0.1)]
    back = x[-1]
    assert direction * (at_wall[0] - back[0]) > 0.3  # it drove off the wall


def test_a_freely_driving_drive_advances_with_its_command(tee):
    v = still()
    v[RELAY] = [0.3, 0.0]
    ticks, _ = run(drive_mission(tee), Script(v), duration=3.0)
    moved = ticks[-1].positions[RELAY] - tee.starts[RELAY]
    assert 0.7 < moved[0] < 0.9 + 1e-9 and abs(moved[1]) < 0.05  # 0.3 m/s for 3 s, less the start


def test_a_stalled_robot_that_fails_stays_stopped(tee):
    """Stall and failure at once: frozen either way (not "stalled xor failed")."""
    events = [{"type": "motor_stall", "robot": "relay", "trigger": {"at_time": 0.2}, "duration": 5.0},
              {"type": "failure", "robot": "relay", "trigger": {"at_time": 0.5}}]
    v = still()
    v[RELAY] = [0.3, 0.0]
    ticks, _ = run(with_world(tee, events=events), Script(v), duration=2.0)
    after = [tk for tk in ticks if tk.t >= 0.2 + 1e-9]
    assert all(tk.speed[RELAY] == 0.0 for tk in after)
    assert np.ptp(np.array([tk.positions[RELAY] for tk in after]), axis=0).max() == 0.0
    assert after[-1].stalled[RELAY] and after[-1].failed[RELAY]


def test_the_side_channel_delivers_to_the_robots_that_are_alive(tee):
    team = Script(still())
    run(with_world(tee, ideal_control=True), team, duration=1.0)
    assert sum(len(box) for _, _, _, boxes in team.calls for box in boxes) > 0


def test_the_run_ends_at_the_first_step_at_or_after_the_task_plus_the_linger(tee):
    mission = with_section(with_world(tee, medium="ideal"), "task",
                           goals=[{"robot": "relay", "at": "east", "tolerance": 0.4}])
    east = np.array(mission.map.locations["east"])
    _, out = run(mission, Script(still(), goal=(RELAY, east)), duration=60.0)
    assert out.duration == out.time_to_goal  # no linger: the step the task is done
    _, out = run(mission, Script(still(), goal=(RELAY, east)), duration=60.0, linger=1.33)
    assert 0.0 <= out.duration - (out.time_to_goal + 1.33) < 0.05


def test_the_sensing_distance_is_the_first_task_robot_s(tee):
    mission = with_section(tee, "task", goals=[{"robot": "relay", "at": "east", "tolerance": 0.4},
                                               {"robot": "scout", "at": "top", "tolerance": 0.4}])
    v = still()
    v[RELAY] = [0.3, 0.0]
    _, out = run(mission, Script(v), duration=2.0)
    assert out.sensing_distance == pytest.approx(0.6, abs=1e-6)


def test_ticks_and_team_outputs_cannot_be_changed_after_the_fact(tee):
    ticks, _ = run(tee, Script(still()), duration=0.2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ticks[0].t = 5.0  # type: ignore[misc]
    out = Script(still()).round(0.0, tee.starts, np.ones(N, bool), [[], [], []])
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.velocity = still()  # type: ignore[misc]


@pytest.mark.parametrize("robot", [SCOUT, RELAY])  # the partition in ~20 steps, the east end in ~500
def test_nothing_moves_after_the_last_step(tee, robot):
    """The outcome counts what the run did up to its duration: a contact the next move would
    make is not in it (no extra step after the last one, however many steps)."""
    mission = with_section(tee, "controller", rate_hz=20.0)  # a tick at every step
    v = still()
    v[robot] = [0.5, 0.0]
    ticks, _ = run(mission, Script(v), duration=30.0)
    hit = next(s for s, tk in enumerate(ticks) if tk.collisions)  # the move of step hit - 1
    _, out = run(mission, Script(v), duration=0.05 * (hit - 1))
    assert out.collisions == 0
    _, out = run(mission, Script(v), duration=0.05 * hit)
    assert out.collisions == 1
