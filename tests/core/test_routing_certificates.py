"""The tree certificate's choices on hand-built layouts (mutation survivors of core/routing/checks.py).

The property tests in test_routing_checks.py show the pre-checks are sound (a certificate is
verified, a cut is a proof); these pin how tight they are: which path the tree takes, and that
the spread split goes only downhill.
"""

from __future__ import annotations

import numpy as np

from commsnav.core.routing import Flow, RoutingSpec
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
