"""Cheap exact pre-checks: the cut bound never rejects, the certificates never accept, wrongly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import norm

from commsnav.core.channel import FinkChannel
from commsnav.core.routing import FEAS_TOL, Flow, RoutingOutcome, RoutingSolver, RoutingSpec
from commsnav.core.routing import checks as rc

FINK = FinkChannel(variance="saturating")  # the thesis channel, saturating variance


def fink(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance matrices of the thesis channel (L0 -53 dBm, (0.2 d / (6 + d))^2)."""
    return FINK.matrices(np.asarray(pos, dtype=float))


def satisfied(spec: RoutingSpec, alpha: np.ndarray, mean: np.ndarray, var: np.ndarray,
              slack: float) -> bool:
    """All SOCP constraints at s = slack, recomputed with loops."""
    n, z = spec.n, norm.ppf(spec.confidence)
    if (alpha < 0).any() or (alpha.sum(axis=(1, 2)) > 1).any():
        return False
    if spec.receive_bound and (alpha.sum(axis=(0, 2)) > 1).any():
        return False
    for k, f in enumerate(spec.flows):
        if alpha[:, f.source, k].any() or alpha[f.destination, :, k].any():
            return False  # the hot path has no such variables
        for i in range(n):
            if i == f.destination:
                continue
            a = sum(alpha[i, j, k] * mean[i, j] - alpha[j, i, k] * mean[j, i] for j in range(n))
            v = sum(alpha[i, j, k] ** 2 * var[i, j] + alpha[j, i, k] ** 2 * var[j, i]
                    for j in range(n))
            if a - (f.a_min + slack if i == f.source else 0.0) < z * math.sqrt(v):
                return False
    return True


Case = tuple[RoutingSpec, np.ndarray, float]


@st.composite
def cases(draw: st.DrawFn) -> Case:
    n = draw(st.integers(3, 7))
    flows = []
    for _ in range(draw(st.integers(1, 2))):
        src = draw(st.integers(0, n - 1))
        dst = draw(st.integers(0, n - 2))
        flows.append(Flow(src, dst + 1 if dst >= src else dst, draw(st.floats(0.05, 0.6))))
    spec = RoutingSpec(n, tuple(flows), draw(st.floats(0.6, 0.95)), draw(st.booleans()))
    coord = st.tuples(st.floats(0, 30), st.floats(0, 10))
    pos = np.array(draw(st.lists(coord, min_size=n, max_size=n)))
    return spec, pos, draw(st.sampled_from([0.0, 0.0, 0.05, -0.05]))


_SOLVERS: dict[RoutingSpec, RoutingSolver] = {}


def solver_for(spec: RoutingSpec) -> RoutingSolver:
    if spec not in _SOLVERS:
        _SOLVERS[spec] = RoutingSolver(spec, warm=False)
    return _SOLVERS[spec]


@settings(max_examples=200, deadline=None)
@given(cases())
def test_cut_bound_never_rejects_a_feasible_formation(case: Case) -> None:
    spec, pos, margin = case
    mean, var = fink(pos)
    solver = solver_for(spec)
    cut = rc.cut_violation(solver._checks, mean, var, margin)
    res = solver.solve(mean, var, margin)
    if cut is not None:
        assert not res.feasible and res.slack < margin - FEAS_TOL
        assert cut.shortfall > 0 and 0 <= cut.node < spec.n


@settings(max_examples=200, deadline=None)
@given(cases())
def test_tree_certificate_never_accepts_an_infeasible_formation(case: Case) -> None:
    spec, pos, margin = case
    mean, var = fink(pos)
    solver = solver_for(spec)
    alpha = rc.tree_routing(solver._checks, mean, var, margin)
    res = solver.solve(mean, var, margin)
    if alpha is not None:
        assert res.feasible and res.slack >= margin - FEAS_TOL
        assert satisfied(spec, alpha, mean, var, margin)
    if res.status == RoutingOutcome.OPTIMAL and res.slack > margin + 1e-6:  # the optimum's own split
        plans = [rc.plan_from_alpha(res.alpha[:, :, k]) for k in range(len(spec.flows))]
        warm = rc.certify(solver._checks, mean, var, margin, plans)
        assert warm is None or satisfied(spec, warm, mean, var, margin)


def test_checks_decide_a_decent_fraction() -> None:
    rng = np.random.default_rng(2)
    counts = {"feasible": 0, "infeasible": 0, "cut": 0, "tree": 0}
    for t in range(300):
        n = 4 + t % 4
        flows = (Flow(0, n - 1, 0.5),) if t % 2 else (Flow(0, n - 1, 0.3), Flow(1, n - 2, 0.2))
        solver = solver_for(RoutingSpec(n, flows, 0.8))
        mean, var = fink(rng.uniform([0, 0], [30, 10], size=(n, 2)))
        truth = solver.solve(mean, var).feasible
        cut = rc.cut_violation(solver._checks, mean, var, 0.0) is not None
        tree = rc.tree_routing(solver._checks, mean, var, 0.0) is not None
        counts["feasible" if truth else "infeasible"] += 1
        counts["cut"] += cut
        counts["tree"] += tree
        assert not (cut and truth) and not (tree and not truth)
    assert min(counts["feasible"], counts["infeasible"]) > 60  # a balanced sample
    assert counts["cut"] > 0.4 * counts["infeasible"]  # measured: ~0.6
    assert counts["tree"] > 0.5 * counts["feasible"]  # measured: ~0.75


def test_tree_airtimes_have_the_closed_form_on_a_chain() -> None:
    spec = RoutingSpec(3, (Flow(0, 2, 0.3),), 0.8)
    pos = np.array([[0, 0], [7, 0], [14, 0.0]])
    mean, var = fink(pos)
    mean[0, 2] = mean[2, 0] = 0.01  # make the direct link useless
    checks = rc.CheckStructure(spec)
    alpha = rc.tree_routing(checks, mean, var, 0.0)
    assert alpha is not None
    z, r0, r1 = checks.z, mean[0, 1], mean[1, 2]
    a0 = 0.3 / (r0 - z * math.sqrt(var[0, 1]))  # source: a0 (R - z sd) = a_min
    assert alpha[0, 1, 0] == pytest.approx(a0, rel=1e-8)
    a1 = alpha[1, 2, 0]  # relay: a1 R1 - a0 R0 = z sqrt(a1^2 V1 + a0^2 V0), tight
    assert a1 * r1 - a0 * r0 == pytest.approx(z * math.sqrt(a1**2 * var[1, 2] + a0**2 * var[0, 1]),
                                              rel=1e-6)
    assert satisfied(spec, alpha, mean, var, 0.0)
    opt = RoutingSolver(spec).solve(mean, var)
    assert opt.slack >= 0.0  # the certificate's point is feasible, the optimum beats it


def test_cut_bound_on_a_gap_and_with_the_receive_share() -> None:
    spec = RoutingSpec(4, (Flow(0, 3, 0.3),), 0.8)
    mean, var = fink(np.array([[0, 0], [5, 0], [10, 0], [50, 0.0]]))
    cut = rc.cut_violation(rc.CheckStructure(spec), mean, var, 0.0)
    assert cut is not None and cut.node == 2 and cut.flows == (0,)
    # two sources feeding one relay: the relay's receive share limits the joint cut
    spec2 = RoutingSpec(4, (Flow(0, 3, 0.45), Flow(1, 3, 0.45)), 0.8, receive_bound=True)
    pos = np.array([[0, 0], [0, 1], [8, 0.5], [16, 0.5]])
    mean, var = fink(pos)
    mean[[0, 1], 3] = mean[3, [0, 1]] = 0.0  # only via the relay
    cut2 = rc.cut_violation(rc.CheckStructure(spec2), mean, var, 0.0)
    assert cut2 is not None
    assert not RoutingSolver(spec2).solve(mean, var).feasible


def test_large_teams_use_a_nested_cut_family_that_stays_necessary() -> None:
    rng = np.random.default_rng(9)
    spec = RoutingSpec(15, (Flow(0, 14, 0.3),), 0.8)
    checks = rc.CheckStructure(spec)
    assert checks.families[0].inside is None  # 13 free nodes: no full enumeration
    solver = RoutingSolver(spec)
    rejected = 0
    for _ in range(6):
        x = np.r_[0, np.sort(rng.uniform(0, 40, 13)), 40 + rng.uniform(0, 20)]
        mean, var = fink(np.c_[x, rng.uniform(-1, 1, 15)])
        cut = rc.cut_violation(checks, mean, var, 0.0)
        if cut is not None:
            rejected += 1
            assert not solver.solve(mean, var).feasible
    assert rejected >= 1


def test_plan_of_the_optimum_recertifies_a_nearby_formation() -> None:
    spec = RoutingSpec(5, (Flow(0, 4, 0.3),), 0.8)
    pos = np.array([[0, 0], [6, 0.5], [12, -0.5], [18, 0.3], [24, 0.0]])
    solver = RoutingSolver(spec)
    res = solver.solve(*fink(pos))
    assert res.slack > 0.05
    plan = rc.plan_from_alpha(res.alpha[:, :, 0])
    assert plan is not None
    moved = pos + np.array([[0, 0], [0.3, 0], [-0.2, 0.1], [0.2, 0], [0, 0.0]])
    mean, var = fink(moved)
    alpha = rc.certify(solver._checks, mean, var, 0.02, [plan])
    assert alpha is not None and satisfied(spec, alpha, mean, var, 0.02)
    assert rc.certify(solver._checks, mean, var, res.slack + 0.05, [plan]) is None
    cyclic = np.zeros((3, 3))
    cyclic[0, 1] = cyclic[1, 2] = cyclic[2, 1] = 0.5
    assert rc.plan_from_alpha(cyclic) is None
