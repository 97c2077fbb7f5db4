"""Sweep files: validated like missions, their designs, and the missions of their points."""

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.errors import MissionError
from commsnav.core.mission.loader import bundled_sweeps
from commsnav.core.sweep import load_point, load_sweep
from commsnav.core.sweep.design import grid_size
from commsnav.core.sweep.spec import SweepSpec


def write(tmp_path, data, name="s.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


BASE = {"mission": "lab-tee", "parameters": {"flows.0.a_min": [0.3, 0.4]}}

# what is wrong -> (key path the message names, words it must contain)
BAD = [
    ({**BASE, "trial": 2}, "trial", "did you mean 'trials'"),
    ({**BASE, "systems": ["hybird"]}, "systems[0]", "hybrid"),
    ({**BASE, "design": "grd"}, "design", "grid"),
    ({**BASE, "mission": "lab-te"}, "mission", "did you mean 'lab-tee'"),
    ({**BASE, "parameters": {}}, "parameters", "at least 1"),
    ({**BASE, "parameters": {"flows..a_min": [1]}}, "parameters.flows..a_min", "not a key path"),
    ({**BASE, "parameters": {"flows.0.a_min": [0.3], "flows[0].a_min": [0.4]}}, "parameters.flows[0].a_min",
     "names the same value"),
    ({**BASE, "parameters": {"channel.l0_dbm": {"low": -50, "high": -40}}}, "parameters.channel.l0_dbm",
     "a grid needs a list"),
    ({**BASE, "parameters": {"channel.l0_dbm": []}}, "parameters.channel.l0_dbm", "at least one value"),
    ({**BASE, "design": "random"}, "samples", "required with design: random"),
    ({**BASE, "samples": 3}, "samples", "only for design: random"),
    ({**BASE, "design": "random", "samples": 2, "parameters": {"channel.l0_dbm": {"low": 1, "high": 1}}},
     "parameters.channel.l0_dbm", "low < high"),
    ({**BASE, "design": "random", "samples": 2,
      "parameters": {"planner.margin": {"low": 0, "high": 1, "log": True}}},
     "parameters.planner.margin", "low > 0"),
    ({**BASE, "systems": ["hybrid", "hybrid"]}, "systems", "twice"),
    ({**BASE, "parameters": {"a": list(range(400)), "b": list(range(400))}}, "parameters", "more than"),
]


@pytest.mark.parametrize(("data", "key", "words"), BAD)
def test_a_bad_sweep_file_names_its_key_path(tmp_path, data, key, words):
    with pytest.raises(MissionError) as info:
        load_sweep(write(tmp_path, data))
    assert info.value.key_path == key, str(info.value)
    assert words in info.value.detail


def test_the_bundled_sweep_loads_by_name():
    assert "corner-amin" in bundled_sweeps()
    sweep = load_sweep("corner-amin")
    assert sweep.spec.systems == ["hybrid", "centralized"] and sweep.spec.trials == 10
    assert [p.values["flows.0.a_min"] for p in sweep.points] == [0.3, 0.4, 0.5, 0.6]
    assert sweep.mission.name == "levine-corner.yaml"
    for point in sweep.points:
        mission, _ = load_point(sweep, point)
        assert mission.spec.flows[0].a_min == point.values["flows.0.a_min"]


def test_a_grid_is_every_combination_first_parameter_slowest(tmp_path):
    data = {**BASE, "parameters": {"flows.0.a_min": [0.3, 0.4], "planner.margin": [0.02, 0.05, 0.1]},
            "replicates": 2, "seed": 5}
    sweep = load_sweep(write(tmp_path, data))
    assert grid_size(sweep.spec) == 6 and len(sweep.points) == 12
    combos = [(p.values["flows.0.a_min"], p.values["planner.margin"]) for p in sweep.points[::2]]
    assert combos == [(a, m) for a in (0.3, 0.4) for m in (0.02, 0.05, 0.1)]
    first = [(p.index, p.design, p.replicate, p.seed) for p in sweep.points[:3]]
    assert first == [(0, 0, 0, 5), (1, 0, 1, 6), (2, 1, 0, 5)]


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31), st.floats(-80, -40), st.floats(0.1, 20), st.integers(1, 30))
def test_a_random_design_is_seeded_and_inside_its_ranges(seed, low, width, samples):
    data = {"mission": "lab-tee", "design": "random", "samples": samples, "seed": seed,
            "parameters": {"channel.l0_dbm": {"low": low, "high": low + width},
                           "planner.algorithm": ["rrtconnect", "rrtstar"],
                           "planner.margin": {"low": 0.01, "high": 0.2, "log": True}}}
    spec = SweepSpec.model_validate(data)
    from commsnav.core.sweep.design import design_values

    first, again = design_values(spec), design_values(spec)
    assert first == again and len(first) == samples
    for values in first:
        assert low <= values["channel.l0_dbm"] <= low + width
        assert 0.01 <= values["planner.margin"] <= 0.2
        assert values["planner.algorithm"] in ("rrtconnect", "rrtstar")
    other = design_values(spec.model_copy(update={"seed": seed + 1}))
    assert other != first


def test_a_value_the_mission_cannot_take_is_reported_at_the_sweep_parameter(tmp_path):
    sweep = load_sweep(write(tmp_path, {**BASE, "parameters": {"flows.0.a_min": [0.3, 1.5]}}))
    load_point(sweep, sweep.points[0])
    with pytest.raises(MissionError) as info:
        load_point(sweep, sweep.points[1])
    err = info.value
    assert err.file == str(tmp_path / "s.yaml") and err.key_path == "parameters.flows.0.a_min"
    assert "1.5 (point 1)" in err.detail and "flows[0].a_min" in err.detail
