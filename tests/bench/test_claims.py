"""The paper-claim measures of bench/paper/claims.py that decide a verdict."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench" / "paper"))

from claims import largest_excursion  # noqa: E402

from commsnav.core import metrics  # noqa: E402


def test_a_robot_jittering_in_place_has_halted_although_its_path_is_long() -> None:
    rng = np.random.default_rng(0)
    xy = np.array([3.0, 1.0]) + rng.uniform(-0.02, 0.02, size=(2000, 2))
    assert metrics.path_length(xy) > 20.0  # what the old criterion measured
    assert largest_excursion(xy) < 0.06


def test_a_robot_that_drives_on_is_measured_by_how_far_it_got() -> None:
    xy = np.column_stack([np.linspace(0.0, 5.0, 51), np.zeros(51)])
    assert largest_excursion(xy) == 5.0
    there_and_back = np.vstack([xy, xy[::-1]])
    assert largest_excursion(there_and_back) == 5.0


@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=1, max_size=40))
def test_the_excursion_never_exceeds_the_path_length(points: list[tuple[float, float]]) -> None:
    xy = np.array(points, dtype=float)
    assert 0.0 <= largest_excursion(xy) <= metrics.path_length(xy) + 1e-9
