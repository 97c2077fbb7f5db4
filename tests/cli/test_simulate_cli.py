import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from helpers import ROOT


def test_simulate_all_systems_writes_logs(run_cli, tmp_path):
    out = tmp_path / "runs"
    result = run_cli("simulate", "levine-corner", "--system", "all", "--trials", "1", "--duration", "20",
                     "-o", out, "--json")
    assert result.code == 0, result.err
    info = json.loads(result.out)
    assert set(info["systems"]) == {"hybrid", "centralized", "distributed"}
    for system in ("hybrid", "centralized", "distributed"):
        trial = out / system / "trial-00"
        meta = json.loads((trial / "run.json").read_text())
        assert meta["status"] == "finished" and meta["system"] == system
        assert meta["outcome"]["duration"] == pytest.approx(20.0)
        with (trial / "log.csv").open() as fh:
            rows = list(csv.DictReader(fh))
        expected = {"t", "robot", "x", "y", "waypoint", "speed", "rate_sensing_ap", "margin_sensing_ap"}
        assert expected <= set(rows[0])
        assert len(rows) == 5 * 201  # 5 robots, 10 Hz for 20 s, both ends
        assert float(rows[-1]["t"]) == pytest.approx(20.0)
    assert (out / "plan.json").is_file() and (out / "summary.json").is_file()


def test_simulate_reads_a_plan_and_rejects_a_foreign_one(run_cli, tmp_path):
    plan = tmp_path / "plan.json"
    assert run_cli("plan", "levine-corner", "-o", plan, "--json").code == 0
    other = run_cli("simulate", "levine-stall", "--plan", plan, "--duration", "5", "-o", tmp_path / "r")
    assert other.code == 2 and "--ignore-digest" in other.err  # another mission file
    ok = run_cli("simulate", "levine-stall", "--plan", plan, "--ignore-digest", "--duration", "5",
                 "-o", tmp_path / "r")
    assert ok.code == 0, ok.err
    bad = run_cli("simulate", "lab-tee", "--plan", plan, "--duration", "5", "-o", tmp_path / "r2")
    assert bad.code == 2 and "the plan is for robots" in bad.err
    garbled = tmp_path / "garbled.json"
    garbled.write_text('{"format": "commsnav-plan",\n  "version": ')
    res = run_cli("simulate", "levine-corner", "--plan", garbled, "-o", tmp_path / "r3")
    assert res.code == 2 and "garbled.json:2" in res.err and "Traceback" not in res.err


def test_ctrl_c_keeps_what_was_written(tmp_path):
    # a mission that cannot finish by itself: the sensing robot's motors stall for good
    data = yaml.safe_load((ROOT / "missions" / "levine-corner.yaml").read_text())
    data["map"] = str(ROOT / "maps" / "levine-grw.yaml")
    data["simulation"] = {"duration": 5000.0, "events": [
        {"type": "motor_stall", "robot": "sensing", "trigger": {"at_time": 0.0}, "duration": 4000.0}
    ]}
    mission = tmp_path / "stuck.yaml"
    mission.write_text(yaml.safe_dump(data))
    out = tmp_path / "runs"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "commsnav.cli.app", "simulate", str(mission),
         "-o", str(out)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    log = out / "hybrid" / "trial-00" / "log.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not log.exists() or log.stat().st_size < 20_000):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted" in err and "Traceback" not in err
    meta = json.loads((log.parent / "run.json").read_text())
    assert meta["status"] == "interrupted"
    with log.open() as fh:
        rows = list(csv.reader(fh))
    assert len(rows) > 100 and all(len(r) == len(rows[0]) for r in rows)


def test_simulate_a_patrol_reports_where_the_rate_dipped(run_cli, tmp_path):
    data = yaml.safe_load((ROOT / "missions" / "levine-patrol.yaml").read_text())
    data["map"] = str(ROOT / "maps" / "levine-grw.yaml")
    data["task"]["patrol"]["laps"] = 1
    mission = tmp_path / "one-lap.yaml"
    mission.write_text(yaml.safe_dump(data))
    out = tmp_path / "runs"
    result = run_cli("simulate", mission, "-o", out)
    assert result.code == 0, result.err
    assert "hybrid, leader_ap: " in result.out
    assert "below a_min" in result.out  # "below a_min x% of the time: ..." or "never below a_min"
    meta = json.loads((out / "hybrid" / "trial-00" / "run.json").read_text())
    outcome = meta["outcome"]
    assert outcome["task_done"] and set(outcome["below_near"]) == {"leader_ap"}
    below = outcome["below_near"]["leader_ap"]
    assert sum(below.values()) == pytest.approx(outcome["flows"][0]["time_below"], abs=1e-6)
    assert set(below) <= {"A", "B", "C", "D", "E"}
    summary = json.loads((out / "summary.json").read_text())
    assert "below_near" in summary["hybrid"]
