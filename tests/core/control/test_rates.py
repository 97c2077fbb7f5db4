"""Link-rate models (core/control/rates.py) against channels with known, analytic gradients.

The navigation function's communication obstacle (eq. 7) moves with the robot through these
rates and gradients: a wrong direction of a link, a gradient taken on the wrong axis or with
the wrong sign, or variances mixed up with rates would steer the robots the wrong way. The
channels below are written in closed form, with their exact derivatives, and are deliberately
not reciprocal (the sender's x scales its rate), so that R_out and R_in differ.
"""

from __future__ import annotations

import numpy as np
import pytest

from commsnav.core.control.rates import (
    ChannelRates,
    DistanceRates,
    EvaluatedRates,
    LinkRates,
    RateModel,
)

X = np.array([1.0, 2.0])
OTHERS = np.array([[4.0, 6.0], [-2.0, 1.5], [1.5, -3.0]])


def gain(p: np.ndarray) -> np.ndarray:
    """Sender-dependent gain of the asymmetric channel: 1 + 0.05 x."""
    return 1.0 + 0.05 * p[..., 0]


def matrices(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """mean_ij = gain(x_i) exp(-d / 10), var_ij = gain(x_i)^2 (0.2 d / (6 + d))^2."""
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    g = gain(pos)[:, None]
    return g * np.exp(-d / 10.0), (g * 0.2 * d / (6.0 + d)) ** 2


def exact(x: np.ndarray, others: np.ndarray):
    """R_out, R_in, V_out, V_in at x and their exact gradients in x (each (M,) or (M, 2))."""
    diff = x - others
    d = np.linalg.norm(diff, axis=1)
    u = diff / d[:, None]  # d d / d x
    e = np.exp(-d / 10.0)
    s = 0.2 * d / (6.0 + d)
    ds = 0.2 * 6.0 / (6.0 + d) ** 2
    gx, go = gain(x), gain(others)
    r_out, r_in = gx * e, go * e
    g_r_out = np.array([0.05, 0.0])[None] * e[:, None] + gx * (-e / 10.0)[:, None] * u
    g_r_in = go[:, None] * (-e / 10.0)[:, None] * u
    v_out, v_in = (gx * s) ** 2, (go * s) ** 2
    g_v_out = (2 * gx * 0.05 * s**2)[:, None] * np.array([1.0, 0.0])[None] \
        + (gx**2 * 2 * s * ds)[:, None] * u
    g_v_in = (go**2 * 2 * s * ds)[:, None] * u
    return (r_out, r_in, g_r_out, g_r_in), (v_out, v_in, g_v_out, g_v_in)


def links(points: np.ndarray, others: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reciprocal channel (gain 1) in the ``links(points, others)`` form."""
    d = np.linalg.norm(points[:, None] - others[None], axis=2)
    return np.exp(-d / 10.0), (0.2 * d / (6.0 + d)) ** 2


def test_channel_rates_give_each_direction_and_its_gradient() -> None:
    """Protects: R_out and R_in swapped, a gradient on the wrong axis, sign or step."""
    model = ChannelRates(matrices)
    (r_out, r_in, g_out, g_in), (v_out, v_in, gv_out, gv_in) = exact(X, OTHERS)
    got = model.rates_and_gradients(X, OTHERS)
    for a, b in zip(got, (r_out, r_in, g_out, g_in), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(model.rates(X, OTHERS)[0], r_out, rtol=1e-12)
    np.testing.assert_allclose(model.gradients(X, OTHERS)[1], g_in, rtol=1e-6, atol=1e-9)
    assert not np.allclose(r_out, r_in)  # the test channel is not reciprocal
    var = model.variances_and_gradients(X, OTHERS)
    for a, b in zip(var, (v_out, v_in, gv_out, gv_in), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-10)


def test_link_rates_from_one_call_match_the_exact_reciprocal_channel() -> None:
    """Protects: the five points' offsets or their order, the central difference's 2h."""
    model = LinkRates(links)
    (_, r_in, _, g_in), (_, v_in, _, gv_in) = exact(X, OTHERS)
    # with gain 1 every sender is alike: the exact in-direction of the asymmetric channel at a
    # sender of gain 1 is the reciprocal channel's, both ways
    scale = 1.0 / gain(OTHERS)
    r, g = r_in * scale, g_in * scale[:, None]
    v, gv = v_in * scale**2, gv_in * (scale**2)[:, None]
    got = model.rates_and_gradients(X, OTHERS)
    for a, b in zip(got, (r, r, g, g), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(model.rates(X, OTHERS)[1], r, rtol=1e-12)
    np.testing.assert_allclose(model.gradients(X, OTHERS)[0], g, rtol=1e-6, atol=1e-9)
    for a, b in zip(model.variances_and_gradients(X, OTHERS), (v, v, gv, gv), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-10)


def test_link_rates_return_copies_so_a_caller_cannot_alias_in_and_out() -> None:
    """Protects: R_in returned as the same array as R_out (an in-place edit changes both)."""
    r_out, r_in, g_out, g_in = LinkRates(links).rates_and_gradients(X, OTHERS)
    assert not np.shares_memory(r_out, r_in) and not np.shares_memory(g_out, g_in)
    a, b = LinkRates(links).rates(X, OTHERS)
    assert not np.shares_memory(a, b)
    a, b = DistanceRates(lambda d: np.exp(-d), lambda d: -np.exp(-d)).rates(X, OTHERS)
    assert not np.shares_memory(a, b)


def test_distance_rates_use_the_exact_slope_and_survive_a_coincident_robot() -> None:
    """Protects: the gradient's direction (towards or away from the other robot), the slope
    used, the guard against a zero distance."""
    model = DistanceRates(lambda d: np.exp(-d / 10.0), lambda d: -np.exp(-d / 10.0) / 10.0)
    (_, r_in, _, g_in), _ = exact(X, OTHERS)
    scale = 1.0 / gain(OTHERS)
    r_out, r_back = model.rates(X, OTHERS)
    np.testing.assert_allclose(r_out, r_in * scale, rtol=1e-12)
    np.testing.assert_allclose(r_back, r_in * scale, rtol=1e-12)
    g_out, g_back = model.gradients(X, OTHERS)
    np.testing.assert_allclose(g_out, g_in * scale[:, None], rtol=1e-9)
    np.testing.assert_allclose(g_back, g_out)
    g0, _ = model.gradients(X, np.array([X, X + [3.0, 4.0]]))
    np.testing.assert_array_equal(g0[0], [0.0, 0.0])  # no direction at distance 0, no NaN
    np.testing.assert_allclose(g0[1], -np.exp(-0.5) / 10.0 * np.array([-0.6, -0.8]))


def test_evaluated_rates_answer_what_was_evaluated() -> None:
    """Protects: stored values swapped, variances ignored, or made up when absent."""
    arrays = [np.full(3, v) for v in (1.0, 2.0)] + [np.full((3, 2), v) for v in (3.0, 4.0)]
    var = (np.full(3, 5.0), np.full(3, 6.0), np.full((3, 2), 7.0), np.full((3, 2), 8.0))
    ev = EvaluatedRates(*arrays, variances=var)
    assert [a[0] for a in ev.rates(X, OTHERS)] == [1.0, 2.0]
    assert [a[0, 0] for a in ev.gradients(X, OTHERS)] == [3.0, 4.0]
    assert [a.flat[0] for a in ev.rates_and_gradients(X, OTHERS)] == [1.0, 2.0, 3.0, 4.0]
    assert ev.variances_and_gradients(X, OTHERS) is var
    with pytest.raises(NotImplementedError, match="EvaluatedRates has no rate variances"):
        EvaluatedRates(*arrays).variances_and_gradients(X, OTHERS)
    with pytest.raises(NotImplementedError):
        RateModel().rates(X, OTHERS)
    with pytest.raises(NotImplementedError):
        RateModel().gradients(X, OTHERS)


@pytest.mark.parametrize("d", [0.05, 0.3, 0.9, 2.0])
def test_distance_rates_gradient_is_exact_also_for_close_robots(d):
    """dR/dx = R'(d) (x - y) / d at any distance, below a metre too (the guard against two
    robots at one place must not clamp short links)."""
    model = DistanceRates(rate=lambda r: np.exp(-r / 3.0), slope=lambda r: -np.exp(-r / 3.0) / 3.0)
    x, others = np.array([1.0, 1.0]), np.array([[1.0 + d * 0.6, 1.0 - d * 0.8]])
    g_out, g_in = model.gradients(x, others)
    unit = (x - others[0]) / d
    np.testing.assert_allclose(g_out[0], -np.exp(-d / 3.0) / 3.0 * unit, rtol=1e-9)
    np.testing.assert_allclose(g_in, g_out)


def test_rate_models_are_frozen():
    import dataclasses

    models = [
        DistanceRates(rate=np.exp, slope=np.exp),
        LinkRates(links=lambda p, o: (np.zeros((len(p), len(o))),) * 2),
        ChannelRates(matrices=lambda f: (np.zeros((len(f), len(f))),) * 2),
        EvaluatedRates(np.zeros(1), np.zeros(1), np.zeros((1, 2)), np.zeros((1, 2))),
    ]
    for m in models:
        with pytest.raises(dataclasses.FrozenInstanceError):
            m.h = 1.0  # type: ignore[union-attr]
