"""Every robot's controller configuration is built from the mission (core/control/configs.py).

The simulator and the onboard agent both take their robots' settings from here, so a setting
that lands in the wrong field, or a robot given another robot's flows, waypoints or footprint,
would run every system with it and no end-to-end test would name the cause.
"""

from __future__ import annotations

from statistics import NormalDist

import numpy as np
import pytest

from commsnav.core.control.configs import WaypointSchedule, controller_configs, obstacle_z, power_ratio
from commsnav.core.control.dual_routing import local_flows
from commsnav.core.maps import nearest_wall
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.team import routing_spec

SETTINGS = {  # every value distinct from its default and from the others
    "controller.delta": 0.41,
    "controller.kappa": 5.5,
    "controller.tolerance_e": 0.07,
    "controller.gain": 0.8,
    "controller.alpha_penalty": 0.03,
    "controller.utility_offset": 0.2,
    "controller.relay_utility": 0.25,
    "controller.rates": "learnt",
    "controller.rate_memory": 3.0,
    "controller.rate_hz": 5.0,  # whole motion steps of simulation.dt (4 of 0.05 s)
    "controller.rate_prior": 0.5,
    "controller.rssi_prior": True,
    "planner.clearance": 0.09,
    "planner.safe_distance": 0.7,
    "planner.waypoint_step": 1.3,
    "robots[1].radius": 0.17,
    "robots[1].max_speed": 0.35,
    "robots[2].radius": 0.21,
    "robots[2].max_speed": 0.45,
}


def schedule_of(mission, waypoints: int = 3) -> WaypointSchedule:
    rng = np.random.default_rng(4)
    n, k = len(mission.spec.robots), len(mission.spec.flows)
    forms = np.array([r.start for r in mission.spec.robots])[None] + rng.uniform(-0.2, 0.2, (waypoints, n, 2))
    return WaypointSchedule(np.arange(waypoints) * 7.0, forms, rng.uniform(0, 0.3, (waypoints, n, n, k)))


def test_every_controller_setting_reaches_its_parameter():
    mission = load_mission("lab-tee", SETTINGS)
    schedule = schedule_of(mission)
    configs = controller_configs(mission, schedule)
    assert [c.index for c in configs] == [0, 1, 2]
    for i, (c, robot) in enumerate(zip(configs, mission.spec.robots, strict=True)):
        assert c.n == 3 and c.delta == 0.41 and c.static == robot.is_static
        assert (c.nav.kappa, c.nav.tolerance_e, c.nav.gain) == (5.5, 0.07, 0.8)
        assert c.nav.clearance == pytest.approx(robot.radius + 0.09)  # the robot's own footprint
        assert (c.nav.separation, c.nav.step, c.nav.v_max) == (0.7, 1.3, robot.max_speed)
        assert (c.dual.c, c.dual.e_u, c.dual.relay_w) == (0.03, 0.2, 0.25)
        np.testing.assert_array_equal(c.waypoints, schedule.formations[:, i, :])
        np.testing.assert_array_equal(c.times, schedule.times)
        assert c.learning is not None
        assert c.learning.memory == pytest.approx(3.0 * 5.0)  # seconds x rounds per second
        assert c.learning.prior_weight == pytest.approx(0.5 * 15.0)
        assert c.learning.ratio_at_dbm is not None
    assert [c.nav.v_max for c in configs][1:] == [0.35, 0.45]
    assert [c.static for c in configs] == [True, False, False]  # the access point stays


def test_each_robot_gets_its_own_flows_and_the_maps_walls():
    mission = load_mission("office-two-scouts")
    configs = controller_configs(mission, schedule_of(mission))
    spec = routing_spec(mission)
    for i, c in enumerate(configs):
        mine = local_flows(spec.flows, i)
        np.testing.assert_array_equal(c.flows.source, mine.source)
        np.testing.assert_array_equal(c.flows.a_min, mine.a_min)
        np.testing.assert_array_equal(c.flows.destination, [f.destination for f in spec.flows])
    sources = [i for i, c in enumerate(configs) if c.flows.source.any()]
    assert sorted(sources) == sorted({f.source for f in spec.flows}) and len(sources) == 2
    x = np.array([3.0, 1.0])
    d, g = configs[1].walls(x)
    d_ref, g_ref = nearest_wall(mission.map.walls, x)
    assert d == pytest.approx(d_ref)
    np.testing.assert_allclose(g, g_ref)


def test_model_rates_have_no_estimator_and_rssi_prior_off_has_no_ratio():
    off = load_mission("lab-tee", {"controller.rates": "model"})
    assert all(c.learning is None for c in controller_configs(off, schedule_of(off)))
    plain = load_mission("lab-tee", {"controller.rates": "learnt", "controller.rssi_prior": False})
    assert all(
        c.learning is not None and c.learning.ratio_at_dbm is None
        for c in controller_configs(plain, schedule_of(plain))
    )


def test_the_distributed_baselines_schedule_is_the_final_formation_at_time_zero():
    mission = load_mission("lab-tee")
    schedule = schedule_of(mission, waypoints=4)
    final = schedule.final()
    np.testing.assert_array_equal(final.times, [0.0])
    np.testing.assert_array_equal(final.formations, schedule.formations[-1:])
    np.testing.assert_array_equal(final.alphas, schedule.alphas[-1:])


@pytest.mark.parametrize("d", [1.0, 4.0, 9.0, 20.0])
def test_power_ratio_is_the_channels_rate_at_that_received_power(d):
    """The learnt-rate prior that follows the RSSI: a message heard at the power the model
    gives distance d has the model's reception ratio at d (the noise floor counted once)."""
    channel = load_mission("lab-tee").channel()
    rssi = float(channel.snr_db(np.array([d]), np.zeros(1))[0]) + channel.noise_dbm
    mean, _ = channel.rate_of(np.array([d]), np.zeros(1))
    assert power_ratio(channel)(rssi) == pytest.approx(float(mean[0]), abs=1e-9)


def test_robust_obstacle_z_is_the_strictest_flow_confidence_for_every_flow():
    mission = load_mission("office-two-scouts", {"controller.obstacle_margin": "robust",
                                                 "flows[0].confidence": 0.9, "flows[1].confidence": 0.75})
    z = obstacle_z(mission)
    assert z == pytest.approx((NormalDist().inv_cdf(0.9),) * 2)
