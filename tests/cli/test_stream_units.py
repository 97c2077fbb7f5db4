"""Every rate a user reads says its unit: log.csv, run.json, the summary and the report."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import yaml

from helpers import ROOT


def _mission(tmp_path, load):
    data = yaml.safe_load((ROOT / "missions" / "lab-tee.yaml").read_text())
    data["map"] = str(ROOT / "maps" / "lab-tee.yaml")
    data["flows"][0]["load_fps"] = load
    path = tmp_path / f"m-{load}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("load", [15, "saturate"])
def test_the_logs_say_the_unit_of_every_rate(run_cli, tmp_path, load):
    out = tmp_path / "run"
    res = run_cli("simulate", _mission(tmp_path, load), "--system", "hybrid", "--duration", "8", "-o", out)
    assert res.code == 0, res.err
    trial = out / "hybrid" / "trial-00"
    meta = json.loads((trial / "run.json").read_text())
    unit = "share of the stream" if load == 15 else "frames per slot"
    assert meta["flows"][0]["rate_unit"] == unit and meta["flows"][0]["load_fps"] == load
    assert meta["flows"][0]["payload_bytes"] == 100
    assert meta["outcome"]["flows"][0]["rate_unit"] == unit
    frames = meta["outcome"]["frames"][0]
    assert frames["generated"] == frames["delivered"] + frames["queued"] + frames["dropped"] + frames["lost"]
    log = pd.read_csv(trial / "log.csv")  # pandas reads it without options
    lab = "scout_ap"
    rate, got, offered = (log[f"{p}_{lab}"].to_numpy() for p in ("rate", "delivered_fps", "offered_fps"))
    late = log["t"].to_numpy() >= 2.0  # past the 2 s window's warm-up
    if load == 15:
        # a stream: the rate is delivered over offered frames; 15 frames/s are offered
        assert np.allclose(rate[late], got[late] / offered[late], atol=2e-3)
        assert np.allclose(offered[late], 15.0, atol=1.0)
    else:
        # a backlog: the rate is frames per slot, 50 slots per second
        assert np.allclose(rate[late], got[late] / 50.0, atol=1e-4)
    assert unit in res.out  # the summary says it
    report = run_cli("report", out, "-o", tmp_path / "report")
    assert report.code == 0, report.err
    text = (tmp_path / "report" / "report.md").read_text()
    assert f"rates of {lab} (mean, min, worst, a_min): {unit}" in text


def test_a_report_reads_a_log_written_before_rates_had_units(run_cli, tmp_path):
    out = tmp_path / "run"
    assert run_cli("simulate", _mission(tmp_path, "saturate"), "--system", "hybrid", "--duration", "4",
                   "-o", out).code == 0
    trial = out / "hybrid" / "trial-00"
    meta = json.loads((trial / "run.json").read_text())
    for flow in meta["flows"]:
        del flow["rate_unit"], flow["load_fps"], flow["payload_bytes"]
    for flow in meta["outcome"]["flows"]:
        del flow["rate_unit"], flow["mean_delivered_fps"]
    del meta["outcome"]["frames"]
    (trial / "run.json").write_text(json.dumps(meta))
    log = pd.read_csv(trial / "log.csv")
    log.drop(columns=[c for c in log.columns if "_fps_" in c]).to_csv(trial / "log.csv", index=False)
    report = run_cli("report", out, "-o", tmp_path / "report")
    assert report.code == 0, report.err
    assert "frames per slot" in (tmp_path / "report" / "report.md").read_text()


def test_the_live_deploy_line_says_its_rates_are_frames_per_slot_of_a_backlogged_source():
    from types import SimpleNamespace

    from commsnav.cli.deploy_live import delivered_line
    from commsnav.core.mission.loader import load_mission

    mission = load_mission(ROOT / "missions" / "lab-tee.yaml")
    agent = SimpleNamespace(mission=mission, labels=["scout_ap"], last_t=12.3,
                            measured=lambda: np.array([0.42]))
    line = delivered_line(agent)
    assert "frames per slot of a backlogged source" in line
    assert "scout_ap 0.420 (21.0 frames/s)" in line  # 0.42 x 50 slots/s
