"""A few instances of the generated planner suite (bench/maps): witness, plan, re-verification."""

from __future__ import annotations

import sys

import pytest
from plan_oracle import oracle_check

from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import plan_mission
from helpers import ROOT

sys.path.insert(0, str(ROOT / "bench" / "maps"))
suite = pytest.importorskip("suite")


@pytest.mark.parametrize("k", [7, 11, 30])  # small ones: a tee, a dead end + tee, a room
def test_suite_instance_has_a_witness_and_plans_verified(tmp_path, k):
    inst, path, _ = suite.instance(0, k, tmp_path)
    assert suite.confirm(path, inst.witness) >= suite.MARGIN  # the witness, checked again
    mission = load_mission(path)
    plan = plan_mission(mission, seed=0)
    assert oracle_check(mission, plan) > 0


def test_suite_buildings_have_every_class_and_connected_free_space():
    import numpy as np

    buildings = pytest.importorskip("buildings")
    kinds = set()
    for k in range(30):
        b = buildings.building(np.random.default_rng([0, k, 0]))
        kinds.update(b.kinds)
        assert b.free().geom_type == "Polygon"  # one connected free space
        assert all(b.free().covers(buildings.shapely.Point(b.point(n))) for n in b.locations)
    assert kinds == set(buildings.KINDS)
