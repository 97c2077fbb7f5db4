"""``commsnav deploy``: dry runs, clear errors for missing or silent hardware, Ctrl-C."""

import csv
import json
import os
import pty
import signal
import subprocess
import sys
import time

import pytest

from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import plan_mission
from commsnav.drivers.keyfile import new_key
from commsnav.drivers.testbed.xbee import Air, EmulatedXBee
from helpers import ROOT


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    path.write_text(json.dumps(plan_mission(load_mission("lab-tee"), seed=0).to_dict()))
    return path


@pytest.fixture(scope="module")
def key_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("key") / "mission.key"
    new_key(path)
    return path


def test_dry_run_rehearses_the_whole_team_and_logs(run_cli, plan_file, tmp_path):
    out = tmp_path / "run"
    res = run_cli("deploy", "lab-tee", "--plan", plan_file, "--dry-run", "--duration", "3",
                  "--time-scale", "2",
                  "--loss", "0.05", "-o", out)
    assert res.code == 0, res.err
    assert "ap: finished" in res.out and "plan dispatch: relay" in res.out
    for rid in ("ap", "relay", "scout"):
        names = {p.name for p in (out / rid).iterdir()}
        assert {"log.csv", "routes.csv", "run.json", "radio.csv", "flows.csv"} <= names
        meta = json.loads((out / rid / "run.json").read_text())
        assert meta["status"] == "finished" and meta["robot"] == rid and meta["dry_run"] is True
    assert (out / "ap" / "team.csv").exists() and oct((out / "mission.key").stat().st_mode & 0o777) == "0o600"
    relay = json.loads((out / "relay" / "run.json").read_text())
    assert relay["hardware"]["motors"]["version"].startswith("USB Roboclaw") and relay["waited_for_base"]


def test_new_key_writes_a_private_key_once(run_cli, tmp_path):
    path = tmp_path / "k"
    res = run_cli("deploy", "--new-key", path)
    assert res.code == 0 and oct(path.stat().st_mode & 0o777) == "0o600" and len(path.read_text()) == 65
    res = run_cli("deploy", "--new-key", path)
    assert res.code == 2 and "already exists" in res.err
    path.chmod(0o644)
    bad = tmp_path / "bad"
    bad.write_text("not a key")
    res = run_cli("deploy", "lab-tee", "--robot", "ap", "--radio", "/dev/null", "--key", bad)
    assert res.code == 2 and "64 hexadecimal digits" in res.err and "Traceback" not in res.err


@pytest.mark.parametrize(("args", "message"), [
    (["--robot", "nobody", "--dry-run"], "not in the mission"),
    (["--robot", "relay"], "give --radio PORT"),
    (["--robot", "relay", "--radio", "/dev/null"], "give --key FILE"),
    (["--base", "--radio", "/dev/null", "--key", "KEY"], "needs --plan"),
    (["--robot", "relay", "--radio", "/dev/null", "--loss", "0.2"], "--dry-run only"),
    (["--robot", "relay", "--dry-run", "--wiring", "m1,m1"], "wiring must be"),
    (["--robot", "relay", "--dry-run", "--pose", "gps"], "odometry"),
])
def test_bad_options_exit_2(run_cli, key_file, args, message):
    res = run_cli("deploy", "lab-tee", *[key_file if a == "KEY" else a for a in args])
    assert res.code == 2 and message in res.err and "Traceback" not in res.err


def test_missing_ports_and_silent_radio_exit_2(run_cli, plan_file, key_file, tmp_path):
    res = run_cli("deploy", "lab-tee", "--robot", "relay", "--plan", plan_file, "--key", key_file,
                  "--radio", tmp_path / "xbee0", "--motors", tmp_path / "roboclaw0", "-o", tmp_path / "a")
    assert res.code == 2 and "radio on" in res.err and "no such port" in res.err
    assert "Traceback" not in res.err
    master, slave = pty.openpty()
    try:
        start = time.monotonic()
        res = run_cli("deploy", "lab-tee", "--robot", "relay", "--plan", plan_file, "--key", key_file,
                      "--radio", os.ttyname(slave), "--motors", tmp_path / "roboclaw0", "-o", tmp_path / "b")
        assert res.code == 2 and "no answer to AT AP" in res.err and "AP=1" in res.err
        assert time.monotonic() - start < 3.0
    finally:
        os.close(master)
        os.close(slave)


def test_radio_answers_but_motors_are_missing(run_cli, plan_file, key_file, tmp_path):
    xbee = EmulatedXBee(Air(), 0x0013A200000000AA, "relay").start()
    try:
        res = run_cli("deploy", "lab-tee", "--robot", "relay", "--plan", plan_file, "--key", key_file,
                      "--radio", xbee.port, "--motors", tmp_path / "roboclaw0", "-o", tmp_path / "a")
        assert res.code == 2 and "motor controller on" in res.err and "no such port" in res.err
        res = run_cli("deploy", "lab-tee", "--robot", "relay", "--plan", plan_file, "--key", key_file,
                      "--radio", xbee.port, "-o", tmp_path / "b")
        assert res.code == 2 and "relay is mobile: give --motors PORT" in res.err
    finally:
        xbee.stop()


def test_static_access_point_runs_without_motors(run_cli, plan_file, key_file, tmp_path):
    xbee = EmulatedXBee(Air(), 0x0013A200000000AB, "ap").start()
    try:
        res = run_cli("deploy", "lab-tee", "--robot", "ap", "--plan", plan_file, "--radio", xbee.port,
                      "--key", key_file,
                      "--duration", "0.5", "-o", tmp_path / "ap")
    finally:
        xbee.stop()
    assert res.code == 0, res.err
    meta = json.loads((tmp_path / "ap" / "run.json").read_text())
    assert meta["hardware"]["motors"] is None and meta["deploy"]["rounds"] == 6
    assert xbee.sent_payloads == 6 + 1  # it broadcast every round (and one status), heard by nobody


def test_ctrl_c_stops_and_keeps_the_log(plan_file, key_file, tmp_path):
    out = tmp_path / "run"
    xbee = EmulatedXBee(Air(), 0x0013A200000000AC, "ap").start()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "commsnav.cli.app", "deploy", "lab-tee", "--robot", "ap", "--plan",
             str(plan_file), "--radio", xbee.port, "--key", str(key_file), "--duration", "600",
             "-o", str(out)],
            cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"}, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True,
        )
        log = out / "log.csv"
        deadline = time.time() + 30
        while time.time() < deadline and (not log.exists() or log.stat().st_size < 1500):
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        stdout, err = proc.communicate(timeout=30)
    finally:
        xbee.stop()
    assert proc.returncode == 130, err
    assert "interrupted: motors stopped" in err and "Traceback" not in err
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "interrupted" and meta["deploy"]["rounds"] > 5
    with log.open() as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == meta["deploy"]["rounds"] + 1 and all(len(r) == len(rows[0]) for r in rows)
