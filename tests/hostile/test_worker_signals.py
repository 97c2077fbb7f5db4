"""Signals at any moment of a multi-process simulate: while its workers start, while they run.

Whatever the moment, the run ends with 128 + the signal, no trial is reported as a bug, the
message's counts are what is on the disk, and no worker outlives the command.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import time

import pytest

from hostile_kit import COMMSNAV, stuck_mission
from hostile_kit import alive as _alive
from hostile_kit import descendants as _descendants

# Moments after the first worker process appears, in seconds: at once (it is still being
# forked and unpickled), a little later (importing), and while trials run.
MOMENTS = (0.0, 0.05, 0.3, 1.5)


def _first_child(pid: int, timeout: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if len(_descendants(pid)) >= 2:  # the fork server and a worker
            return True
        time.sleep(0.01)
    return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("group", [True, False], ids=["to-the-group", "to-the-parent"])
def test_a_signal_at_a_random_moment_of_worker_start_up(tmp_path, tee_plan, sig, group):
    rng = random.Random(f"{sig}-{group}")
    moment = rng.choice(MOMENTS) + rng.uniform(0.0, 0.05)
    mission = stuck_mission(tmp_path / "stuck.yaml")
    out = tmp_path / "run"
    proc = subprocess.Popen([*COMMSNAV, "simulate", str(mission), "--plan", str(tee_plan), "--ignore-digest",
                             "--trials", "3", "--workers", "2", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert _first_child(proc.pid)
    time.sleep(moment)
    workers = _descendants(proc.pid)
    if group:
        os.killpg(proc.pid, sig)  # as a terminal's Ctrl-C: every process of the group
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, (moment, err)
    assert "internal error" not in err and "Traceback" not in err and "a bug" not in err, (moment, err)
    kept = re.search(r"kept the (\d+) trial logs", err)
    assert kept, err
    assert int(kept.group(1)) == len(list(out.glob("*/trial-*/log.csv"))), (moment, err)
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(p) for p in workers), f"orphaned workers after a signal at {moment:.2f} s"


def test_sigterm_ends_a_rehearsal_with_143(tmp_path, tee_plan):
    from hostile_kit import spawn, wait_for

    out = tmp_path / "rehearsal"
    proc = spawn("deploy", "lab-tee", "--plan", tee_plan, "--dry-run", "--duration", "600", "-o", out)
    assert wait_for(lambda: (out / "ap" / "log.csv").is_file() and
                     (out / "ap" / "log.csv").read_text().count("\n") > 20, 90)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "interrupted: motors stopped" in err and "Traceback" not in err
