"""runlog.summary: only finished trials count as finished, and only theirs enter the statistics."""

from __future__ import annotations

import math

import pytest

from commsnav.runlog.summary import summarise


def _outcome(rate: float, done: bool = True, t_goal: float = 10.0) -> dict:
    return {
        "task_done": done, "time_to_goal": t_goal if done else None, "collisions": 1,
        "flows": [{"flow": "s_ap", "a_min": 0.3, "mean_rate": rate, "min_rate": rate / 2,
                   "time_below": 1.0, "fraction_above": 0.9}],
    }


def _meta(system: str, status: str, outcome: dict | None) -> dict:
    return {"system": system, "status": status, "outcome": outcome}


@pytest.mark.parametrize("status", ["failed", "interrupted"])
def test_failed_or_interrupted_trials_are_not_finished_even_with_an_outcome(status):
    table = summarise([
        _meta("hybrid", "finished", _outcome(0.5)),
        _meta("hybrid", status, _outcome(0.1, done=True, t_goal=1.0)),  # e.g. a signal after the run
        _meta("hybrid", status, None),
    ])["hybrid"]
    assert table["trials"] == 3
    assert table["finished"] == 1
    assert table["goal_reached"] == 1
    assert table["mean_rate"] == (0.5, 0.0)
    assert table["time_to_goal"] == (10.0, 0.0)
    assert table["collisions"] == 1
    assert table["worst_rate"] == 0.25


def test_statistics_per_system_over_finished_trials():
    table = summarise([
        _meta("hybrid", "finished", _outcome(0.4)), _meta("hybrid", "finished", _outcome(0.6, done=False)),
        _meta("centralized", "finished", _outcome(0.2)),
    ])
    assert sorted(table) == ["centralized", "hybrid"]
    hybrid = table["hybrid"]
    assert hybrid["finished"] == 2 and hybrid["goal_reached"] == 1
    assert hybrid["mean_rate"][0] == pytest.approx(0.5) and hybrid["mean_rate"][1] == pytest.approx(0.1)
    assert hybrid["time_to_goal"] == (10.0, 0.0)  # the trial that missed the goal has no time
    assert hybrid["worst_rate"] == pytest.approx(0.2) and hybrid["collisions"] == 2
    assert hybrid["a_min"] == [0.3]
    assert table["centralized"]["mean_rate"] == (pytest.approx(0.2), 0.0)


def test_no_finished_trial_gives_no_numbers():
    table = summarise([_meta("hybrid", "failed", None)])["hybrid"]
    assert table["finished"] == 0 and table["goal_reached"] == 0
    assert math.isnan(table["mean_rate"][0]) and math.isnan(table["worst_rate"])


def test_control_share_from_the_medium_counters():
    meta = _meta("hybrid", "finished", _outcome(0.5))
    meta["medium"] = {"counters": {"a": {"control_slots": 1, "data_slots": 3},
                                   "b": {"control_slots": 1, "data_slots": 3}}}
    assert summarise([meta])["hybrid"]["control_share"] == (0.25, 0.0)


def test_below_near_adds_seconds_per_location_and_averages_the_share_below_per_flow():
    a, b = _outcome(0.5), _outcome(0.5)
    a["flows"].append({"flow": "r_ap", "a_min": 0.2, "mean_rate": 0.3, "min_rate": 0.1, "time_below": 2.0,
                       "fraction_above": 0.5})
    a["flows"][0]["fraction_above"], b["flows"][0]["fraction_above"] = 0.75, 0.25
    a["below_near"] = {"s_ap": {"A": 1.5, "B": 2.0}, "r_ap": {"A": 4.0}}
    b["below_near"] = {"s_ap": {"A": 0.5}}
    near = summarise([_meta("hybrid", "finished", a), _meta("hybrid", "finished", b),
                      _meta("hybrid", "failed", {**_outcome(0.1), "below_near": {"s_ap": {"A": 99.0}}})]
                     )["hybrid"]["below_near"]
    assert near["s_ap"]["seconds"] == {"A": 2.0, "B": 2.0}
    assert near["s_ap"]["fraction_below"] == pytest.approx(0.5)  # mean of 0.25 and 0.75
    assert near["r_ap"] == {"seconds": {"A": 4.0}, "fraction_below": pytest.approx(0.5)}


def test_no_below_near_without_a_patrol():
    assert "below_near" not in summarise([_meta("hybrid", "finished", _outcome(0.5))])["hybrid"]


@pytest.mark.parametrize(("medium", "share"), [
    (None, None), ({}, None), ({"counters": {}}, None), ({"counters": "x"}, None),
    ({"counters": {"a": {"control_slots": 0, "data_slots": 0}}}, None),
    ({"counters": {"a": {"control_slots": 2}}}, 1.0), ({"counters": {"a": {"data_slots": 2}}}, 0.0),
    ({"counters": {"a": {"control_slots": 1, "data_slots": 1}, "b": {"data_slots": 2}}}, 0.25),
])
def test_control_share_edge_cases(medium, share):
    from commsnav.runlog.summary import _control_share

    meta = _meta("hybrid", "finished", _outcome(0.5))
    if medium is not None:
        meta["medium"] = medium
    assert _control_share(meta) == share


def test_mean_and_sd_skip_missing_and_non_finite_values():
    from commsnav.runlog.summary import _mean_sd

    assert _mean_sd([1.0, None, math.nan, 3.0, math.inf]) == (2.0, 1.0)
    assert all(math.isnan(v) for v in _mean_sd([None, math.nan]))
    assert all(math.isnan(v) for v in _mean_sd([]))


def test_a_flow_without_a_rate_does_not_set_the_worst():
    o = _outcome(0.5)
    o["flows"].append({"flow": "x", "a_min": 0.3, "mean_rate": None, "min_rate": None, "time_below": 0.0,
                       "fraction_above": 1.0})
    assert summarise([_meta("hybrid", "finished", o)])["hybrid"]["worst_rate"] == 0.25
