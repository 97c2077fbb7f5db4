"""Every system in SYSTEMS keeps the Team contract (as Gymnasium's checker does for envs).

Each system is driven directly through ``Team.round`` in a small synthetic world (positions
integrate the commanded velocities, a fixed link-success matrix, the messages of a round
carried to the next by the free side channel), so the contract is checked on the protocol
alone: output shapes and ranges, the same seed gives the same rounds, static robots never
move, a failed robot neither moves nor routes (nor sends). Every system is checked with its
control messages on the medium (the default) and on the ideal side channel.
"""

from __future__ import annotations

import numpy as np
import pytest

from commsnav.core.control.configs import WaypointSchedule
from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import plan_mission
from commsnav.core.sim.systems import SYSTEMS, make_team
from helpers import drive_team, with_world

ROUNDS = 60
DT = 0.1


@pytest.fixture(scope="module", params=["messages", "ideal"])
def tee(request):
    mission = load_mission("lab-tee")
    schedule = WaypointSchedule.from_plan(plan_mission(mission, seed=0))
    if request.param == "ideal":
        mission = with_world(mission, ideal_control=True)
    return mission, schedule


def drive(mission, schedule, system, seed, fail_at=None, failed_robot=None):
    team = make_team(system, mission, schedule)
    outputs, _ = drive_team(team, mission.starts, ROUNDS, seed=seed, dt=DT, failed=failed_robot,
                            fail_at=ROUNDS if fail_at is None else fail_at)
    return outputs


@pytest.mark.parametrize("system", SYSTEMS)
def test_outputs_have_the_documented_shapes_and_ranges(tee, system):
    mission, schedule = tee
    n, k = len(mission.ids), len(mission.spec.flows)
    for out in drive(mission, schedule, system, seed=1):
        assert out.velocity.shape == (n, 2) and np.isfinite(out.velocity).all()
        assert out.alpha.shape == (n, n, k) and out.margins.shape == (n, k)
        assert out.waypoint.shape == (n,) and out.waypoint.dtype.kind == "i"
        assert (out.alpha >= 0).all() and (out.alpha <= 1).all()
        assert (out.alpha.sum(axis=(1, 2)) <= 1 + 1e-9).all()  # eq. 2 time sharing
        assert (np.diagonal(out.alpha, axis1=0, axis2=1) == 0).all()  # no self loops
        assert ((out.waypoint >= 0) & (out.waypoint < len(schedule.times))).all()
        speeds = np.linalg.norm(out.velocity, axis=1)
        limits = np.array([r.max_speed for r in mission.spec.robots])
        assert (speeds <= limits + 1e-9).all()


@pytest.mark.parametrize("system", SYSTEMS)
def test_same_seed_gives_the_same_rounds(tee, system):
    mission, schedule = tee
    a = drive(mission, schedule, system, seed=5)
    b = drive(mission, schedule, system, seed=5)
    for oa, ob in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa.velocity, ob.velocity)
        np.testing.assert_array_equal(oa.alpha, ob.alpha)
        np.testing.assert_array_equal(oa.waypoint, ob.waypoint)


@pytest.mark.parametrize("system", SYSTEMS)
def test_static_robots_never_move(tee, system):
    mission, schedule = tee
    static = [i for i, r in enumerate(mission.spec.robots) if r.is_static]
    assert static, "lab-tee has an access point"
    for out in drive(mission, schedule, system, seed=2):
        assert (out.velocity[static] == 0).all()


@pytest.mark.parametrize("system", SYSTEMS)
def test_a_failed_robot_neither_moves_nor_routes(tee, system):
    mission, schedule = tee
    scout = mission.index("scout")
    outs = drive(mission, schedule, system, seed=3, fail_at=30, failed_robot=scout)
    active = any(np.linalg.norm(o.velocity[scout]) > 0 and o.alpha[scout].sum() > 0 for o in outs[:30])
    assert active, "the scout moves and routes before it fails (otherwise the check below is empty)"
    for out in outs[30:]:
        assert (out.velocity[scout] == 0).all()
        assert (out.alpha[scout] == 0).all()  # it transmits nothing
        assert all(m.sender != scout for m in out.outbox)


@pytest.mark.parametrize("system", SYSTEMS)
def test_every_message_names_a_real_sender_and_destination(tee, system):
    mission, schedule = tee
    n = len(mission.ids)
    sent = [m for out in drive(mission, schedule, system, seed=4) for m in out.outbox]
    ideal_coordinator = system == "centralized" and mission.spec.simulation.control_is_ideal
    assert bool(sent) != ideal_coordinator, "every system talks, but an ideal coordinator needs no radio"
    for m in sent:
        assert 0 <= m.sender < n
        assert m.destination is None or (0 <= m.destination < n and m.destination != m.sender)
