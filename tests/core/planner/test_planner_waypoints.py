"""Waypoint generator: step bound, checked formations only, times from the robots' speeds."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.planner.validity import motion_fractions
from commsnav.core.planner.waypoints import candidates, choose, resample, step_times


def on_checks(path, forms, resolution):
    """Whether every formation is a path vertex or one the motion check evaluated."""
    checked = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        checked += [a + f * (b - a) for f in motion_fractions(a, b, resolution)]
    checked = np.stack(checked)
    return all(np.min(np.abs(checked - f).max(axis=(1, 2))) < 1e-9 for f in forms)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 10_000), step=st.floats(0.3, 3.0), res=st.floats(0.05, 0.3))
def test_resample_bounds_the_step_and_keeps_checked_formations(seed, step, res):
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(0.0, 2.0, size=(5, 3, 2)), axis=0)
    forms = resample(path, res, step)
    moves = np.linalg.norm(np.diff(forms, axis=0), axis=-1)
    assert moves.max() <= step + 1e-9
    for vertex in path:  # every vertex of the path is a waypoint
        assert np.min(np.abs(forms - vertex).max(axis=(1, 2))) < 1e-9
    assert on_checks(path, forms, res)


def test_the_slowest_robot_relative_to_its_move_sets_the_time():
    forms = np.array([[[0, 0], [0, 0]], [[1, 0], [0, 0.2]], [[1, 0], [0, 1.2]]], dtype=float)
    times = step_times(forms, np.array([0.5, 0.1]))
    assert np.allclose(times, [0.0, 2.0, 12.0])  # max(1/0.5, 0.2/0.1) then 1.0/0.1


def test_a_single_formation_has_time_zero():
    assert step_times(np.zeros((1, 2, 2)), np.ones(2)).tolist() == [0.0]


# -- the farthest-valid rule (paper 3.3) ---------------------------------------------------


def _horizon(forms, c, step, stop):
    """The last candidate index such that no robot is more than ``step`` from forms[c] up to it."""
    h = c
    while h < stop and np.max(np.linalg.norm(forms[h + 1] - forms[c], axis=-1)) <= step + 1e-9:
        h += 1
    return max(h, c + 1)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), step=st.floats(0.3, 6.0), res=st.floats(0.1, 0.5),
       accept=st.floats(0.0, 1.0))
def test_choose_takes_the_farthest_candidate_the_check_accepts(seed, step, res, accept):
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(0.0, 1.5, size=(6, 2, 2)), axis=0)
    keep = sorted(rng.choice(6, size=2, replace=False).tolist())
    answers = {}

    def valid(a, b):  # a fixed, arbitrary verdict per move
        key = (a.tobytes(), b.tobytes())
        answers.setdefault(key, bool(rng.random() < accept))
        return answers[key]

    cand = candidates(path, res)
    index = choose(path, res, step, valid, keep)
    forms, first = cand.formations, cand.first
    assert index[0] == 0 and index[-1] == len(forms) - 1 and np.all(np.diff(index) > 0)
    assert set(cand.vertex[keep].tolist()) <= set(index.tolist())
    stops = sorted(set(cand.vertex[keep].tolist()) | {len(forms) - 1})
    for c, k in zip(index[:-1], index[1:], strict=True):
        stop = next(s for s in stops if s > c)
        h = _horizon(forms, c, step, stop)
        assert k <= h
        # first[j] <= c: candidate j is on the current segment (no check needed)
        assert k == c + 1 or first[k] <= c or answers[(forms[c].tobytes(), forms[k].tobytes())]
        for j in range(k + 1, h + 1):  # every farther one was refused, or is off-limits
            assert first[j] > c
            assert not answers.get((forms[c].tobytes(), forms[j].tobytes()), False)


def test_the_default_check_is_the_fixed_step_generator():
    path = np.array([[[0.0, 0.0]], [[3.0, 0.0]], [[3.0, 2.5]]])
    forms = resample(path, 0.1, 1.0)
    assert np.allclose(forms[:, 0], [[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [3, 2], [3, 2.5]])
    assert np.allclose(resample(path, 0.1, 1.0, lambda a, b: True), forms)  # 1 m: no cut
    path = np.array([[[0.0, 0.0]], [[2.5, 0.0]], [[2.5, 2.5]]])
    fixed = resample(path, 0.1, 1.5)
    assert np.allclose(fixed[:, 0], [[0, 0], [1.5, 0], [2.5, 0], [2.5, 1.5], [2.5, 2.5]])
    cut = resample(path, 0.1, 1.5, lambda a, b: True)  # 1.5 m: (2.5, 1.1) is 1.49 m away
    assert np.allclose(cut[:, 0], [[0, 0], [1.5, 0], [2.5, 1.1], [2.5, 2.5]])
