"""commsnav sweep: local processes and a local Dask cluster agree, resume, infeasible points, bad values."""

import csv
import json
import math
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
import yaml
from scipy import stats

from commsnav.cli.app import app
from commsnav.cli.common import run_guarded
from helpers import ROOT

SMALL = {
    "name": "small",
    "mission": "lab-tee",
    "parameters": {"flows.0.a_min": [0.3, 0.5, 0.95]},  # 0.95: the start formation cannot carry it
    "systems": ["hybrid", "centralized"],
    "trials": 2,
    "duration": 8.0,
}


def sweep_file(folder, data, name="small.yaml"):
    path = folder / name
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The small sweep on two local worker processes."""
    folder = tmp_path_factory.mktemp("sweep")
    path = sweep_file(folder, SMALL)
    assert run_guarded(app, ["sweep", str(path), "-o", str(folder / "local"), "--workers", "2"]) == 0
    return path, folder / "local"


def files(root, pattern):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.glob(pattern))}


def table_without_wall_time(root):
    with (root / "trials.csv").open() as fh:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(fh)]


def test_a_local_dask_cluster_gives_the_same_results(local_run, run_cli, tmp_path):
    import logging

    from distributed import LocalCluster

    path, local = local_run
    # a cluster of our own, on loopback only, reached with --scheduler like any other
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=logging.CRITICAL) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        result = run_cli("sweep", path, "-o", tmp_path / "dask", "--scheduler", cluster.scheduler_address,
                         "--json")
    assert result.code == 0, result.err
    info = json.loads(result.out)
    assert info["points"] == {"planned": 2, "infeasible": 1}
    assert info["trials"] == {"finished": 8, "infeasible": 4}
    dask = tmp_path / "dask"
    for pattern in ("point-*/*/trial-*/log.csv", "point-*/*/trial-*/routes.csv"):
        mine, theirs = files(local, pattern), files(dask, pattern)
        assert len(mine) == 8 and mine == theirs
    assert table_without_wall_time(local) == table_without_wall_time(dask)
    run = json.loads((dask / "sweep.json").read_text())["runs"][0]
    assert run["engine"] == "dask" and run["scheduler"].startswith("tcp://127.0.0.1:") and run["workers"] == 2


def test_a_point_is_what_simulate_gives_with_the_same_seed(local_run, run_cli, tmp_path):
    _, local = local_run
    result = run_cli("simulate", "lab-tee", "--system", "hybrid", "--trials", "2", "--duration", "8",
                     "-o", tmp_path / "sim", "--json")
    assert result.code == 0, result.err
    for trial in ("trial-00", "trial-01"):  # lab-tee's own a_min is 0.3: point 0
        for name in ("log.csv", "routes.csv"):
            assert (tmp_path / "sim" / "hybrid" / trial / name).read_bytes() == \
                (local / "point-000" / "hybrid" / trial / name).read_bytes()
    sim_plan = json.loads((tmp_path / "sim" / "plan.json").read_text())
    point_plan = json.loads((local / "point-000" / "plan.json").read_text())
    assert sim_plan["formations"] == point_plan["formations"] and sim_plan["times"] == point_plan["times"]


def test_an_infeasible_point_is_recorded_and_the_table_reads_without_options(local_run):
    _, local = local_run
    point = json.loads((local / "point-002" / "point.json").read_text())
    assert point["status"] == "infeasible" and point["parameters"] == {"flows.0.a_min": 0.95}
    assert "flow scout -> ap fails at" in point["reason"] and point["detail"]["shortfall"] > 0
    assert not (local / "point-002" / "plan.json").exists()
    table = pd.read_csv(local / "trials.csv")
    assert len(table) == 3 * 2 * 2
    assert list(table["status"].value_counts().sort_index().items()) == [("finished", 8), ("infeasible", 4)]
    assert table["flows.0.a_min"].tolist() == [0.3] * 4 + [0.5] * 4 + [0.95] * 4
    done = table[table["status"] == "finished"]
    assert done["mean_rate_scout_ap"].between(0, 1.2).all() and (done["duration"] == 8.0).all()
    # the outcome columns are run.json's
    meta = json.loads((local / "point-001" / "centralized" / "trial-01" / "run.json").read_text())
    row = done[(done["point"] == 1) & (done["system"] == "centralized") & (done["trial"] == 1)].iloc[0]
    assert row["min_rate_scout_ap"] == pytest.approx(meta["outcome"]["flows"][0]["min_rate"])
    # and say what the rates are in (lab-tee streams 15 frames/s: a share)
    assert meta["flows"][0]["rate_unit"] == "share of the stream"
    assert (done["rate_unit_scout_ap"] == "share of the stream").all()
    assert (done["load_fps_scout_ap"] == 15).all()
    assert done["mean_delivered_fps_scout_ap"].between(0, 16).all()
    fps = meta["outcome"]["flows"][0]["mean_delivered_fps"]
    assert row["mean_delivered_fps_scout_ap"] == pytest.approx(fps)
    assert meta["overrides"] == {"flows.0.a_min": 0.5}
    parquet = pd.read_parquet(local / "trials.parquet")
    pd.testing.assert_frame_equal(parquet, table, check_dtype=False)
    summary = json.loads((local / "point-000" / "summary.json").read_text())
    assert set(summary) == {"hybrid", "centralized"} and summary["hybrid"]["trials"] == 2


def test_the_report_shows_outcome_against_the_parameter_with_intervals(local_run, run_cli, tmp_path):
    _, local = local_run
    result = run_cli("report", local, "-o", tmp_path / "report", "--json")
    assert result.code == 0, result.err
    info = json.loads(result.out)
    groups = info["parameters"]["flows.0.a_min"]
    assert [(g["value"], g["system"]) for g in groups] == [
        (v, s) for v in ("0.3", "0.5", "0.95") for s in ("hybrid", "centralized")]
    table = pd.read_csv(local / "trials.csv")
    for g in groups:
        if g["value"] == "0.95":
            assert g["trials"] == 0 and g["unplanned"] == 1
            continue
        rows = table[(table["flows.0.a_min"] == float(g["value"])) & (table["system"] == g["system"])]
        wins = int(rows["goal_reached"].sum())
        ci = stats.binomtest(wins, len(rows)).proportion_ci(0.95, method="wilson")
        assert g["goal"]["value"] == wins / len(rows)
        assert (g["goal"]["low"], g["goal"]["high"]) == pytest.approx((ci.low, ci.high), abs=1e-9)
        # the report recomputes each trial from log.csv, which keeps rates to 5 decimals (and the
        # minimum of rounded rates is the rounded minimum); t_{0.975, 1} = 12.7 would magnify the
        # rounding of two trials past the tolerance
        values = rows["min_rate_scout_ap"].to_numpy().round(5)
        low, high = stats.t.interval(0.95, len(values) - 1, loc=values.mean(), scale=stats.sem(values))
        assert g["min_rate"]["value"] == pytest.approx(values.mean(), abs=2e-5)  # CSV rounding
        if math.isfinite(low):
            assert g["min_rate"]["high"] == pytest.approx(high, abs=2e-5)
            assert g["min_rate"]["low"] == pytest.approx(max(0.0, low), abs=2e-5)
    report = (tmp_path / "report" / "report.md").read_text()
    assert "Wilson" in report and "infeasible" in report and "![Outcome against flows.0.a_min]" in report
    assert (tmp_path / "report" / "sweep-0-flows.0.a_min.png").stat().st_size > 10_000


def test_resume_after_an_interrupted_sweep_runs_only_the_missing_tasks(run_cli, tmp_path):
    data = {**SMALL, "parameters": {"flows.0.a_min": [0.3, 0.4, 0.5]}, "systems": ["hybrid"], "trials": 4,
            "duration": 15.0}
    path = sweep_file(tmp_path, data)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "commsnav.cli.app", "sweep", str(path), "-o", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("point-*/*/trial-*/run.json"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert json.loads((out / "sweep.json").read_text())["status"] == "interrupted"
    before = files(out, "point-*/*/trial-*/*")
    planned = len(list(out.glob("point-*/plan.json")))
    finished = len(list(out.glob("point-*/*/trial-*/run.json")))
    assert 2 <= finished < 12
    result = run_cli("sweep", path, "-o", out, "--json")
    assert result.code == 0, result.err
    info = json.loads(result.out)
    assert info["resumed"] == planned + finished and info["ran"] == 15 - planned - finished
    assert info["trials"] == {"finished": 12}
    after = files(out, "point-*/*/trial-*/*")
    assert {k: after[k] for k in before} == before  # what was done was not run again


def test_a_bad_override_is_exit_2_naming_its_key_path(run_cli, tmp_path):
    path = sweep_file(tmp_path, {**SMALL, "parameters": {"flows.0.a_min": [0.3, 1.5]}})
    result = run_cli("sweep", path, "-o", tmp_path / "out")
    assert result.code == 2 and "Traceback" not in result.err
    assert "parameters.flows.0.a_min: 1.5 (point 1)" in result.err
    assert "flows[0].a_min: expected less than or equal to 1" in result.err
    assert not (tmp_path / "out").exists()
    typo = sweep_file(tmp_path, {**SMALL, "parameters": {"planner.margn": [0.1]}}, "typo.yaml")
    result = run_cli("sweep", typo)
    assert result.code == 2 and "parameters.planner.margn" in result.err
    assert "did you mean 'margin'" in result.err


def test_another_sweep_is_not_written_into_a_sweep_directory(local_run, run_cli, tmp_path):
    _, local = local_run
    other = sweep_file(tmp_path, {**SMALL, "seed": 1})
    result = run_cli("sweep", other, "-o", local)
    assert result.code == 2 and "holds another sweep" in result.err


def test_engine_options_are_checked(run_cli, tmp_path):
    path = sweep_file(tmp_path, SMALL)
    assert run_cli("sweep", path, "--cluster", "local:2", "--scheduler", "tcp://127.0.0.1:1").code == 2
    assert run_cli("sweep", path, "--cluster", "local:2", "--workers", "2").code == 2
    bad = run_cli("sweep", path, "--cluster", "remote", "-o", tmp_path / "o")
    assert bad.code == 2 and "expected local:N" in bad.err


def test_schema_of_sweep_files(run_cli):
    result = run_cli("schema", "--sweep")
    assert result.code == 0
    schema = json.loads(result.out)
    assert {"mission", "parameters", "design", "systems", "trials", "seed"} <= set(schema["properties"])


def test_a_point_reports_like_a_run_with_its_own_values(local_run, run_cli, tmp_path):
    _, local = local_run
    result = run_cli("report", local / "point-001", "-o", tmp_path / "point", "--json")
    assert result.code == 0, result.err
    info = json.loads(result.out)
    assert not [n for n in info["notes"] if "changed since the run" in n]
    assert info["summary"]["hybrid"]["a_min"] == [0.5]


def test_trials_shorter_than_the_rate_window_have_no_rate_statistics(run_cli, tmp_path):
    path = sweep_file(tmp_path, {**SMALL, "parameters": {"planner.margin": [0.05]}, "systems": ["hybrid"],
                                 "trials": 1, "duration": 0.5})
    result = run_cli("sweep", path, "-o", tmp_path / "out", "--json")
    assert result.code == 0, result.err
    row = pd.read_csv(tmp_path / "out" / "trials.csv").iloc[0]
    assert row["status"] == "finished" and math.isnan(row["mean_rate_scout_ap"])
    assert json.loads((tmp_path / "out" / "point-000" / "summary.json").read_text())["hybrid"]["trials"] == 1
