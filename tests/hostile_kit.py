"""Helpers of the hostile-input suite (issue 13) and its fuzz harness: a small mission, the
real CLI in-process and in a child process, private mount namespaces."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from helpers import ROOT

MISSION = ROOT / "missions" / "lab-tee.yaml"
MAP = ROOT / "maps" / "lab-tee.yaml"


def mission_data() -> dict:
    """lab-tee as a dict, its map given by absolute path (so a copy can live anywhere)."""
    data = yaml.safe_load(MISSION.read_text())
    data["map"] = str(MAP)
    return data


def write_mission(path: Path, data: dict | None = None, **sections) -> Path:
    doc = mission_data() if data is None else data
    for key, value in sections.items():
        doc[key] = value
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def cli(*args: object) -> int:
    from commsnav.cli.app import app
    from commsnav.cli.common import run_guarded

    return run_guarded(app, [str(a) for a in args])


def stuck_mission(path: Path) -> Path:
    """lab-tee whose scout is stalled for good: a run that only a signal ends."""
    return write_mission(path, simulation={
        "duration": 5000.0,
        "events": [{"type": "motor_stall", "robot": "scout", "trigger": {"at_time": 0.0},
                    "duration": 4000.0}],
    })


COMMSNAV = [sys.executable, "-c", "from commsnav.cli.app import main; main()"]


def spawn(*args: object, cwd: Path | None = None) -> subprocess.Popen:
    """The real CLI in a child process (for signals and mount namespaces)."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([*COMMSNAV, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=cwd)


def _can_unshare() -> bool:
    if not shutil.which("unshare"):
        return False
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt || "
                            "mount -t tmpfs -o size=64k tmpfs /tmp"], capture_output=True)
    return probe.returncode == 0


UNSHARE = _can_unshare()
needs_unshare = pytest.mark.skipif(not UNSHARE, reason="needs user and mount namespaces (unshare -rm)")


def in_namespace(script: str, cwd: Path) -> subprocess.CompletedProcess:
    """Run a shell script in a private user and mount namespace (its mounts vanish with it).

    ``$COMMSNAV`` in the script runs the real CLI.
    """
    wrapper = cwd / "commsnav.sh"
    run = "from commsnav.cli.app import main; main()"
    wrapper.write_text(f"#!/bin/sh\nexec '{sys.executable}' -c '{run}' \"$@\"\n")
    wrapper.chmod(0o755)
    env = {**os.environ, "COMMSNAV": str(wrapper)}
    return subprocess.run(["unshare", "-rm", "sh", "-c", script], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)
