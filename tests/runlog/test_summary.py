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
