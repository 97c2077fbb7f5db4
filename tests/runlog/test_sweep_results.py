"""Grouping a sweep's trials by one parameter: levels, pooling, points without a plan."""

from pathlib import Path

from scipy import stats

from commsnav.runlog.sweep.results import BINS, SweepResults, SweepTrial, by_parameter, levels


def test_levels_of_few_numbers_strings_and_many_numbers():
    few = levels([0.5, 0.3, 0.5, 1, 1.0])
    assert [lv.label for lv in few] == ["0.3", "0.5", "1"] and few[2].values == ("1", "1.0")
    words = levels(["rrtstar", "rrtconnect", "rrtstar"])
    assert [lv.label for lv in words] == ["rrtstar", "rrtconnect"]
    assert all(lv.x is None for lv in words)
    many = levels([float(v) for v in range(40)])
    assert len(many) == BINS and sum(len(lv.values) for lv in many) == 40
    assert [lv.x for lv in many] == sorted(lv.x for lv in many)


def flow(a_min, below, mean, low):
    return {"flow": "s_ap", "a_min": a_min, "time_below": below, "mean_rate": mean, "min_rate": low,
            "fraction_above": 1.0}


def test_outcome_by_parameter_pools_the_other_parameter_and_counts_unplanned_points():
    points = [
        {"point": 0, "parameters": {"a": 0.3, "b": 1}, "status": "planned"},
        {"point": 1, "parameters": {"a": 0.3, "b": 2}, "status": "planned"},
        {"point": 2, "parameters": {"a": 0.6, "b": 1}, "status": "planned"},
        {"point": 3, "parameters": {"a": 0.6, "b": 2}, "status": "infeasible"},
    ]
    trials = []
    for p in points[:3]:
        for t in range(3):
            done = not (p["point"] == 2 and t == 0)
            below = 0.0 if t else 1.5 * (p["point"] + 1)
            rates = flow(p["parameters"]["a"], below, 0.8 - 0.1 * t, 0.5 + 0.05 * t)
            trials.append(SweepTrial(p["point"], p["parameters"], "hybrid", t, "finished",
                                     outcome={"task_done": done, "flows": [rates]}))
    trials += [SweepTrial(3, points[3]["parameters"], "hybrid", t, "infeasible", "no") for t in range(3)]
    results = SweepResults(Path("."), {}, ["a", "b"], ["hybrid"], points, trials, ["s_ap"])
    low, high = by_parameter(results, "a")
    assert (low.trials, low.points, low.unplanned) == (6, 2, 0)
    assert (high.trials, high.points, high.unplanned) == (3, 2, 1)
    assert low.goal.value == 1.0 and high.goal.value == 2 / 3
    ci = stats.binomtest(2, 3).proportion_ci(0.95, method="wilson")
    assert abs(high.goal.low - ci.low) < 1e-12 and abs(high.goal.high - ci.high) < 1e-12
    assert low.kept.value == 4 / 6 and low.time_below.value == (1.5 + 3.0) / 6
    assert low.time_below.low == 0.0  # the t interval is cut at 0 seconds
    assert abs(low.mean_rate.value - 0.7) < 1e-12 and low.a_min == 0.3
    by_b = by_parameter(results, "b")  # b = 2: one planned point of two
    assert [(g.level.label, g.trials, g.unplanned) for g in by_b] == [("1", 6, 0), ("2", 3, 1)]
