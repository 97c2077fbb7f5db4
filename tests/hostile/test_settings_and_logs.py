"""Settings the simulator cannot honour exactly are refused; seeds beyond 64 bits are refused
before a sweep starts, and an error never leaves sweep.json "running"; a 10 MB CSV line is a
broken log (exit 2), not a bug."""

from __future__ import annotations

import json

import pytest
import yaml

from hostile_kit import mission_data, refused, write_mission


@pytest.mark.parametrize(("rate", "dt", "nearest"), [
    (3.0, 0.05, ["3.33333 Hz (6 steps)", "2.85714 Hz (7 steps)"]),
    (40.0, 0.05, ["20 Hz (1 step)"]),
    (8.0, 0.05, ["10 Hz (2 steps)", "6.66667 Hz (3 steps)"]),
])
def test_a_controller_rate_between_motion_steps_is_refused_with_the_nearest_rates(run_cli, tmp_path, rate, dt,
                                                                                 nearest):
    data = mission_data()
    data["controller"] = {**data.get("controller", {}), "rate_hz": rate}
    data["simulation"] = {**data.get("simulation", {}), "dt": dt}
    flat = refused(run_cli("validate", write_mission(tmp_path / "m.yaml", data)), "controller.rate_hz")
    for text in nearest:
        assert text in flat, flat


@pytest.mark.parametrize(("rate", "dt"), [(10.0, 0.05), (5.0, 0.05), (20.0, 0.05), (10.0, 0.1), (4.0, 0.001)])
def test_a_rate_of_whole_motion_steps_is_taken(run_cli, tmp_path, rate, dt):
    data = mission_data()
    data["controller"] = {**data.get("controller", {}), "rate_hz": rate}
    data["simulation"] = {**data.get("simulation", {}), "dt": dt}
    res = run_cli("validate", write_mission(tmp_path / "m.yaml", data), "--json")
    assert res.code == 0, res.err


@pytest.mark.parametrize("seed", [2**63, 2**64, 2**100])
def test_a_sweep_seed_beyond_64_bits_is_refused_before_anything_is_written(run_cli, tmp_path, seed):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"mission": "lab-tee", "parameters": {"flows.0.a_min": [0.3]},
                                     "systems": ["hybrid"], "trials": 1, "seed": seed, "duration": 1}))
    refused(run_cli("sweep", sweep, "-o", tmp_path / "out"), "seed", "less than or equal")
    assert not (tmp_path / "out").exists()


def test_an_error_while_a_sweep_writes_its_table_leaves_it_failed_not_running(run_cli, tmp_path,
                                                                               monkeypatch):
    from commsnav.core.errors import DataError
    from commsnav.runlog.sweep import run as sweep_run

    def full_disk(root, *args, **kwargs):
        raise DataError(root / "trials.csv", 0, "cannot write: No space left on device")

    monkeypatch.setattr(sweep_run, "write_table", full_disk)
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"mission": "lab-tee", "parameters": {"flows.0.a_min": [0.3]},
                                     "systems": ["hybrid"], "trials": 1, "duration": 0.5}))
    refused(run_cli("sweep", sweep, "-o", tmp_path / "out", "--json"), "No space left on device")
    assert json.loads((tmp_path / "out" / "sweep.json").read_text())["status"] == "failed"


def test_a_10_mb_csv_line_is_a_broken_log(run_cli, run_copy, tmp_path):
    log = run_copy / "hybrid" / "trial-00" / "log.csv"
    lines = log.read_text().split("\n")
    lines[2] = "x" * (10 * 1024 * 1024)
    log.write_text("\n".join(lines))
    refused(run_cli("report", run_copy, "-o", tmp_path / "rep"), "log.csv:3", "field larger than field limit")


def _with_map(tmp_path, text):
    the_map = tmp_path / "map.yaml"
    the_map.write_text(text)
    data = mission_data()
    data["map"] = str(the_map)
    return write_mission(tmp_path / "m.yaml", data)


def test_a_grid_map_without_its_image_is_reported_as_a_missing_image(run_cli, tmp_path):
    mission = _with_map(tmp_path, "resolution: 0.05\norigin: [0, 0, 0]\n")
    flat = refused(run_cli("validate", mission), "image: required key is missing")
    assert "unknown key 'resolution'" not in flat


@pytest.mark.parametrize(("shape", "where"), [
    ("[[0, 0], [10, 0], [10, .nan], [0, 10]]", "free[0][2][1]"),
    ("[0, 0, .inf, 10]", "free[0][2]"),
])
def test_a_non_finite_vertex_is_shown_where_it_is(run_cli, tmp_path, shape, where):
    mission = _with_map(tmp_path, f"free:\n  - {shape}\n")
    flat = refused(run_cli("validate", mission), where, "finite number")
    assert "got a list" not in flat


def test_a_big_sweep_says_it_is_checking_when_no_bar_can_be_drawn(run_cli, tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(yaml.safe_dump({"mission": "lab-tee", "parameters": {"planner.margin": [True] * 60},
                                     "systems": ["hybrid"], "trials": 1}))
    res = run_cli("sweep", sweep, "-o", tmp_path / "out")
    assert res.code == 2 and "checking 60 points" in res.err, res.err
