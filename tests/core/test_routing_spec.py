"""RoutingSpec rejects a bad problem with a message that says why (mutation survivors, issue 17)."""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.routing.spec import Flow, RoutingOutcome, RoutingSpec


@pytest.mark.parametrize(("n", "flows", "confidence", "words"), [
    (1, (Flow(0, 1, 0.5),), 0.9, "at least 2 nodes and 1 flow"),
    (3, (), 0.9, "at least 2 nodes and 1 flow"),
    (3, (Flow(-1, 2, 0.5),), 0.9, "outside 0..2"),
    (3, (Flow(0, 3, 0.5),), 0.9, "outside 0..2"),
    (3, (Flow(3, 0, 0.5),), 0.9, "outside 0..2"),
    (3, (Flow(0, -1, 0.5),), 0.9, "outside 0..2"),
    (3, (Flow(1, 1, 0.5),), 0.9, "same source and destination"),
    (3, (Flow(0, 2, math.nan),), 0.9, "non-finite a_min"),
    (3, (Flow(0, 2, 0.5),), 0.5, "confidence"),
    (3, (Flow(0, 2, 0.5),), 1.0, "confidence"),
])
def test_a_bad_problem_is_rejected_with_its_reason(n, flows, confidence, words):
    with pytest.raises(ValueError, match=words.replace(".", r"\.")):
        RoutingSpec(n, flows, confidence)


def test_a_good_problem_is_accepted_and_its_z_is_the_normal_quantile():
    spec = RoutingSpec(2, (Flow(0, 1, 0.5), Flow(1, 0, 0.2)), 0.975)
    assert spec.z == pytest.approx(1.959964, abs=1e-6)
    solved = {RoutingOutcome.OPTIMAL, RoutingOutcome.INACCURATE}
    assert {o for o in RoutingOutcome if o.solved} == solved


def test_a_solvers_counters_start_at_zero_and_count_its_solves():
    from commsnav.core.routing import RoutingSolver

    spec = RoutingSpec(2, (Flow(0, 1, 0.3),), 0.9)
    solver = RoutingSolver(spec)
    assert vars(solver.stats) == dict.fromkeys(vars(solver.stats), 0)
    mean = np.array([[0.0, 0.9], [0.9, 0.0]])
    var = np.full((2, 2), 0.001)
    solver.solve(mean, var)
    solver.solve(mean, var)
    assert solver.stats.solves == 2 and solver.stats.failures == 0


def test_a_routing_result_is_frozen():
    from dataclasses import FrozenInstanceError

    from commsnav.core.routing.spec import failed_result

    result = failed_result(RoutingSpec(2, (Flow(0, 1, 0.3),), 0.9), RoutingOutcome.SOLVER_ERROR)
    assert not result.feasible and np.isnan(result.slack) and not result.alpha.any()
    with pytest.raises(FrozenInstanceError):
        result.slack = 1.0  # type: ignore[misc]


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=0.5, max_value=1.0, exclude_min=True, exclude_max=True))
def test_z_is_the_normal_quantile_of_the_standard_library_and_of_scipy_stats(confidence):
    """z of eq. 5 from ``scipy.special.ndtri`` (no scipy.stats at start-up): two independent oracles."""
    from scipy.stats import norm

    z = RoutingSpec(3, (Flow(0, 2, 0.5),), confidence).z
    assert abs(z - NormalDist().inv_cdf(confidence)) <= 1e-12 * max(1.0, abs(z))
    assert z == float(norm.ppf(confidence))  # bit for bit: the results of every solve are unchanged
