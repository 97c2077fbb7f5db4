from pathlib import Path

import numpy as np
import pytest
import yaml

from commsnav.core.errors import MissionError
from commsnav.core.mission.loader import bundled_missions, load_map, load_mission
from helpers import DATA, ROOT

BAD = DATA / "bad"

# file -> (key path the message must name, words it must contain)
EXPECTED = {
    "typo_key.yaml": ("robots[1].strat", "did you mean 'start'"),
    "missing_field.yaml": ("flows[0].a_min", "required key is missing"),
    "wrong_type.yaml": ("robots[1].radius", "number"),
    "unknown_robot_flow.yaml": ("flows[0].source", "did you mean 'sensing'"),
    "confidence_low.yaml": ("flows[0].confidence", "greater than 0.5"),
    "start_in_wall.yaml": ("robots[1].start", "not in free space"),
    "missing_map.yaml": ("map", "map file not found"),
    "map_image_not_image.yaml": ("image", "not a readable image"),
    "map_image_missing.yaml": ("image", "image file not found"),
    "map_bad_polygon.yaml": ("free[0]", "self-intersecting"),
    "empty.yaml": ("", "empty"),
    "not_yaml.yaml": ("", "not valid YAML: line 1"),
    "top_level_list.yaml": ("", "expected a YAML mapping"),
    "binary.yaml": ("", "not a text file"),
    "duplicate_id.yaml": ("robots[1].id", "duplicate id 'ap'"),
    "no_access_point.yaml": ("robots", "access_point"),
    "same_source_dest.yaml": ("flows[0]", "must differ"),
    "overlapping_starts.yaml": ("robots[2].start", "overlaps robot 'relay'"),
    "unknown_location.yaml": ("task.goals[0].at", "did you mean 'goal'"),
    "top_level_typo.yaml": ("flow", "did you mean 'flows'"),
    "unknown_event.yaml": ("simulation.events[0].type", "motor_stall"),
    "static_task_robot.yaml": ("task.goals[0].robot", "static"),
    "goals_and_patrol.yaml": ("task", "exactly one"),
    "channel_bad_order.yaml": ("channel", "l < u"),
    # issue 17's survivors: a named location in a wall was accepted; l == u divided by zero later
    "location_in_wall.yaml": ("task.goals[0].at", "not in free space"),
    "channel_equal_bounds.yaml": ("channel", "l < u"),
}


def test_every_bad_file_is_listed():
    assert {p.name for p in BAD.glob("*.yaml")} == set(EXPECTED)
    assert len(EXPECTED) >= 15


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_mission_names_file_key_and_expectation(name):
    key, words = EXPECTED[name]
    with pytest.raises(MissionError) as info:
        load_mission(BAD / name)
    err = info.value
    assert err.key_path == key
    assert words in err.detail
    assert Path(err.file).name in (name, "not-an-image.yaml", "missing-image.yaml", "self-intersecting.yaml",
                                  "location-in-wall.yaml")


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_mission_cli_exit_2_without_traceback(run_cli, name):
    result = run_cli("validate", BAD / name)
    assert result.code == 2
    assert "Traceback" not in result.err + result.out
    assert "error:" in result.err
    assert EXPECTED[name][1].split("'")[0] in result.err.replace("\n", " ")


def test_bundled_missions_load():
    assert {"levine-corner", "levine-stall", "levine-patrol", "lab-tee"} <= set(bundled_missions())
    for name in bundled_missions():
        mission = load_mission(name)
        assert mission.spec.name == name
        assert len(mission.digest) == 64
        assert mission.map.discs_free(mission.starts, 0.23).all()


def test_stall_mission_is_corner_plus_event():
    corner, stall = load_mission("levine-corner"), load_mission("levine-stall")
    assert corner.spec.robots == stall.spec.robots
    assert corner.spec.flows == stall.spec.flows
    (event,) = stall.spec.simulation.events
    assert (event.type, event.robot, event.duration) == ("motor_stall", "support2", 120.0)


def test_patrol_mission_shape():
    patrol = load_mission("levine-patrol").spec.task.patrol
    assert patrol is not None
    assert patrol.sequence == ["A", "B", "C", "D", "E", "B", "C"] and patrol.laps == 20


def test_mission_by_path_and_defaults(tmp_path):
    src = yaml.safe_load((DATA / "good-small.yaml").read_text())
    src["map"] = str(ROOT / "maps" / "levine-grw.yaml")
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(src))
    mission = load_mission(path)
    assert mission.spec.robots[0].is_static and not mission.spec.robots[1].is_static
    assert mission.spec.robots[1].radius == 0.23 and mission.spec.robots[1].max_speed == 0.5
    assert mission.mobile == (1, 2)
    assert mission.point("C") == (16.5, 1.0)


def test_grid_map_semantics(tmp_path):
    from PIL import Image

    img = np.full((20, 40), 254, np.uint8)  # 2 m x 4 m at 0.1 m
    img[:, 20:22] = 0  # a wall column at x = 2.0..2.2 (before the origin shift)
    img[0:5, 0:5] = 205  # unknown top-left corner
    Image.fromarray(img).save(tmp_path / "g.png")
    (tmp_path / "g.yaml").write_text(
        "image: g.png\nresolution: 0.1\norigin: [-1.0, 5.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    the_map, _ = load_map(tmp_path / "g.yaml")
    assert the_map.bounds == pytest.approx((-1.0, 5.0, 3.0, 7.0))
    # simplified (docs/maps.md): the polygon keeps one cell off the cells' edges
    (tmp_path / "r.yaml").write_text((tmp_path / "g.yaml").read_text() + "clean: {simplify: 0.1}\n")
    simple, _ = load_map(tmp_path / "r.yaml")
    assert simple.bounds == pytest.approx((-0.9, 5.1, 2.9, 6.9))
    xy = np.array([[0.0, 6.0], [1.1, 6.0], [-0.8, 6.8], [-0.8, 5.2]])
    assert the_map.discs_free(xy, 0.0).tolist() == [True, False, False, True]
    # negate flips the meaning of the grey levels
    Image.fromarray(255 - img).save(tmp_path / "n.png")
    (tmp_path / "n.yaml").write_text("image: n.png\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 1\n")
    negated, _ = load_map(tmp_path / "n.yaml")
    assert negated.free.area == pytest.approx(the_map.free.area)


def test_bundled_grid_map_has_walls_for_the_channel():
    mission = load_mission("lab-tee")
    assert mission.map.walls.shape[0] > 4
    assert mission.map.discs_free(np.array([mission.map.locations["top"]]), 0.23)[0]
