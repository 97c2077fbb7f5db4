"""Direct, fast tests of the routing objective's closed-form pieces (eq. 10 and 12).

Each piece is checked against an independent computation: eq. 1 with loops, the maximiser of
``U(a) - lambda a`` on a grid, and the dual Hessian's diagonal by finite differences of the
dual gradient over the whole network. With tests/core/control/test_dual_routing_direct.py the
mutation subset of ``core/control/routing_objective.py`` and ``dual_routing.py``
(bench/mutation.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from commsnav.core.control.dual_routing import (
    DualParams,
    LocalFlows,
    local_flows,
    network_margins,
    project_capped_simplex,
    projection_slope,
)
from commsnav.core.control.routing_objective import (
    hessian_diagonal,
    margin_target,
    margins_from_rows,
    preconditioner,
    utility_shift,
    utility_weight,
)
from commsnav.core.routing import Flow


def eq1_loops(alpha: np.ndarray, rates: np.ndarray, dest: np.ndarray) -> np.ndarray:
    """Eq. 1 for every robot and flow with explicit loops (the in-term dropped at dest)."""
    n, _, k = alpha.shape
    out = np.zeros((n, k))
    for i in range(n):
        for f in range(k):
            out[i, f] = sum(alpha[i, j, f] * rates[i, j] for j in range(n))
            if i != dest[f]:
                out[i, f] -= sum(alpha[j, i, f] * rates[j, i] for j in range(n))
    return out


# --- the objective's pieces (routing_objective.py) -----------------------------------------


def test_local_flows_put_the_requirement_and_the_utility_at_the_source_only() -> None:
    """Protects: a_min or the source flag given to a relay or the destination (U at every node)."""
    flows = (Flow(2, 0, 0.4), Flow(1, 0, 0.3))
    f2, f1, f0 = (local_flows(flows, i) for i in (2, 1, 0))
    np.testing.assert_array_equal(f2.a_min, [0.4, 0.0])
    np.testing.assert_array_equal(f2.source, [True, False])
    np.testing.assert_array_equal(f1.a_min, [0.0, 0.3])
    np.testing.assert_array_equal(f1.source, [False, True])
    np.testing.assert_array_equal(f0.a_min, [0.0, 0.0])
    assert not f0.source.any()
    np.testing.assert_array_equal(f0.destination, [0, 0])
    p = DualParams(w=2.0, relay_w=0.25)
    np.testing.assert_array_equal(utility_weight(f2, p), [2.0, 0.25])
    assert (utility_weight(f0, DualParams()) == 0.0).all()  # relay utility 0 by default


def argmax_on_grid(lam: float, a_min: float, weight: float, shift: float) -> float:
    """Maximiser of ``weight log(a - shift) - lam a`` over a fine grid of [a_min, max(1, a_min)]."""
    grid = np.linspace(a_min, max(1.0, a_min), 200_001)
    value = (weight * np.log(grid - shift) if weight > 0 else 0.0) - lam * grid
    return float(grid[int(np.argmax(value))])


@pytest.mark.parametrize("margin_utility", [True, False])
@pytest.mark.parametrize("source", [True, False])
@pytest.mark.parametrize("lam", [0.0, 0.5, 1.5, 3.0, 7.0, 40.0])
def test_margin_target_maximises_u_minus_lambda_a(lam, source, margin_utility) -> None:
    """The closed form equals a grid search of ``U(a) - lambda a`` on [a_min, 1]: U = w log(a -
    a_min + e_u) at the source (w log(a + e_u) without margin_utility), relay_w log(a + e_u) at
    a relay. Protects: the shift, the weight, the clip to [a_min, 1], the lambda = 0 branch."""
    a_min = 0.3 if source else 0.0
    fl = LocalFlows(np.array([a_min]), np.array([0]), np.array([source]))
    p = DualParams(w=1.5, relay_w=0.7, e_u=0.1, margin_utility=margin_utility)
    weight = 1.5 if source else 0.7
    shift = (a_min if margin_utility else 0.0) - 0.1
    np.testing.assert_allclose(utility_shift(fl, p), [shift])
    got = margin_target(np.array([lam]), fl, p)[0]
    assert got == pytest.approx(argmax_on_grid(lam, a_min, weight, shift), abs=2e-5)


def test_margin_target_without_utility_is_the_requirement_and_above_one_is_the_requirement():
    """Weight 0 (a relay by default): the maximiser of -lambda a is a_min, for any lambda; a
    requirement above 1 is both bounds. Protects: the weight-0 branch and the upper bound."""
    relay = LocalFlows(np.array([0.0, 0.0]), np.array([0, 0]), np.array([False, False]))
    for lam in (0.0, 0.3, 5.0):
        np.testing.assert_array_equal(margin_target(np.array([lam, lam]), relay, DualParams()),
                                      [0.0, 0.0])
    big = LocalFlows(np.array([1.2]), np.array([0]), np.array([True]))
    for lam in (0.0, 0.01, 100.0):
        assert margin_target(np.array([lam]), big, DualParams())[0] == pytest.approx(1.2)


def test_margins_from_rows_is_eq_1_and_drops_the_in_term_at_the_destination() -> None:
    """Protects: a sign, a transposed rate, the in-term kept at the destination."""
    rng = np.random.default_rng(3)
    n, k = 4, 2
    alpha = rng.uniform(0, 0.3, (n, n, k))
    for i in range(n):
        alpha[i, i] = 0.0
    rates = rng.uniform(0.2, 1.0, (n, n))
    dest = np.array([0, 2])
    ref = eq1_loops(alpha, rates, dest)
    np.testing.assert_allclose(network_margins(alpha, rates, dest), ref, atol=1e-12)
    for i in range(n):
        fl = LocalFlows(np.zeros(k), dest, np.zeros(k, dtype=bool))
        got = margins_from_rows(alpha[i], alpha[:, i], rates[i], rates[:, i], i, fl)
        np.testing.assert_allclose(got, ref[i], atol=1e-12)


def network_rows(lam: np.ndarray, rates: np.ndarray, c: float, dest: np.ndarray) -> np.ndarray:
    """Every robot's routing (12) for the duals ``lam`` (N, K): alpha (N, N, K)."""
    n = lam.shape[0]
    rows = []
    for j in range(n):
        y = rates[j][:, None] * (lam[j][None, :] - lam) / (2.0 * c)
        y[j] = 0.0
        rows.append(project_capped_simplex(y))
    alpha = np.stack(rows)
    for f, d in enumerate(dest):
        alpha[d, :, f] = 0.0
    return alpha


@pytest.mark.parametrize("seed", range(8))
def test_hessian_diagonal_is_the_slope_of_the_dual_gradient(seed: int) -> None:
    """hessian_diagonal (from local data: own row, the neighbours' slopes, the target) equals
    the finite-difference derivative of robot i's dual gradient a_i(alpha(lam)) - a*(lam) in
    its own dual, and never exceeds the preconditioner D (the "bound" step's denominator).
    Protects: the cap correction, the in-term, the utility's curvature, the 2c scaling."""
    rng = np.random.default_rng(seed)
    n, i = 4, 2
    rates = rng.uniform(0.3, 1.0, (n, n))
    np.fill_diagonal(rates, 0.0)
    flows = (Flow(3, 0, 0.3),) if seed % 2 else (Flow(2, 0, 0.3),)
    p = DualParams(c=0.05 + 0.1 * seed, w=0.5, relay_w=0.5 if seed % 3 == 0 else 0.0)
    dest = np.array([f.destination for f in flows])
    lam = rng.uniform(0.5, 3.0, (n, 1))
    lam[dest[0]] = 0.0
    # robot i's own dual: the target is free (a_min < a* < 1) at seeds 0 and 3, with lam < 1;
    # at seed 6 the source's target is clipped at a_min (no utility curvature there)
    lam[i] = [0.8, 0.7, 1.5, 0.9, 2.5, 0.6, 20.0, 30.0][seed]
    fl = local_flows(flows, i)

    def gradient(li: float) -> float:
        lm = lam.copy()
        lm[i, 0] = li
        alpha = network_rows(lm, rates, p.c, dest)
        a = margins_from_rows(alpha[i], alpha[:, i], rates[i], rates[:, i], i, fl)
        return float(a[0] - margin_target(lm[i], fl, p)[0])

    h = 1e-6
    fd = (gradient(lam[i, 0] + h) - gradient(lam[i, 0] - h)) / (2 * h)
    alpha = network_rows(lam, rates, p.c, dest)
    slopes = np.stack([projection_slope(alpha[j])[i] for j in range(n)])
    diag = hessian_diagonal(alpha[i], slopes, rates[i], rates[:, i], lam[i], fl, p, i)
    assert diag[0] == pytest.approx(fd, rel=1e-4, abs=1e-6)
    assert diag[0] <= preconditioner(rates[i], rates[:, i], fl, p)[0] + 1e-9


def test_preconditioner_adds_the_utility_term_only_where_there_is_a_utility() -> None:
    """D = sum(R^2) / (2c) + (1 - shift)^2 / w at a source; a relay without utility has only the
    link term. Protects: the utility term given to relays, or dropped at the source."""
    r_out, r_in = np.array([0.0, 0.6, 0.8]), np.array([0.0, 0.5, 0.4])
    p = DualParams(c=0.1, w=2.0)
    links = (0.36 + 0.64 + 0.25 + 0.16) / 0.2
    src = LocalFlows(np.array([0.4]), np.array([1]), np.array([True]))
    relay = LocalFlows(np.array([0.0]), np.array([1]), np.array([False]))
    assert preconditioner(r_out, r_in, relay, p)[0] == pytest.approx(links)
    assert preconditioner(r_out, r_in, src, p)[0] == pytest.approx(links + (1 - 0.3) ** 2 / 2.0)
