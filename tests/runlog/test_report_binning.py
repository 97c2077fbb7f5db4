"""The report's rate-vs-distance and rate-vs-time profiles on hand-built trials (issue 17).

Protects the binning the report draws: a sample on the last bin edge is kept, a bin needs
``ceil(min_share * trials)`` trials (not one more), the warm-up is excluded.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from commsnav.runlog.analysis import rate_by_distance, rate_by_time
from commsnav.runlog.reader import TrialLog


def trial(xs, rates, t=None, window=0.0):
    """A one-flow trial whose task robot (index 0) moves along x; its partner stays."""
    m = len(xs)
    t = np.arange(float(m)) if t is None else np.asarray(t, float)
    pos = np.zeros((m, 2, 2))
    pos[:, 0, 0] = xs
    z = np.zeros((m, 2))
    return TrialLog(Path("."), {"task_robot": "s", "window": window, "system": "hybrid"}, ("s", "ap"),
                    ("sensing", "access_point"), ("s_ap",), np.array([0.5]), t, pos, z.astype(int), z,
                    z.astype(bool), z.astype(bool), np.asarray(rates, float).reshape(m, 1),
                    np.zeros((m, 2, 1)))


def test_a_sample_on_the_last_distance_edge_is_in_the_last_bin():
    # distance 0, 0.5, 1.0 with 0.5 m bins: edges 0, 0.5, 1.0; the sample at 1.0 lies on the last edge
    p = rate_by_distance([trial([0.0, 0.5, 1.0], [0.2, 0.4, 0.9], t=[0.0, 1.0, 3.0])], bin_width=0.5)
    assert p.x.tolist() == [0.25, 0.75]
    # bin 1 holds the samples at 0.5 (weight 2 s) and 1.0 (weight 0: the last sample stands for nothing)
    assert p.mean.tolist() == [0.2, 0.4]
    p = rate_by_distance([trial([0.0, 0.5, 1.0, 1.0], [0.2, 0.4, 0.9, 0.9])], bin_width=0.5)
    assert p.mean[1] == (0.4 + 0.9) / 2  # the sample on the edge, weighted 1 s, is kept


def test_a_bin_needs_the_stated_share_of_trials_and_not_one_more():
    short = trial([0.0, 0.3, 0.6], [0.1, 0.1, 0.1])  # never reaches 1 m (its last sample weighs 0)
    far = [trial([0.0, 0.3, 0.6, 1.2, 1.4, 1.4], [0.3, 0.3, 0.3, 0.8, 0.8, 0.8]) for _ in range(2)]
    p = rate_by_distance([short, *far], bin_width=0.5, min_share=0.5)  # need ceil(1.5) = 2 of 3
    assert p.count.tolist() == [3.0, 2.0, 2.0]
    assert math.isclose(p.mean[0], (0.1 + 0.3 + 0.3) / 3) and p.mean[2] == 0.8
    p = rate_by_distance([short, *far], bin_width=0.5, min_share=1.0)  # all 3 needed
    assert p.mean[0] > 0 and np.isnan(p.mean[2])
    p = rate_by_distance([short, far[0]], bin_width=0.5, min_share=0.5)  # 1 of 2 is enough
    assert p.mean[2] == 0.8


def test_the_warm_up_is_excluded_from_the_distance_profile():
    tr = trial([0.0, 0.1, 0.2, 0.3, 0.4, 0.45], [0.0, 0.0, 1.0, 1.0, 1.0, 1.0], window=2.0)
    assert rate_by_distance([tr], bin_width=0.5).mean.tolist() == [1.0]
    tr = trial([0.0, 0.1, 0.2, 0.3, 0.4, 0.45], [0.0, 0.0, 1.0, 1.0, 1.0, 1.0], window=0.0)
    assert rate_by_distance([tr], bin_width=0.5).mean.tolist() == [0.6]


def test_rate_by_time_counts_only_the_trials_still_running():
    a = trial([0.0] * 5, [0.2, 0.2, 0.4, 0.4, 0.4])
    b = trial([0.0] * 3, [0.6, 0.6, 0.6])
    p = rate_by_time([a, b], step=1.0, min_share=1.0)
    assert p.count.tolist() == [2.0, 2.0, 2.0, 1.0, 1.0]
    np.testing.assert_allclose(p.mean[:3], [0.4, 0.4, 0.5])
    assert np.isnan(p.mean[3:]).all()
    assert rate_by_time([a, b], step=1.0, min_share=0.5).mean[4] == 0.4
