"""The simulation loop itself (core/sim/runner.py), driven by a scripted team on lab-tee.

The team is a test driver, not a stand-in for the loop: it commands chosen velocities and
broadcasts, and records what the loop hands it (time, believed positions, alive robots,
inboxes). The loop under test is the real one with the real world, bodies, medium and events.
Short runs (a few simulated seconds): the systems themselves are tested in test_runner.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest
from sim_script import AP, RELAY, SCOUT, K, N, Script, run, still

from commsnav.core.metrics import flow_statistics
from commsnav.core.mission.loader import load_mission
from commsnav.core.sim.truth import TrueWorld
from helpers import with_section, with_world


@pytest.fixture(scope="module")
def tee():
    return load_mission("lab-tee")


@pytest.mark.parametrize("duration", [2.0, 0.95, 1.0])  # 40, 19 and 20 steps of 0.05 s
def test_the_team_runs_at_the_controller_rate_and_the_run_lasts_its_duration(tee, duration):
    team = Script(still())
    ticks, out = run(tee, team, duration=duration)
    period = 1.0 / tee.spec.controller.rate_hz
    times = [tk.t for tk in ticks]
    np.testing.assert_allclose(times, period * np.arange(len(times)), atol=1e-9)
    assert len(times) == int(duration / period + 1e-9) + 1
    assert [c[0] for c in team.calls] == times  # one team round per tick, at its time
    assert out.duration == pytest.approx(duration) and not out.task_done


@dataclass(frozen=True, eq=False)
class WatchedWorld(TrueWorld):
    """The trial's real world, noting the formations its links are drawn at."""

    drawn: list = field(default_factory=list)

    def links(self, positions, rng):
        self.drawn.append(np.array(positions, dtype=float))
        return super().links(positions, rng)


def test_the_channel_is_redrawn_once_per_round_where_the_robots_are(tee):
    """Fast fading is i.i.d. per round and the links follow the robots: one draw at the start and
    one before every later round, at the positions that round sees."""
    for mission in (tee, with_section(tee, "controller", rate_hz=5.0)):
        real = TrueWorld.create(mission, np.random.default_rng(0))
        world = WatchedWorld(real.channel, real.shadow, real.draw, real.fast_std)
        v = still()
        v[RELAY] = [0.3, 0.0]
        ticks, _ = run(mission, Script(v), duration=2.0, world=world)
        assert len(world.drawn) == len(ticks)
        for drawn, tk in zip(world.drawn, ticks, strict=True):
            np.testing.assert_allclose(drawn, tk.positions, atol=1e-12)


def test_robots_move_with_their_held_commands_within_their_speed_limit(tee):
    """The relay told 0.2 m/s east moves 0.2 t, the ap (static in the mission, but the loop
    obeys the team) 0.2 m/s north likewise, the scout stays; told 2 m/s, the relay goes at its
    0.5 m/s limit."""
    v = still()
    v[RELAY] = [0.2, 0.0]
    v[AP] = [0.0, 0.2]
    fast = still()
    fast[RELAY] = [2.0, 0.0]
    ticks, _ = run(tee, Script(v), duration=1.0)
    for tk in ticks:
        np.testing.assert_allclose(tk.positions[RELAY], tee.starts[RELAY] + [0.2 * tk.t, 0.0], atol=1e-9)
        np.testing.assert_array_equal(tk.positions[SCOUT], tee.starts[SCOUT])
    np.testing.assert_allclose(ticks[-1].speed, [0.2, 0.2, 0.0])
    ticks, _ = run(tee, Script(fast), duration=1.0)
    np.testing.assert_allclose(ticks[-1].positions[RELAY], tee.starts[RELAY] + [0.5, 0.0], atol=1e-9)
    assert ticks[-1].speed[RELAY] == pytest.approx(0.5)


def test_the_team_is_given_the_positions_the_robots_believe(tee):
    noisy = with_world(tee, localisation={"std": 0.1, "correlation_time": 0.0})
    team = Script(still())
    ticks, _ = run(noisy, team, duration=1.0)
    errors = np.array([c[1] - tk.positions for c, tk in zip(team.calls, ticks, strict=True)])
    assert 0.05 < errors.std() < 0.15
    exact = Script(still())
    ticks, _ = run(tee, exact, duration=0.5)
    assert all(np.array_equal(c[1], tk.positions) for c, tk in zip(exact.calls, ticks, strict=True))


def test_a_round_s_broadcasts_reach_the_others_by_a_later_round_never_the_first(tee):
    team = Script(still())
    run(tee, team, duration=1.0)
    assert all(not box for box in team.calls[0][3])  # nothing was sent before the first round
    heard = [[m.message.robot for m in box] for _, _, _, boxes in team.calls[1:] for box in boxes]
    assert sum(map(len, heard)) > 0
    for r, (_, _, _, boxes) in enumerate(team.calls):
        for i, box in enumerate(boxes):
            assert all(m.message.robot != i for m in box)  # nobody hears itself
            assert all(m.message.t < team.calls[r][0] for m in box)  # sent at an earlier round


def fail(mission, robot, at):
    return with_world(mission, events=[{"type": "failure", "robot": robot, "trigger": {"at_time": at}}])


def test_a_failed_robot_stops_is_reported_dead_and_falls_silent(tee):
    v = still()
    v[RELAY] = [0.2, 0.0]
    team = Script(v)
    ticks, _ = run(fail(tee, "relay", 0.5), team, duration=2.0)
    for (t, _, alive, boxes), tk in zip(team.calls, ticks, strict=True):
        dead = t >= 0.5 - 1e-9
        assert tk.failed[RELAY] == dead and alive[RELAY] == (not dead)
        assert not tk.failed[[AP, SCOUT]].any()
        if dead:
            assert tk.speed[RELAY] == 0.0
            np.testing.assert_allclose(tk.positions[RELAY], tee.starts[RELAY] + [0.2 * 0.5, 0.0], atol=1e-9)
        if t >= 0.8:  # a round after the failure and the radios' queues
            assert all(m.message.robot != RELAY for box in boxes for m in box)
    assert any("failed" in n for tk in ticks for n in tk.notices)
    c = ticks[-1].medium
    assert c.control_slots[RELAY] <= ticks[5].medium.control_slots[RELAY] + 1


def test_a_robot_driven_into_a_wall_stays_out_and_is_counted_once(tee):
    v = still()
    v[SCOUT] = [0.5, 0.0]  # the partition is 0.5 m east of the scout
    ticks, out = run(tee, Script(v), duration=3.0)
    counts = [tk.collisions for tk in ticks]
    assert counts == sorted(counts) and counts[-1] == 1 == out.collisions
    assert tee.map.discs_free(ticks[-1].positions[[SCOUT]], 0.23 - 1e-9).all()
    assert ticks[-1].positions[SCOUT, 0] < tee.starts[SCOUT, 0] + 0.5


def test_the_run_ends_when_the_task_is_done_plus_the_linger(tee):
    mission = with_section(with_world(tee, medium="ideal"), "task",
                           goals=[{"robot": "relay", "at": "east", "tolerance": 0.4}])
    east = np.array(mission.map.locations["east"])
    for linger in (None, 2.0):  # by default the run ends with the task
        team = Script(still(), goal=(RELAY, east))
        ticks, out = run(mission, team, duration=60.0, linger=linger)
        assert out.task_done and 20.0 < out.time_to_goal < 40.0
        assert out.duration == pytest.approx(out.time_to_goal + (linger or 0.0), abs=0.05 + 1e-9)
        assert ticks[-1].t <= out.duration
        assert np.linalg.norm(ticks[-1].positions[RELAY] - east) < 0.4 + 0.5 * 0.1 + 1e-9
        # the task robot's distance, from the rounds' positions: it drove a straight line
        straight = np.linalg.norm(ticks[-1].positions[RELAY] - mission.starts[RELAY])
        assert straight - 1e-9 <= out.sensing_distance <= straight + 0.01


def test_delivered_rates_come_from_the_routing_and_the_outcome_from_the_ticks(tee):
    """No routing, nothing delivered; the scout sending straight to the ap delivers; the flow's
    statistics are those of the logged rates."""
    ideal = with_world(tee, medium="ideal")
    ticks, out = run(ideal, Script(still()), duration=3.0)
    assert all((tk.rates == 0).all() for tk in ticks)
    alpha = np.zeros((N, N, K))
    alpha[SCOUT, AP, 0] = 1.0
    ticks, out = run(ideal, Script(still(), alpha=alpha), duration=3.0)
    rates = np.array([tk.rates[0] for tk in ticks])
    assert rates[0] == 0.0 and rates[-1] > 0.3
    t = np.array([tk.t for tk in ticks])
    sim = ideal.spec.simulation
    fps = np.array([tk.delivered_fps[0] for tk in ticks])
    want = flow_statistics(t, rates, ideal.spec.flows[0].a_min, sim.window, out.flows[0].flow,
                           out.flows[0].rate_unit, fps)
    assert out.flows[0] == want and want.rate_unit == "share of the stream"  # lab-tee streams
