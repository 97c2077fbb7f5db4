"""A trial's generator depends on the run's seed and on the trial: seeds differ, trials differ,
the same pair is the same world (for every system)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.runlog.trials import trial_seed

SEEDS = st.integers(min_value=0, max_value=2**63 - 1)


def _draws(seed: int, trial: int) -> np.ndarray:
    return trial_seed(seed, trial).random(8)


@settings(max_examples=50, deadline=None)
@given(SEEDS, SEEDS, st.integers(min_value=0, max_value=999))
def test_different_seeds_give_different_generators(a, b, trial):
    if a != b:
        assert not np.array_equal(_draws(a, trial), _draws(b, trial))
    else:
        assert np.array_equal(_draws(a, trial), _draws(b, trial))


@settings(max_examples=50, deadline=None)
@given(SEEDS, st.integers(min_value=0, max_value=999), st.integers(min_value=0, max_value=999))
def test_different_trials_of_one_seed_differ(seed, i, j):
    assert np.array_equal(_draws(seed, i), _draws(seed, j)) == (i == j)


def test_seed_and_trial_are_not_interchangeable():
    assert not np.array_equal(_draws(1, 2), _draws(2, 1))


@pytest.fixture(scope="module")
def tee():
    from commsnav.core.mission.loader import load_mission

    return load_mission("lab-tee")


def test_the_world_a_trial_meets_depends_on_the_seed(tee):
    from commsnav.core.sim.truth import TrueWorld

    worlds = [TrueWorld.create(tee, trial_seed(seed, 0)).record() for seed in (0, 1, 2)]
    assert worlds[0] != worlds[1] and worlds[1] != worlds[2] and worlds[0] != worlds[2]
    assert TrueWorld.create(tee, trial_seed(1, 0)).record() == worlds[1]
