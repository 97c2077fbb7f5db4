"""The run statistics of core/metrics.py on hand-computed cases (issue 17).

Each test names the rule it protects: the warm-up exclusion, the left Riemann sums, the rate
tolerance, the bin edges (a sample on the last edge is kept), the minimum count per bin.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from commsnav.core.metrics import (
    RATE_TOLERANCE,
    FlowStatistics,
    RunOutcome,
    binned_average,
    cumulative_distance,
    flow_label,
    flow_statistics,
    mean_and_band,
    path_length,
    patrol_visits,
    sample_durations,
    true_intervals,
)


def test_flow_label_joins_source_and_destination():
    assert flow_label("sensing", "ap") == "sensing_ap"


def test_flow_statistics_left_riemann_sums_after_the_warm_up():
    t = np.array([0.0, 1.0, 2.0, 3.0, 5.0, 6.0])
    rate = np.array([0.0, 0.2, 0.8, 0.4, 0.6, 0.1])
    s = flow_statistics(t, rate, a_min=0.5, warmup=2.0, flow="f")
    # kept: t = 2, 3, 5, 6 (the sample at exactly the warm-up is kept); spans 1, 2, 1 s
    assert s.flow == "f" and s.a_min == 0.5
    assert s.mean_rate == pytest.approx((0.8 * 1 + 0.4 * 2 + 0.6 * 1) / 4)
    assert s.min_rate == pytest.approx(0.1)  # the last sample counts for the minimum
    assert s.time_below == pytest.approx(2.0)  # 0.4 for 2 s; the last sample spans nothing
    assert s.fraction_above == pytest.approx(0.5)


def test_the_warm_up_excludes_the_samples_before_it():
    t = np.arange(6.0)
    rate = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0])
    s = flow_statistics(t, rate, a_min=0.5, warmup=2.0, flow="f")
    assert s.mean_rate == 1.0 and s.min_rate == 1.0 and s.time_below == 0.0 and s.fraction_above == 1.0
    early = flow_statistics(t, rate, a_min=0.5, warmup=0.0, flow="f")
    assert early.time_below == 2.0 and early.min_rate == 0.0 and early.mean_rate == pytest.approx(0.6)


def test_a_rate_within_the_log_rounding_of_a_min_meets_it():
    t = np.arange(4.0)
    just = 0.5 - RATE_TOLERANCE / 2
    s = flow_statistics(t, np.array([just, just, just, just]), 0.5, 0.0, "f")
    assert s.time_below == 0.0 and s.fraction_above == 1.0
    below = 0.5 - 2 * RATE_TOLERANCE
    s = flow_statistics(t, np.array([below, 0.5, 0.5, 0.5]), 0.5, 0.0, "f")
    assert s.time_below == 1.0 and s.fraction_above == pytest.approx(2 / 3)


def test_two_samples_after_the_warm_up_are_enough_and_one_is_not():
    two = flow_statistics(np.array([0.0, 5.0, 6.0]), np.array([0.0, 0.3, 0.9]), 0.5, 5.0, "f")
    assert two.mean_rate == pytest.approx(0.3) and two.min_rate == pytest.approx(0.3)
    assert two.time_below == 1.0 and two.fraction_above == 0.0
    one = flow_statistics(np.array([0.0, 5.0]), np.array([0.0, 0.3]), 0.5, 5.0, "f")
    assert math.isnan(one.mean_rate) and math.isnan(one.min_rate) and math.isnan(one.fraction_above)
    assert one.time_below == 0.0


def test_path_length_of_a_trajectory_and_of_a_team():
    assert path_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])) == pytest.approx(6.0)
    assert path_length(np.array([[1.0, 1.0]])) == 0.0
    assert path_length(np.zeros((0, 2))) == 0.0
    team = np.array([[[0.0, 0.0], [0.0, 0.0]], [[3.0, 4.0], [1.0, 0.0]]])  # (M=2, N=2, 2)
    assert path_length(team) == pytest.approx(6.0)


def test_cumulative_distance_starts_at_zero():
    np.testing.assert_allclose(cumulative_distance(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])),
                               [0.0, 5.0, 6.0])
    assert cumulative_distance(np.array([[2.0, 2.0]])).tolist() == [0.0]


def test_sample_durations_are_the_gaps_to_the_next_sample():
    assert sample_durations(np.array([0.0, 0.5, 2.0])).tolist() == [0.5, 1.5, 0.0]
    assert sample_durations(np.array([])).tolist() == []


def test_binned_average_edges_a_sample_on_the_last_edge_is_kept():
    x = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, -0.1])
    y = np.array([1.0, 3.0, 10.0, 20.0, 7.0, 99.0, 99.0])
    mean, weight = binned_average(x, y, np.array([0.0, 1.0, 2.0]))
    # bin 0: x in [0, 1) -> 1, 3; bin 1: [1, 2] -> 10, 20 and 7 (on the last edge); 2.5, -0.1 out
    np.testing.assert_allclose(mean, [2.0, 37.0 / 3])
    assert weight.tolist() == [2.0, 3.0]


def test_binned_average_last_edge_of_three_bins():
    mean, weight = binned_average(np.array([0.5, 3.0]), np.array([1.0, 4.0]), np.array([0.0, 1.0, 2.0, 3.0]))
    assert weight.tolist() == [1.0, 0.0, 1.0] and mean[2] == 4.0


def test_binned_average_weights_nan_values_and_empty_bins():
    x = np.array([0.2, 0.4, 0.6, 2.5])
    y = np.array([1.0, np.nan, 4.0, 5.0])
    w = np.array([3.0, 100.0, 1.0, 2.0])
    mean, weight = binned_average(x, y, np.array([0.0, 1.0, 2.0, 3.0]), w)
    assert mean[0] == pytest.approx((3 * 1 + 4) / 4) and math.isnan(mean[1]) and mean[2] == 5.0
    assert weight.tolist() == [4.0, 0.0, 2.0]  # a NaN value carries no weight


def test_mean_and_band_minimum_count_per_bin():
    rows = np.array([[1.0, 2.0, np.nan], [3.0, np.nan, np.nan], [5.0, 4.0, 6.0]])
    mean, sd, count = mean_and_band(rows, min_count=2)
    assert count.tolist() == [3.0, 2.0, 1.0]
    assert mean[:2].tolist() == [3.0, 3.0] and math.isnan(mean[2])  # one value is too few
    np.testing.assert_allclose(sd[:2], [math.sqrt(8 / 3), 1.0])  # population sd
    assert math.isnan(sd[2])
    mean, sd, _ = mean_and_band(rows, min_count=1)
    assert mean[2] == 6.0 and sd[2] == 0.0
    mean, _, _ = mean_and_band(rows, min_count=3)
    assert mean[0] == 3.0 and np.isnan(mean[1:]).all()


def test_mean_and_band_of_a_single_row_and_an_empty_column():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an empty column is no 0/0 warning on the report's stderr
        mean, sd, count = mean_and_band(np.array([2.0, np.nan]), min_count=0)  # 0 acts as 1
    assert mean[0] == 2.0 and sd[0] == 0.0 and math.isnan(mean[1]) and count.tolist() == [1.0, 0.0]


def test_true_intervals_start_at_the_first_set_sample_and_end_at_the_first_clear_one():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert true_intervals(t, np.array([0, 1, 1, 0, 0, 1, 0], bool)) == [(1.0, 3.0), (5.0, 6.0)]
    assert true_intervals(t, np.array([1, 1, 0, 0, 1, 1, 1], bool)) == [(0.0, 2.0), (4.0, 6.0)]
    assert true_intervals(t, np.ones(7, bool)) == [(0.0, 6.0)]
    assert true_intervals(t, np.zeros(7, bool)) == []
    assert true_intervals(np.array([]), np.array([], bool)) == []


def test_patrol_visits_in_order_and_cyclically():
    points = np.array([[0.0, 0.0], [10.0, 0.0]])
    xy = np.array([[10.0, 0.0], [5.0, 0.0], [0.2, 0.0], [0.0, 0.0], [9.6, 0.0], [0.4, 0.0], [0.0, 0.1]])
    # point 1 at sample 0 does not count before point 0 is visited; a point is visited once per
    # lap, at the first sample within its tolerance
    assert patrol_visits(xy, points, 0.5) == [(2, 0), (4, 1), (5, 0)]
    assert patrol_visits(xy, points, np.array([0.5, 0.3])) == [(2, 0)]
    assert patrol_visits(xy, points, np.array([0.2, 0.5])) == [(2, 0), (4, 1), (6, 0)]
    assert patrol_visits(xy, np.zeros((0, 2)), 1.0) == []
    # one sample is one visit, even within the tolerance of the next point too
    close = np.array([[0.0, 0.0], [0.2, 0.0]])
    assert patrol_visits(np.array([[0.1, 0.0], [0.1, 0.0]]), close, 0.5) == [(0, 0), (1, 1)]
    triangle = np.array([[0.0, 0.0], [4.0, 0.0], [2.0, 3.0]])
    lap = np.array([[0.0, 0.0], [4.0, 0.0], [2.0, 3.0], [0.0, 0.0], [2.0, 3.0], [4.0, 0.0]])
    assert patrol_visits(lap, triangle, 0.1) == [(0, 0), (1, 1), (2, 2), (3, 0), (5, 1)]


def test_run_outcome_aggregates_over_flows():
    flows = (FlowStatistics("a", 0.5, 0.6, 0.3, 2.0, 0.8), FlowStatistics("b", 0.4, 0.5, 0.2, 1.5, 0.9))
    out = RunOutcome(True, 12.5, 30.0, 1, 8.0, flows)
    assert out.min_rate == 0.2 and out.time_below == 3.5
    d = out.to_dict()
    fps = d["flows"][1].pop("mean_delivered_fps")
    assert d["flows"][1] == {"flow": "b", "a_min": 0.4, "mean_rate": 0.5, "min_rate": 0.2, "time_below": 1.5,
                             "fraction_above": 0.9, "rate_unit": "frames per slot"}
    assert math.isnan(fps) and d["frames"] == []
    assert d["collisions"] == 1 and d["time_to_goal"] == 12.5
    empty = RunOutcome(False, float("nan"), 1.0, 0, 0.0, ())
    assert math.isnan(empty.min_rate) and empty.time_below == 0.0


def test_flow_statistics_keep_the_rate_unit_and_average_the_delivered_frames_per_second():
    from commsnav.core.metrics import RATE_UNIT_SHARE, RATE_UNIT_SLOT, rate_unit

    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    share = np.array([0.0, 0.9, 1.0, 0.4, 0.8])
    fps = np.array([0.0, 13.5, 15.0, 6.0, 12.0])
    stats = flow_statistics(t, share, 0.5, 1.0, "s_ap", RATE_UNIT_SHARE, fps)
    assert stats.rate_unit == RATE_UNIT_SHARE
    assert stats.mean_delivered_fps == pytest.approx((13.5 + 15.0 + 6.0) / 3)  # left Riemann sum, no warm-up
    assert stats.time_below == pytest.approx(1.0) and stats.mean_rate == pytest.approx((0.9 + 1.0 + 0.4) / 3)
    assert math.isnan(flow_statistics(t, share, 0.5, 1.0, "s_ap").mean_delivered_fps)
    assert rate_unit(15.0) == RATE_UNIT_SHARE and rate_unit("saturate") == RATE_UNIT_SLOT
    assert rate_unit(None) == RATE_UNIT_SLOT
