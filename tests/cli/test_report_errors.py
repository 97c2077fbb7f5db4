"""Broken inputs to ``commsnav report``: clear messages naming the file (and line), exit code 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    from commsnav.cli.app import app
    from commsnav.cli.common import run_guarded

    out = tmp_path_factory.mktemp("good") / "run"
    assert run_guarded(app, ["simulate", "levine-corner", "--duration", "5", "-o", str(out), "--json"]) == 0
    return out


@pytest.fixture
def broken(good_run, tmp_path) -> Path:
    """A fresh copy of the good run to break."""
    copy = tmp_path / "run"
    shutil.copytree(good_run, copy)
    return copy


def _fails(run_cli, *args, expect: str) -> str:
    res = run_cli("report", *args, "-o", Path(args[0]).parent / "report-out")
    assert res.code == 2, (res.code, res.out, res.err)
    assert "Traceback" not in res.err and "internal error" not in res.err
    flat = " ".join(res.err.split())
    assert expect in flat, flat
    return flat


def test_missing_directory(run_cli, tmp_path):
    _fails(run_cli, tmp_path / "nope", expect="nope: no such directory")


def test_directory_without_trials(run_cli, tmp_path):
    (tmp_path / "empty").mkdir()
    _fails(run_cli, tmp_path / "empty", expect="empty: no trial found")


def test_missing_log_csv(run_cli, broken):
    (broken / "hybrid" / "trial-00" / "log.csv").unlink()
    _fails(run_cli, broken, expect="trial-00/log.csv: file not found")


def test_truncated_csv_cut_mid_line(run_cli, broken):
    log = broken / "hybrid" / "trial-00" / "log.csv"
    text = log.read_text()
    lines = text.count("\n")
    log.write_text(text[: len(text) - 17])  # mid-way through the last row
    _fails(run_cli, broken, expect=f"log.csv:{lines}: the last line is incomplete")


def test_truncated_csv_at_a_line_boundary_mid_round(run_cli, broken):
    log = broken / "hybrid" / "trial-00" / "log.csv"
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:-2]))  # 3 of the 5 robots' rows of the last round
    _fails(run_cli, broken, expect="the last round has 3 of 5 robots' rows")


def test_garbled_number_names_file_line_and_column(run_cli, broken):
    log = broken / "hybrid" / "trial-00" / "log.csv"
    lines = log.read_text().splitlines(keepends=True)
    fields = lines[41].split(",")
    fields[3] = "1.2.3"
    lines[41] = ",".join(fields)
    log.write_text("".join(lines))
    _fails(run_cli, broken, expect="trial-00/log.csv:42: column 'x': '1.2.3' is not a number")


def test_row_with_missing_fields(run_cli, broken):
    log = broken / "hybrid" / "trial-00" / "log.csv"
    lines = log.read_text().splitlines(keepends=True)
    lines[9] = ",".join(lines[9].split(",")[:5]) + "\n"
    log.write_text("".join(lines))
    _fails(run_cli, broken, expect="log.csv:10: expected 19 fields, found 5")


def test_run_json_not_json(run_cli, broken):
    meta = broken / "hybrid" / "trial-00" / "run.json"
    meta.write_text('{\n  "system": "hybrid",\n  "trial": \n}\n')
    _fails(run_cli, broken, expect="trial-00/run.json:4: not valid JSON: Expecting value")


def test_run_json_missing_keys(run_cli, broken):
    meta = broken / "hybrid" / "trial-00" / "run.json"
    meta.write_text('{"system": "hybrid"}')
    _fails(run_cli, broken, expect="run.json: key 'robots' missing")


def test_missing_run_json(run_cli, broken):
    (broken / "hybrid" / "trial-00" / "run.json").unlink()
    _fails(run_cli, broken, expect="run.json: file not found")


def test_empty_csv(run_cli, broken):
    (broken / "hybrid" / "trial-00" / "log.csv").write_text("")
    _fails(run_cli, broken, expect="log.csv:1: the file is empty")


def test_garbled_routes_csv_when_animating(run_cli, broken):
    routes = broken / "hybrid" / "trial-00" / "routes.csv"
    lines = routes.read_text().splitlines(keepends=True)
    fields = lines[3].split(",")
    fields[2] = "nobody"  # t, flow, source, target, alpha
    lines[3] = ",".join(fields)
    routes.write_text("".join(lines))
    _fails(run_cli, broken, "--animate", expect="routes.csv:4: column 'source': unknown robot")
