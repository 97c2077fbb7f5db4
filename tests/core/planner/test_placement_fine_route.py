"""Patrol placement checks the fine route, not only its coarse samples: a placement that fails
at a sample between the coarse ones does not serve the run (levine-patrol, the supports at
their starts, which fail on a stretch of the route)."""

from __future__ import annotations

import numpy as np
import pytest

CHOICE = (0, 1, 2)  # the candidates at the supports' starts


@pytest.fixture(scope="module")
def placement():
    from commsnav.core.mission.loader import load_mission
    from commsnav.core.planner.budget import Budget
    from commsnav.core.planner.patrol_route import patrol_route
    from commsnav.core.planner.placement_eval import PlacementEval
    from commsnav.core.planner.validity import Validity

    mission = load_mission("levine-patrol")
    support = tuple(i for i, r in enumerate(mission.spec.robots) if r.role == "support")
    cand = np.asarray(mission.starts[list(support)], dtype=np.float64)

    def fresh():
        return PlacementEval(Validity(mission), patrol_route(mission), support, cand, Budget(60.0))

    probe = fresh()
    every = np.arange(len(probe.points))
    feasible = np.array([probe.first_failure(CHOICE, np.array([i])) is None for i in every])
    return fresh, feasible


def test_the_probe_has_a_failing_stretch(placement):
    _, feasible = placement
    assert feasible.any() and not feasible.all()


def test_a_failure_between_coarse_samples_is_found(placement):
    fresh, feasible = placement
    bad = np.flatnonzero(~feasible)
    idx = np.arange(max(bad[0] - 40, 0), min(bad[0] + 40, len(feasible)), dtype=np.int64)
    passing = idx[feasible[idx]]
    ev = fresh()
    assert not ev.serves(CHOICE, idx, passing)  # the "coarse" samples all pass; the run does not
    assert ev.first_failure(CHOICE, idx) == int(bad[0])


def test_a_run_that_passes_everywhere_is_served(placement):
    fresh, feasible = placement
    good = np.flatnonzero(feasible)
    idx = np.arange(good[0], good[0] + 30, dtype=np.int64)
    assert feasible[idx].all()
    ev = fresh()
    assert ev.serves(CHOICE, idx, ev.coarse(idx))


def test_coarse_samples_are_a_subset_with_the_ends_and_every_vertex(placement):
    fresh, _ = placement
    ev = fresh()
    idx = np.arange(100, 400, dtype=np.int64)
    coarse = ev.coarse(idx)
    assert set(coarse) <= set(idx) and coarse[0] == idx[0] and coarse[-1] == idx[-1]
    vertices = idx[ev._vertex[idx]]
    assert set(vertices) <= set(coarse)
    assert len(coarse) < len(idx)
