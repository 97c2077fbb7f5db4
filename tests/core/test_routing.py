"""Robust routing SOCP: the Clarabel hot path against the cvxpy oracle and known formations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from routing_cases import formations
from scipy.stats import norm

from commsnav.core.channel import FinkChannel
from commsnav.core.routing import Flow, RoutingOutcome, RoutingSolver, RoutingSpec
from commsnav.core.routing import solver as routing
from commsnav.core.routing.oracle import DppRoutingSolver, solve_cvxpy
from commsnav.core.routing.solver import feasible_batch

FINK = FinkChannel(variance="saturating")  # the thesis channel, saturating variance


def fink(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance matrices of the thesis channel (L0 -53 dBm, (0.2 d / (6 + d))^2)."""
    return FINK.matrices(np.asarray(pos, dtype=float))


def line(xs: list[float], y: float = 0.0) -> np.ndarray:
    return np.array([[x, y] for x in xs], dtype=float)


def check_constraints(spec: RoutingSpec, res: routing.RoutingResult, mean: np.ndarray,
                      var: np.ndarray, tol: float = 1e-6) -> None:
    """Recompute every constraint from alpha with plain loops (independent of the solver)."""
    n, z, al = spec.n, norm.ppf(spec.confidence), res.alpha
    assert al.shape == (n, n, len(spec.flows))
    assert (al >= 0).all() and (al <= 1).all()
    for i in range(n):
        assert al[i, i, :].sum() <= tol
        assert al[i].sum() <= 1 + tol  # eq. 2
        if spec.receive_bound:
            assert al[:, i].sum() <= 1 + tol
    for k, f in enumerate(spec.flows):
        for i in range(n):
            if i == f.destination:
                continue
            a = sum(al[i, j, k] * mean[i, j] - al[j, i, k] * mean[j, i] for j in range(n))
            v = sum(al[i, j, k] ** 2 * var[i, j] + al[j, i, k] ** 2 * var[j, i] for j in range(n))
            need = f.a_min + res.slack if i == f.source else (res.slack if spec.slack_everywhere else 0.0)
            assert a - need >= z * math.sqrt(v) - tol, (k, i, a, need, v)  # eq. 5
            assert res.margin_mean[i, k] == pytest.approx(a, abs=1e-9)
            assert res.margin_std[i, k] == pytest.approx(math.sqrt(v), abs=1e-9)


_SOLVERS: dict[RoutingSpec, RoutingSolver] = {}


def solver_for(spec: RoutingSpec) -> RoutingSolver:
    if spec not in _SOLVERS:
        _SOLVERS[spec] = RoutingSolver(spec)
    return _SOLVERS[spec]


@settings(max_examples=200, deadline=None)
@given(formations())
def test_hot_path_agrees_with_cvxpy_oracle(case: tuple[RoutingSpec, np.ndarray]) -> None:
    spec, pos = case
    mean, var = fink(pos)
    hot = solver_for(spec).solve(mean, var)
    ref = solve_cvxpy(spec, mean, var)
    assert hot.status.solved and hot.solver_status in ("Solved", "AlmostSolved"), hot.solver_status
    assert ref.status.solved and ref.solver_status in ("optimal", "optimal_inaccurate"), ref.solver_status
    assert hot.slack == pytest.approx(ref.slack, abs=1e-6 * max(1.0, abs(ref.slack)))
    if abs(ref.slack) > 1e-5:  # the verdict at margin 0 is only defined away from the tie
        assert hot.feasible == ref.feasible == (ref.slack >= 0)
    check_constraints(spec, hot, mean, var)
    check_constraints(spec, ref, mean, var)


def test_dpp_and_fresh_solver_agree_with_the_rebuilt_problem() -> None:
    rng = np.random.default_rng(4)
    spec = RoutingSpec(5, (Flow(0, 4, 0.3), Flow(1, 3, 0.2)), 0.8, receive_bound=True)
    dpp, fresh, hot = DppRoutingSolver(spec), RoutingSolver(spec, persistent=False), RoutingSolver(spec)
    for _ in range(5):
        mean, var = fink(rng.uniform([0, 0], [30, 10], size=(5, 2)))
        ref = solve_cvxpy(spec, mean, var).slack
        for other in (dpp.solve(mean, var), fresh.solve(mean, var), hot.solve(mean, var)):
            assert other.slack == pytest.approx(ref, abs=1e-6)


def test_direct_link_has_the_closed_form_slack() -> None:
    spec = RoutingSpec(2, (Flow(0, 1, 0.5),), 0.9)
    mean, var = fink(line([0, 3]))
    res = RoutingSolver(spec).solve(mean, var)
    expected = mean[0, 1] - norm.ppf(0.9) * math.sqrt(var[0, 1]) - 0.5  # alpha_01 = 1
    assert res.feasible and res.status == RoutingOutcome.OPTIMAL and res.solver_status == "Solved"
    assert res.slack == pytest.approx(expected, abs=1e-7)
    assert res.alpha[0, 1, 0] == pytest.approx(1.0, abs=1e-6)
    assert not RoutingSolver(spec).solve(mean, var, margin=expected + 0.01).feasible


def test_idle_far_robot_does_not_cap_the_slack() -> None:
    spec2 = RoutingSpec(2, (Flow(0, 1, 0.3),), 0.8)
    spec3 = RoutingSpec(3, (Flow(0, 1, 0.3),), 0.8)
    s2 = RoutingSolver(spec2).solve(*fink(line([0, 4])))
    res = RoutingSolver(spec3).solve(*fink(np.array([[0, 0], [4, 0], [0, 200.0]])))
    assert s2.slack > 0.2 and res.slack == pytest.approx(s2.slack, abs=1e-6)
    assert res.alpha[2].sum() < 1e-6  # the far robot stays idle


def test_slack_everywhere_puts_the_margin_in_every_row_and_costs_the_source() -> None:
    """[8]'s form: every relay keeps s of robust surplus, so the source gets at most the slack
    it gets with the margin at the sources only; an idle robot forces s <= 0 (field notes 8)."""
    pos = line([0, 6, 12, 18, 24])
    sources = RoutingSolver(RoutingSpec(5, (Flow(0, 4, 0.2),), 0.8)).solve(*fink(pos))
    spec = RoutingSpec(5, (Flow(0, 4, 0.2),), 0.8, slack_everywhere=True)
    everywhere = RoutingSolver(spec).solve(*fink(pos), precheck=True)
    assert everywhere.status.solved  # the cheap checks, stated for slack at sources, are skipped
    assert 0 < everywhere.slack < sources.slack - 0.01
    relays = everywhere.margin_mean[1:4, 0] - norm.ppf(0.8) * everywhere.margin_std[1:4, 0]
    assert (relays >= everywhere.slack - 1e-6).all()  # the relays' robust surplus is s too
    assert RoutingSolver(spec).feasible(*fink(pos), margin=everywhere.slack - 1e-3)
    assert not RoutingSolver(spec).feasible(*fink(pos), margin=everywhere.slack + 1e-3)
    far = RoutingSpec(3, (Flow(0, 1, 0.3),), 0.8, slack_everywhere=True)
    idle = RoutingSolver(far).solve(*fink(np.array([[0, 0], [4, 0], [0, 200.0]])))
    assert idle.slack <= 1e-6


def test_chain_needs_its_relays() -> None:
    spec = RoutingSpec(5, (Flow(0, 4, 0.3),), 0.8)
    solver = RoutingSolver(spec)
    relays = solver.solve(*fink(line([0, 6, 12, 18, 24])))
    far = solver.solve(*fink(np.array([[0, 0], [6, 60], [12, 60], [18, 60], [24, 0.0]])))
    direct = RoutingSolver(RoutingSpec(2, (Flow(0, 1, 0.3),), 0.8)).solve(*fink(line([0, 24])))
    assert relays.feasible and relays.slack > 0.05
    assert not far.feasible and not direct.feasible
    assert far.slack == pytest.approx(direct.slack, abs=1e-6)  # relays out of reach add nothing
    for i in (1, 2, 3):  # every relay forwards
        assert relays.alpha[i, :, 0].sum() > 0.1


@pytest.mark.parametrize("xs, node", [
    ([0, 8, 16, 30, 38], 2),  # relay 2 is too far from relay 3
    ([0, 8, 22, 30, 38], 1),
    ([0, 8, 16, 24, 38], 3),
    ([0, 14, 22, 30, 38], 0),  # the source itself is too far from the first relay
])
def test_binding_names_the_relay_in_front_of_the_gap(xs: list[float], node: int) -> None:
    spec = RoutingSpec(5, (Flow(0, 4, 0.3),), 0.8)
    mean, var = fink(line(xs))
    res = RoutingSolver(spec).solve(mean, var)
    ref = solve_cvxpy(spec, mean, var)
    assert not res.feasible and res.binding is not None
    assert (res.binding.flow, res.binding.node) == (0, node)
    assert res.binding.shortfall == pytest.approx(-res.slack) and res.binding.shortfall > 0.05
    assert ref.binding is not None and ref.binding.node == node


def test_shared_relays_carry_both_flows_and_share_airtime() -> None:
    # two sources at the left end send to two destinations at the right end via 2 relays
    pos = np.array([[0, 0], [0, 2], [8, 1], [16, 1], [24, 0], [24, 2.0]])
    flows = (Flow(0, 4, 0.12), Flow(1, 5, 0.12))
    spec = RoutingSpec(6, flows, 0.8)
    mean, var = fink(pos)
    res = RoutingSolver(spec).solve(mean, var)
    assert res.feasible
    check_constraints(spec, res, mean, var)
    for relay in (2, 3):
        assert res.alpha[relay, :, 0].sum() > 0.05 and res.alpha[relay, :, 1].sum() > 0.05
    assert res.alpha[3].sum() == pytest.approx(1.0, abs=1e-5)  # last relay saturated
    alone = [RoutingSolver(RoutingSpec(6, (f,), 0.8)).solve(mean, var).slack for f in flows]
    assert min(alone) > res.slack + 0.05  # sharing the relays' airtime costs rate
    bigger = RoutingSpec(6, (Flow(0, 4, 0.12 + alone[0]), Flow(1, 5, 0.12 + alone[1])), 0.8)
    assert not RoutingSolver(bigger).solve(mean, var).feasible  # each alone would just fit


def test_failures_are_results_not_exceptions(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = RoutingSpec(4, (Flow(0, 3, 0.3),), 0.8)
    mean, var = fink(line([0, 5, 10, 15]))
    bad = mean.copy()
    bad[1, 2] = np.nan
    solver = RoutingSolver(spec)
    res = solver.solve(bad, var)
    assert not res.feasible and res.status == RoutingOutcome.INVALID_INPUT and math.isnan(res.slack)
    assert not solver.feasible(bad, var) and solver.stats.failures == 2
    assert solve_cvxpy(spec, bad, var).status == RoutingOutcome.INVALID_INPUT
    assert DppRoutingSolver(spec).solve(bad, var).status == RoutingOutcome.INVALID_INPUT
    short = RoutingSolver(spec, max_iter=2).solve(mean, var)
    assert not short.feasible and short.status == RoutingOutcome.SOLVER_ERROR
    assert short.solver_status == "MaxIterations"
    assert solver.solve(mean, var).feasible  # the persistent solver recovers

    def boom(*_: object) -> None:
        raise RuntimeError("solver panic")

    monkeypatch.setattr(routing.clarabel, "DefaultSolver", boom)
    crashed = RoutingSolver(spec).solve(mean, var)
    assert not crashed.feasible and crashed.status == RoutingOutcome.SOLVER_ERROR
    assert crashed.solver_status == "Exception:RuntimeError"


def test_bad_specs_and_shapes_are_rejected() -> None:
    with pytest.raises(ValueError):
        RoutingSpec(3, (Flow(0, 2, 0.3),), 0.5)  # z = 0: the cone would flip
    with pytest.raises(ValueError):
        RoutingSpec(3, (Flow(1, 1, 0.3),), 0.8)
    with pytest.raises(ValueError):
        RoutingSpec(3, (Flow(0, 3, 0.3),), 0.8)
    solver = RoutingSolver(RoutingSpec(3, (Flow(0, 2, 0.3),), 0.8))
    with pytest.raises(ValueError):
        solver.solve(np.zeros((4, 4)), np.zeros((4, 4)))


def test_feasible_matches_the_socp_along_segments() -> None:
    rng = np.random.default_rng(11)
    spec = RoutingSpec(5, (Flow(0, 4, 0.3),), 0.8)
    solver, plain = RoutingSolver(spec), RoutingSolver(spec)
    verdicts, truth = [], []
    for _ in range(40):
        a = np.c_[np.r_[0, np.sort(rng.uniform(0, 28, 3)), 28], rng.uniform(-1, 1, 5)]
        b = a + rng.uniform(-1.5, 1.5, a.shape)
        means, variances = zip(*(fink((1 - t) * a + t * b) for t in np.linspace(0, 1, 6)),
                               strict=True)
        verdicts += list(feasible_batch(solver, np.array(means), np.array(variances), 0.02))
        truth += [plain.solve(m, v, 0.02).feasible for m, v in zip(means, variances, strict=True)]
    assert verdicts == truth and 0.1 < np.mean(truth) < 0.9
    st_ = solver.stats.as_dict()
    assert st_["checks"] == 240 and st_["solves"] < 150
    assert st_["cut_rejections"] > 0 and st_["tree_acceptances"] + st_["warm_acceptances"] > 0


def test_precheck_results_carry_a_status_and_a_valid_routing() -> None:
    spec = RoutingSpec(5, (Flow(0, 4, 0.3),), 0.8)
    solver = RoutingSolver(spec, warm=False)
    mean, var = fink(line([0, 5, 10, 15, 20]))
    tree = solver.solve(mean, var, 0.05, precheck=True)
    assert tree.status == RoutingOutcome.CERTIFIED and tree.feasible and tree.slack == 0.05
    check_constraints(spec, tree, mean, var)
    cut = solver.solve(*fink(line([0, 5, 10, 15, 60])), 0.0, precheck=True)
    assert cut.status == RoutingOutcome.CUT_REJECTED and not cut.feasible
    assert cut.binding is not None and cut.binding.node == 3 and cut.binding.shortfall > 0
