"""The communication obstacle's margin (eq. 7): the paper's mean, or mean minus z sd."""

from __future__ import annotations

from statistics import NormalDist

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from commsnav.core.channel import FinkChannel
from commsnav.core.control.configs import WaypointSchedule, controller_configs, obstacle_z
from commsnav.core.control.controller import start_state, step
from commsnav.core.control.dual_routing import LocalFlows
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.control.navigation import CommTerm, communication_obstacle
from commsnav.core.control.rates import ChannelRates, EvaluatedRates, LinkRates
from commsnav.core.control.received import ReceivedMessage
from commsnav.core.mission.loader import load_mission

WALLS = np.array([[5.0, -1.0, 5.0, 1.0], [2.0, 3.0, 8.0, 3.0]])
CHANNEL = FinkChannel(l0_dbm=-46.0, wall_loss_db=6.0, walls=WALLS, wall_weights=np.ones(2),
                      variance="saturating")
OTHERS = np.array([[0.0, 0.0], [9.0, 1.5], [4.0, 6.0]])
SOURCE = LocalFlows(np.array([0.5]), np.array([0]), np.array([True]))
A_OUT = np.array([[0.6], [0.2], [0.0]])
A_IN = np.array([[0.0], [0.1], [0.3]])
E = 0.05


def term(z: tuple[float, ...], rates=None) -> CommTerm:
    return CommTerm(A_OUT, A_IN, SOURCE, 3, rates or LinkRates(CHANNEL.links), z)


def by_hand(x: np.ndarray, z: float) -> float:
    """Eq. 7 at the source from the channel's matrices: a - z sd - a_min + e."""
    mean, var = CHANNEL.matrices(np.vstack([x, OTHERS]))
    a = mean[0, 1:] @ A_OUT[:, 0] - mean[1:, 0] @ A_IN[:, 0]
    sd = np.sqrt(var[0, 1:] @ A_OUT[:, 0] ** 2 + var[1:, 0] @ A_IN[:, 0] ** 2)
    return float(a - z * sd - 0.5 + E)


@settings(max_examples=25, deadline=None)
@given(st.floats(1.0, 8.0), st.floats(-0.5, 2.5), st.sampled_from([0.0, 0.84, 2.0]))
def test_robust_margin_is_mean_minus_z_sd_and_its_gradient_is_exact(x0, y0, z) -> None:
    x = np.array([x0, y0])
    value, grad = communication_obstacle(x, OTHERS, term((z,)), E)
    assert value == pytest.approx(by_hand(x, z), abs=1e-9)

    def fd(h: float) -> np.ndarray:
        return np.array([(by_hand(x + d, z) - by_hand(x - d, z)) / (2 * h) for d in np.eye(2) * h])

    # where a link's line crosses a wall end the model jumps (no derivative): skip those points
    assume(np.allclose(fd(1e-3), fd(1e-4), atol=1e-3))
    np.testing.assert_allclose(grad, fd(1e-5), atol=1e-4)


def test_mean_margin_is_the_papers_eq_7_and_robust_is_stricter() -> None:
    x = np.array([3.0, 0.5])
    mean_value, _ = communication_obstacle(x, OTHERS, term(()), E)
    assert mean_value == pytest.approx(by_hand(x, 0.0), abs=1e-12)
    robust_value, _ = communication_obstacle(x, OTHERS, term((0.84,)), E)
    assert robust_value < mean_value - 0.01


def test_every_rate_model_with_variances_agrees() -> None:
    x = np.array([3.0, 0.5])
    slow = ChannelRates(CHANNEL.matrices).variances_and_gradients(x, OTHERS)
    fast = LinkRates(CHANNEL.links).variances_and_gradients(x, OTHERS)
    for a, b in zip(slow, fast, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    rates = LinkRates(CHANNEL.links)
    evaluated = EvaluatedRates(*rates.rates_and_gradients(x, OTHERS), variances=fast)
    v1, _ = communication_obstacle(x, OTHERS, term((1.0,), evaluated), E)
    v2, _ = communication_obstacle(x, OTHERS, term((1.0,), rates), E)
    assert v1 == v2
    with pytest.raises(NotImplementedError):
        EvaluatedRates(*fast).variances_and_gradients(x, OTHERS)


def test_the_mission_option_reaches_every_robots_controller() -> None:
    plain = load_mission("levine-corner")
    assert plain.spec.controller.obstacle_margin == "mean" and obstacle_z(plain) == ()
    robust = load_mission("levine-corner", {"controller.obstacle_margin": "robust"})
    z80 = NormalDist().inv_cdf(0.8)
    assert obstacle_z(robust) == pytest.approx((z80,))
    given_z = load_mission("levine-corner", {"controller.obstacle_margin": "robust",
                                             "controller.obstacle_z": 2.0})
    starts = np.array([[r.start for r in given_z.spec.robots]])
    schedule = WaypointSchedule(np.zeros(1), starts, np.zeros((1, 5, 5, 1)))
    configs = controller_configs(given_z, schedule)
    assert all(c.nav.obstacle_z == (2.0,) for c in configs)


def test_robust_obstacle_stops_the_source_nearer_its_relay() -> None:
    """The sensing robot drives 17 m down the hallway away from the others (who stay at their
    starts): the robust obstacle holds it where the mean margin minus z sd reaches a_min - e
    (measured: x = 16.7 m), the mean one lets it reach the goal at x = 20 m. Every broadcast
    arrives here, so learnt rates would be 1: the model's rates (``controller.rates: model``)."""
    finals = {}
    for option in ("mean", "robust"):
        mission = load_mission("levine-corner", {"controller.obstacle_margin": option,
                                                 "controller.rates": "model"})
        starts = np.array([[r.start for r in mission.spec.robots]])
        goal = starts.copy()
        goal[0, 4] = [20.0, 1.0]  # far down the hallway: the link must stop it
        schedule = WaypointSchedule(np.zeros(1), goal, np.zeros((1, 5, 5, 1)))
        cfgs = controller_configs(mission, schedule)
        pos = starts[0].copy()
        states = [start_state(c) for c in cfgs]
        out: list[NeighbourMessage] = []
        for r in range(900):
            t = r * 0.1
            new_out = []
            for i, c in enumerate(cfgs):
                inbox = [ReceivedMessage(m, r, None, t) for m in out if m.sender != i]
                states[i], v, msg = step(c, states[i], t, pos[i], inbox)
                new_out.append(msg)
                if i == 4:  # only the sensing robot moves
                    pos[i] = pos[i] + 0.1 * v
            out = new_out
        finals[option] = float(pos[4, 0])
    assert finals["robust"] < finals["mean"] - 1.0, finals
