"""SIGTERM is Ctrl-C (issue 13, class 2): flushed logs, run.json interrupted, 143; workers stop."""

from __future__ import annotations

import csv
import json
import signal
import time
from pathlib import Path

from hostile_kit import alive as _alive
from hostile_kit import descendants as _descendants
from hostile_kit import spawn, stuck_mission
from hostile_kit import wait_for as _wait_for


def _rows_logged(log: Path, at_least: int = 50) -> bool:
    try:
        return log.read_text().count("\n") > at_least
    except OSError:
        return False


def _check_trial(trial: Path) -> dict:
    meta = json.loads((trial / "run.json").read_text())
    assert meta["status"] == "interrupted", meta["status"]
    text = (trial / "log.csv").read_text()
    assert text.endswith("\n")
    rows = list(csv.DictReader(text.splitlines()))
    assert len({len(r) for r in rows}) == 1
    # nothing buffered was lost: the last logged round is the last one run
    assert float(rows[-1]["t"]) == round(meta["final_t"], 4)
    return meta


def test_sigterm_during_simulate(tmp_path, tee_plan):
    mission = stuck_mission(tmp_path / "stuck.yaml")
    out = tmp_path / "run"
    proc = spawn("simulate", mission, "--plan", tee_plan, "--ignore-digest", "-o", out)
    assert _wait_for(lambda: _rows_logged(out / "hybrid" / "trial-00" / "log.csv"))
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "interrupted: kept the 1 trial logs" in err and "Traceback" not in err
    _check_trial(out / "hybrid" / "trial-00")
    assert (out / "summary.json").is_file()


def _interrupt_workers(tmp_path, tee_plan, sig):
    mission = stuck_mission(tmp_path / "stuck.yaml")
    out = tmp_path / "run"
    proc = spawn("simulate", mission, "--plan", tee_plan, "--ignore-digest", "--trials", "4",
                 "--workers", "2", "-o", out)
    trials = [out / "hybrid" / f"trial-{i:02d}" for i in range(2)]
    assert _wait_for(lambda: all(_rows_logged(t / "log.csv") for t in trials))
    workers = _descendants(proc.pid)
    assert workers
    started = time.monotonic()
    proc.send_signal(sig)  # to the parent only, as `kill` does
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - started < 30
    assert proc.returncode == 128 + sig, err
    assert "2 trial(s) not started" in err and "Traceback" not in err
    for trial in trials:
        _check_trial(trial)
    assert not (out / "hybrid" / "trial-02").exists()
    assert _wait_for(lambda: not any(_alive(p) for p in workers), timeout=10), "orphaned workers"


def test_sigint_to_the_parent_of_workers(tmp_path, tee_plan):
    _interrupt_workers(tmp_path, tee_plan, signal.SIGINT)


def test_sigterm_to_the_parent_of_workers(tmp_path, tee_plan):
    _interrupt_workers(tmp_path, tee_plan, signal.SIGTERM)


def test_sigterm_during_deploy_stops_the_motors_first(tmp_path, tee_plan):
    from commsnav.drivers.keyfile import new_key
    from commsnav.drivers.testbed.roboclaw import EmulatedRoboClaw
    from commsnav.drivers.testbed.xbee import Air, EmulatedXBee

    new_key(tmp_path / "mission.key")
    out = tmp_path / "relay"
    xbee = EmulatedXBee(Air(), 0x0013A200000000AD, "relay").start()
    motors = EmulatedRoboClaw().start()
    try:
        proc = spawn("deploy", "lab-tee", "--robot", "relay", "--plan", tee_plan, "--radio", xbee.port,
                     "--motors", motors.port, "--key", tmp_path / "mission.key", "--duration", "600",
                     "-o", out)
        moving = _wait_for(lambda: _rows_logged(out / "log.csv", 15) and motors.speeds() != (0.0, 0.0), 60)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert moving, err
        stopped = motors.speeds()
    finally:
        xbee.stop()
        motors.stop()
    assert proc.returncode == 143, err
    assert "interrupted: motors stopped" in err and "Traceback" not in err
    assert stopped == (0.0, 0.0)  # the agent stopped the motors on its way out
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "interrupted" and meta["deploy"]["rounds"] >= 15
    rows = list(csv.reader((out / "log.csv").read_text().splitlines()))
    assert len(rows) == meta["deploy"]["rounds"] + 1 and all(len(r) == len(rows[0]) for r in rows)
