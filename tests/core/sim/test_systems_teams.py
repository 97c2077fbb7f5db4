"""The simulated teams' own rules (core/sim/systems.py), one round at a time on lab-tee.

The contract every system keeps is in test_systems_contract.py and the coordinator's logic in
tests/core/control/test_centralized.py; here: which system a name builds, what a robot does
with a command for another robot, a dead coordinator, and the routing the section asks for.
"""

from __future__ import annotations

import numpy as np
import pytest

from commsnav.core.control.configs import WaypointSchedule
from commsnav.core.control.messages import CoordinatorCommand
from commsnav.core.control.received import ReceivedMessage
from commsnav.core.mission import Mission
from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import plan_mission
from commsnav.core.sim.systems import CentralizedTeam, LocalTeam, make_team
from helpers import with_centralized, with_world

AP, RELAY, SCOUT = 0, 1, 2
ALIVE = np.ones(3, dtype=bool)
NOTHING = [[], [], []]


@pytest.fixture(scope="module")
def tee():
    mission = load_mission("lab-tee")
    return mission, WaypointSchedule.from_plan(plan_mission(mission, seed=0))


@pytest.mark.parametrize("name", ["bogus", "zzz", "", "Hybrid"])
def test_an_unknown_system_name_is_an_error_not_some_team(tee, name):
    mission, wp = tee
    with pytest.raises(ValueError, match="unknown system"):
        make_team(name, mission, wp)  # type: ignore[arg-type]


def test_each_name_builds_its_system(tee):
    mission, wp = tee
    hybrid, distributed = make_team("hybrid", mission, wp), make_team("distributed", mission, wp)
    assert isinstance(hybrid, LocalTeam) and isinstance(distributed, LocalTeam)
    assert len(hybrid.configs[0].waypoints) == len(wp.times) > 1
    assert len(distributed.configs[0].waypoints) == 1  # the final formation only
    final = hybrid.configs[SCOUT].waypoints[-1]
    np.testing.assert_array_equal(distributed.configs[SCOUT].waypoints[0], final)
    assert isinstance(make_team("centralized", mission, wp), CentralizedTeam)


def command(robot, target):
    return CoordinatorCommand(robot, 1, np.asarray(target, dtype=float), np.zeros(2), np.full((3, 1), 0.3))


def test_a_robot_acts_only_on_commands_for_itself(tee):
    """A command for the scout that reaches the relay (and one for the ap) leaves the relay still."""
    mission, wp = tee
    team = make_team("centralized", mission, wp)
    far = mission.starts[SCOUT] + [3.0, 0.0]
    inboxes = [[], [ReceivedMessage(command(SCOUT, far), 1, -50.0, 0.0),
                    ReceivedMessage(command(AP, far), 2, -50.0, 0.0)], []]
    out = team.round(0.0, mission.starts, ALIVE, inboxes)
    assert (out.velocity[RELAY] == 0).all() and (out.alpha[RELAY] == 0).all()
    inboxes = [[], [ReceivedMessage(command(RELAY, mission.starts[RELAY] + [1.0, 0.0]), 3, -50.0, 0.1)], []]
    out = team.round(0.1, mission.starts, ALIVE, inboxes)
    assert out.velocity[RELAY, 0] > 0 and out.alpha[RELAY].sum() > 0  # its own command: it goes


def test_a_dead_coordinator_issues_nothing(tee):
    """On the radio, a failed access point neither re-solves nor sends commands; the robots
    still report to it (they cannot know)."""
    mission, wp = tee
    team = make_team("centralized", mission, wp)
    assert isinstance(team, CentralizedTeam)
    out = team.round(0.0, mission.starts, ALIVE, NOTHING)
    assert team.coordinator.solves == 1 and any(m.sender == AP for m in out.outbox)
    dead = np.array([False, True, True])
    out = team.round(0.1, mission.starts, dead, NOTHING)
    assert team.coordinator.solves == 1
    assert not any(m.sender == AP for m in out.outbox)
    assert {m.sender for m in out.outbox} == {RELAY, SCOUT} and all(m.destination == AP for m in out.outbox)


def test_an_ideal_coordinator_sees_everyone_and_needs_no_radio(tee):
    mission, wp = tee
    team = make_team("centralized", with_world(mission, ideal_control=True), wp)
    moved = mission.starts + [[0.0, 0.0], [0.5, 0.0], [0.0, -0.3]]
    out = team.round(0.0, moved, ALIVE, NOTHING)
    np.testing.assert_array_equal(team.known, moved)
    assert out.outbox == () and team.coordinator.solves == 1


def test_the_centralized_section_s_routing_is_the_one_solved(tee):
    """slack_everywhere gives the relay's own chance constraint the slack as well: on lab-tee
    with the relay 1 m and the scout 2 m east, the relay's margin is 0.70 with slack everywhere
    and 0.05 with slack at the sources (measured); planned routing solves nothing."""
    mission, wp = tee
    ideal = with_world(mission, ideal_control=True)
    x = mission.starts + [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    margins = {}
    for routing in ("slack_everywhere", "slack_at_sources"):
        team = make_team("centralized", with_centralized(ideal, routing=routing), wp)
        out = team.round(0.0, x, ALIVE, NOTHING)
        margins[routing] = float(out.margins[RELAY, 0])
        assert team.record() == {"routing": routing, "solves": 1, "infeasible": 0}
    assert margins["slack_everywhere"] > margins["slack_at_sources"] + 0.3
    planned = make_team("centralized", with_centralized(ideal, routing="planned"), wp)
    planned.round(0.0, x, ALIVE, NOTHING)
    assert planned.record()["solves"] == 0


def test_a_system_name_built_at_run_time_is_recognised(tee):
    """Names come from the command line, not only from literals (no identity comparison)."""
    mission, wp = tee
    for name, kind in (("hy", LocalTeam), ("distri", LocalTeam), ("centra", CentralizedTeam)):
        full = name + {"hy": "brid", "distri": "buted", "centra": "lized"}[name]
        assert isinstance(make_team(full, mission, wp), kind)  # type: ignore[arg-type]


def ap_last(mission):
    """lab-tee with its robots listed scout, relay, ap: the access point is robot 2."""
    data = mission.spec.model_dump()
    data["robots"] = data["robots"][::-1]
    return Mission(type(mission.spec).model_validate(data), mission.map, mission.source, mission.digest)


def test_the_coordinator_is_the_access_point_wherever_it_is_listed(tee):
    """Reports go to the access point and its commands to every other robot by radio, also
    when the access point is not robot 0."""
    mission, _ = tee
    mission = ap_last(mission)
    wp = WaypointSchedule.from_plan(plan_mission(mission, seed=0))
    hub = mission.index("ap")
    assert hub == 2
    team = make_team("centralized", mission, wp)
    out = team.round(0.0, mission.starts, ALIVE, NOTHING)
    reports = [m for m in out.outbox if m.destination == hub]
    commands = [m for m in out.outbox if m.sender == hub]
    assert {m.sender for m in reports} == {0, 1}
    assert {m.destination for m in commands} == {0, 1}  # the hub's own command needs no radio
    assert len(out.outbox) == 4


def test_a_failed_robot_does_not_stop_the_robots_after_it(tee):
    mission, wp = tee
    team = make_team("hybrid", mission, wp)
    out = team.round(0.0, mission.starts, np.array([True, False, True]), NOTHING)
    assert {m.sender for m in out.outbox} == {AP, SCOUT}
    assert (out.alpha[RELAY] == 0).all() and (out.velocity[RELAY] == 0).all()
