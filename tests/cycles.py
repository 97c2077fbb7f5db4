"""An independent test of acyclicity for routings (tests and bench/routing.py).

It shares nothing with :mod:`commsnav.core.routing.circulation` (a depth-first search): a
directed graph on N nodes has a cycle iff some power A^m, m <= N, of its adjacency matrix has a
non-zero trace.
"""

from __future__ import annotations

import numpy as np


def has_cycle(used: np.ndarray) -> bool:
    """A directed cycle among the True links of an (N, N) mask (the diagonal is ignored)."""
    a = np.asarray(used).astype(np.int64)
    np.fill_diagonal(a, 0)
    power = np.eye(a.shape[0], dtype=np.int64)
    for _ in range(a.shape[0]):
        power = np.minimum(power @ a, 1)  # reachability in exactly m steps, kept 0/1
        if np.trace(power) > 0:
            return True
    return False


def cyclic_flows(alpha: np.ndarray, mean: np.ndarray, threshold: float = 0.0) -> list[int]:
    """The flows k of an (N, N, K) routing with a cycle of links alpha > threshold, R > 0."""
    used = (alpha > threshold) & (np.asarray(mean) > 0)[:, :, None]
    return [k for k in range(alpha.shape[2]) if has_cycle(used[:, :, k])]
