"""Overrides by key path, applied before validation, and missions that travel as bytes."""

import shutil

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from commsnav.core.errors import MissionError
from commsnav.core.mission.loader import bundled_missions, collect_mission, load_mission, load_mission_files
from commsnav.core.mission.overrides import (
    OverrideError,
    apply_overrides,
    format_key_path,
    overrides_at,
    parse_key_path,
)
from helpers import ROOT


@pytest.mark.parametrize(("text", "parts"), [
    ("flows.0.a_min", ("flows", 0, "a_min")),
    ("flows[0].a_min", ("flows", 0, "a_min")),
    ("channel.l0_dbm", ("channel", "l0_dbm")),
    ("robots[2].start[1]", ("robots", 2, "start", 1)),
    ("planner", ("planner",)),
])
def test_key_paths_parse_in_both_styles(text, parts):
    assert parse_key_path(text) == parts
    assert parse_key_path(format_key_path(parts)) == parts


@pytest.mark.parametrize("text", ["", "0.a_min", "flows..a_min", "flows.", "flows[x]", "a b",
                                  "flows.0.a-min"])
def test_malformed_key_paths_are_refused(text):
    with pytest.raises(OverrideError, match="not a key path"):
        parse_key_path(text)


def test_overrides_copy_create_mappings_and_refuse_missing_items():
    data = {"flows": [{"a_min": 0.5}], "channel": {"l0_dbm": -53}}
    out = apply_overrides(data, {"flows.0.a_min": 0.3, "planner.margin": 0.1, "channel.l0_dbm": -43})
    assert out == {"flows": [{"a_min": 0.3}], "channel": {"l0_dbm": -43}, "planner": {"margin": 0.1}}
    assert data == {"flows": [{"a_min": 0.5}], "channel": {"l0_dbm": -53}}  # untouched
    with pytest.raises(OverrideError) as info:
        apply_overrides(data, {"flows.3.a_min": 0.3})
    assert info.value.key_path == "flows[3]" and "the list has 1 item" in info.value.detail
    with pytest.raises(OverrideError, match="did you mean 'flows'"):
        apply_overrides(data, {"flow.0.a_min": 0.3})
    with pytest.raises(OverrideError, match="not a list"):
        apply_overrides(data, {"channel.0": 1})
    with pytest.raises(OverrideError, match="not a mapping or list"):
        apply_overrides(data, {"channel.l0_dbm.x": 1})


@given(st.lists(st.integers(-5, 5), min_size=1, max_size=5), st.data())
def test_an_override_sets_exactly_the_value_at_its_path(values, data):
    doc = {"a": {"b": list(values)}, "c": 1}
    index = data.draw(st.integers(0, len(values) - 1))
    new = data.draw(st.integers(100, 200))
    out = apply_overrides(doc, {f"a.b.{index}": new})
    expected = list(values)
    expected[index] = new
    assert out == {"a": {"b": expected}, "c": 1}
    assert doc == {"a": {"b": list(values)}, "c": 1}


def test_which_override_an_error_is_about():
    keys = ["flows.0.a_min", "channel.u", "channel.model"]
    assert overrides_at("flows[0].a_min", keys) == ["flows.0.a_min"]
    assert overrides_at("channel", keys) == ["channel.u", "channel.model"]  # a check across fields
    assert overrides_at("robots[1].start", keys) == []
    assert overrides_at("", keys) == []


def test_a_bad_override_is_a_mission_error_at_its_key_path():
    with pytest.raises(MissionError) as info:
        load_mission("levine-corner", {"flows.0.a_min": 1.5})
    assert info.value.key_path == "flows[0].a_min"
    assert "less than or equal to 1" in info.value.detail and "flows.0.a_min = 1.5" in info.value.detail
    with pytest.raises(MissionError) as info:
        load_mission("levine-corner", {"planner.margn": 0.1})
    assert info.value.key_path == "planner.margn" and "did you mean 'margin'" in info.value.detail
    with pytest.raises(MissionError) as info:
        load_mission("levine-corner", {"flows.0.source": "nobody"})
    assert info.value.key_path == "flows[0].source" and "unknown robot 'nobody'" in info.value.detail


def test_overrides_reach_the_mission_and_its_digest():
    base = load_mission("levine-corner")
    same = load_mission("levine-corner", {})
    changed = load_mission("levine-corner", {"flows.0.a_min": 0.3, "channel.l0_dbm": -48.0})
    assert same.digest == base.digest
    assert changed.spec.flows[0].a_min == 0.3 and changed.spec.channel.l0_dbm == -48.0
    assert changed.digest != base.digest and changed.spec.robots == base.spec.robots


@pytest.mark.parametrize("name", bundled_missions())
def test_collected_files_load_the_same_mission(name):
    mission, files = collect_mission(name, {"planner.margin": 0.07})
    again = load_mission_files(files, {"planner.margin": 0.07})
    assert again.spec == mission.spec and again.digest == mission.digest and again.source == mission.source
    assert again.map.bounds == mission.map.bounds and again.map.free.equals(mission.map.free)


def test_collected_files_need_no_file_system(tmp_path):
    # a grid map: the mission, the map YAML and its image all travel
    folder = tmp_path / "copy"
    shutil.copytree(ROOT / "maps", folder / "maps")
    (folder / "missions").mkdir()
    shutil.copy(ROOT / "missions" / "lab-tee.yaml", folder / "missions" / "lab-tee.yaml")
    mission, files = collect_mission(folder / "missions" / "lab-tee.yaml")
    assert len(files.contents) == 3  # mission, map YAML, PGM image
    shutil.rmtree(folder)
    again = load_mission_files(files)
    assert again.digest == mission.digest and again.map.free.equals(mission.map.free)
    with pytest.raises(MissionError) as info:  # a map the files do not hold is not found
        load_mission_files(files, {"map": "../maps/levine-grw.yaml"})
    assert info.value.key_path == "map" and "map file not found" in info.value.detail


def test_a_mission_in_a_sweep_folder_is_found_next_to_the_sweep_file(tmp_path):
    data = yaml.safe_load((ROOT / "missions" / "lab-tee.yaml").read_text())
    data["map"] = str(ROOT / "maps" / "lab-tee.yaml")
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump(data))
    from commsnav.core.mission.loader import resolve_mission

    assert resolve_mission("mine.yaml", base=tmp_path / "sweep.yaml") == tmp_path / "mine.yaml"
    assert resolve_mission("lab-tee", base=tmp_path / "sweep.yaml").name == "lab-tee.yaml"
