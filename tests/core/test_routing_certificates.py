"""The tree certificate's choices on hand-built layouts (mutation survivors of core/routing/checks.py).

The property tests in test_routing_checks.py show the pre-checks are sound (a certificate is
verified, a cut is a proof); these pin how tight they are: which path the tree takes (and on which
cost), that the spread split goes only downhill, that every cut of a small team is tried, that
a routing using all of a robot's airtime passes, and which node the bottleneck rule names.
"""

from __future__ import annotations

import numpy as np
import pytest

from commsnav.core.routing import Flow, RoutingSolver, RoutingSpec
from commsnav.core.routing import checks as rc


def layout(links):
    mean, sd = np.zeros((4, 4)), np.zeros((4, 4))
    for a, b, m, s in links:
        mean[a, b] = mean[b, a] = m
        sd[a, b] = sd[b, a] = s
    return mean, sd**2


def test_the_tree_takes_the_relay_with_the_better_robust_rate_not_the_better_mean():
    # relay 1: mean 0.95 but sd 0.3 (robust 0.95 - 1.28 * 0.3 = 0.57); relay 2: 0.7, sd 0.01 (0.69)
    mean, var = layout([(0, 1, 0.95, 0.3), (1, 3, 0.95, 0.3), (0, 2, 0.7, 0.01), (2, 3, 0.7, 0.01)])
    cs = rc.CheckStructure(RoutingSpec(4, (Flow(0, 3, 0.4),), 0.9))
    alpha = rc.tree_routing(cs, mean, var, 0.0)
    assert alpha is not None
    assert alpha[0, 1, 0] == 0.0 and alpha[0, 2, 0] > 0.0 and alpha[2, 3, 0] > 0.0
    assert rc.cut_violation(cs, mean, var, 0.0) is None
    assert rc.cut_violation(cs, mean, var, 0.5) is not None  # 0.4 + 0.5 exceeds any cut


def test_a_lone_path_when_it_suffices_and_a_downhill_split_when_it_does_not():
    # two equal relays, linked to each other too; one path carries 0.25 but not 0.35
    links = [(0, 1, 0.8, 0.25), (1, 3, 0.8, 0.25), (0, 2, 0.8, 0.25), (2, 3, 0.8, 0.25), (1, 2, 0.8, 0.25)]
    mean, var = layout(links)
    tree = rc.tree_routing(rc.CheckStructure(RoutingSpec(4, (Flow(0, 3, 0.25),), 0.9)), mean, var, 0.0)
    assert tree is not None and np.count_nonzero(tree[0, :, 0]) == 1
    split = rc.tree_routing(rc.CheckStructure(RoutingSpec(4, (Flow(0, 3, 0.35),), 0.9)), mean, var, 0.0)
    assert split is not None
    a = split[:, :, 0]
    assert a[0, 1] > 0.0 and a[0, 2] > 0.0 and a[0, 1] == a[0, 2]  # spread evenly over both
    assert a[1, 2] == a[2, 1] == 0.0 and a[1, 0] == a[2, 0] == 0.0  # never sideways nor back


def test_the_tree_follows_the_shortest_path_on_the_inverse_square_robust_rate():
    """The docstring's cost 1/(R - z sd)^2: a direct link of 0.45 costs 4.9, two hops of 0.6
    cost 5.6, so the tree goes direct (with 1/R^3 the two hops would be cheaper: 11.0 vs 9.3).
    Protects: the cost's exponent."""
    mean, var = layout([(0, 3, 0.45, 0.0), (0, 1, 0.6, 0.0), (1, 3, 0.6, 0.0)])
    alpha = rc.tree_routing(rc.CheckStructure(RoutingSpec(4, (Flow(0, 3, 0.2),), 0.9)), mean,
                            var, 0.0)
    assert alpha is not None
    assert alpha[0, 3, 0] > 0.0 and alpha[0, 1, 0] == 0.0 and alpha[1, 3, 0] == 0.0


def test_a_cut_around_the_source_and_a_dead_end_relay_is_found():
    """Source 0 reaches only relay 2, which has no good link onwards; relay 1 has a good link
    to the destination 3 but weak ones from 0 and 2. Only the cut X = {0, 2} proves it (X = {0}
    and X = {0, 1} cross the strong 0-2 link, X = {0, 1, 2} the strong 1-3 link): every subset
    of the free nodes must be enumerated. Protects: the bit masks of the full enumeration."""
    weak = 0.05
    mean, var = layout([(0, 2, 0.9, 0.0), (1, 3, 0.9, 0.0), (0, 1, weak, 0.0), (2, 1, weak, 0.0),
                        (2, 3, weak, 0.0), (0, 3, weak, 0.0)])
    cs = rc.CheckStructure(RoutingSpec(4, (Flow(0, 3, 0.3),), 0.9))
    cut = rc.cut_violation(cs, mean, var, 0.0)
    assert cut is not None and cut.flows == (0,)
    assert cut.shortfall == pytest.approx(0.3 - 2 * weak)  # X = {0, 2}: 0 -> 1 and 2 -> 1
    assert not RoutingSolver(cs.spec).solve(mean, var).feasible


def test_a_routing_that_uses_all_of_a_robots_airtime_is_verified():
    """Eq. 2 is sum_j alpha_ij <= 1: exactly 1 is allowed. Protects: a strict comparison."""
    mean, var = layout([(0, 1, 0.5, 0.0), (1, 3, 0.8, 0.0)])
    cs = rc.CheckStructure(RoutingSpec(4, (Flow(0, 3, 0.5),), 0.9))
    alpha = np.zeros((4, 4, 1))
    alpha[0, 1, 0] = alpha[1, 3, 0] = 1.0  # the source spends all its airtime: margin 0.5
    assert rc.certify(cs, mean, var, 0.0, [([[(1, 1.0)], [(3, 1.0)], [], []], [0, 1, 2, 3])]) \
        is None  # the pushed airtime carries the safety factor 1 + 1e-9 above 1
    assert rc._verify(cs, alpha, mean, var, 0.0)
    alpha[1, 3, 0] = 0.6  # the relay forwards 0.48 of the 0.5 it receives
    assert not rc._verify(cs, alpha, mean, var, 0.0)


def test_the_bottleneck_is_the_saturated_node_among_the_flows_active_constraints():
    """Protects: a saturated node whose chance constraint is inactive named as the bottleneck."""
    spec = RoutingSpec(4, (Flow(0, 3, 0.3), Flow(1, 3, 0.3)), 0.9)
    chance = np.array([[1.0, 0.0], [0.5, 0.2], [0.0, 0.1], [np.nan, np.nan]])
    share = np.array([0.0, 0.3, 0.9, 0.0])  # node 2 is the most saturated, inactive for flow 0
    assert rc.bottleneck(spec, chance, share) == (0, 1)
    assert rc.bottleneck(spec, chance, np.zeros(4)) == (0, 0)  # nothing saturated: the source
