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


def test_new_families_are_connected_and_keep_their_centrelines_clear():
    import numpy as np

    buildings = pytest.importorskip("buildings")
    shapely = buildings.shapely
    kinds = set()
    for k in range(20):
        b = buildings.building(np.random.default_rng([0, k, 0]), buildings.NEW_KINDS)
        kinds.update(b.kinds)
        free = b.free()
        assert free.geom_type == "Polygon"  # one connected free space, desks and pillars cut out
        pts = np.asarray(b.nodes)
        lines = shapely.MultiLineString([pts[list(e)] for e in b.edges])
        # every centreline keeps a robot's disc (0.23 m) and more away from desks and pillars
        assert all(shapely.box(*h).distance(lines) >= buildings.AISLE for h in b.holes)
        assert all(free.covers(shapely.Point(b.point(n))) for n in b.locations)
    assert kinds == set(buildings.NEW_KINDS)


def test_a_new_family_instance_has_a_witness_and_plans_verified(tmp_path):
    buildings = pytest.importorskip("buildings")
    inst, path, _ = suite.instance(0, 2, tmp_path, buildings.NEW_KINDS, "n")  # a ring with a room
    assert "ring_rooms" in inst.kinds
    assert suite.confirm(path, inst.witness) >= suite.MARGIN
    mission = load_mission(path)
    plan = plan_mission(mission, seed=0)
    assert oracle_check(mission, plan) > 0
