"""Helpers of the hostile-input suite (issue 13) and its fuzz harness: a small mission, the
real CLI in-process and in a child process, private mount namespaces."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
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


def refused(res, *words: str) -> str:
    """Check a CLI result is exit 2 with one clean message holding ``words``; return it."""
    assert res.code == 2, (res.code, res.out, res.err)
    assert "Traceback" not in res.err and "internal error" not in res.err
    flat = " ".join(res.err.split())
    for word in words:
        assert word in flat, flat
    return flat


SPECIAL_KINDS = ("/dev/zero", "/dev/null", "/dev/full", "/proc/self/environ", "FIFO", "DIR", "MISSING",
                 "LINK_TO_ZERO", "/", "x" * 5000)


def special_path(kind: str, sandbox: Path) -> str:
    """A hostile path (one of :data:`SPECIAL_KINDS`) made real in ``sandbox``."""
    if kind == "FIFO":
        fifo = sandbox / "fifo"
        if not fifo.exists():
            os.mkfifo(fifo)
        return str(fifo)
    if kind == "DIR":
        return str(sandbox)
    if kind == "MISSING":
        return str(sandbox / "missing" / "file")
    if kind == "LINK_TO_ZERO":
        link = sandbox / "zero-link"
        if not link.is_symlink():
            link.symlink_to("/dev/zero")
        return str(link)
    return kind


def document_paths(node, prefix=()):
    """Every key path of a JSON-like document (the first 6 items of each list)."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from document_paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node[:6]):
            yield from document_paths(v, prefix + (i,))


def mutate(draw, base, junk, max_changes: int = 3):
    """A copy of ``base`` with 1..max_changes values replaced, nudged, deleted, renamed or added.

    ``draw`` is Hypothesis' draw function (call it from a ``@st.composite`` strategy).
    """
    import copy

    from hypothesis import strategies as st

    doc = copy.deepcopy(base)
    paths = [p for p in document_paths(doc) if p]
    for _ in range(draw(st.integers(1, max_changes))):
        path = draw(st.sampled_from(paths))
        parent = doc
        try:
            for key in path[:-1]:
                parent = parent[key]
            last = path[-1]
            op = draw(st.sampled_from(["replace", "replace", "nudge", "nudge", "delete", "rename", "add"]))
            value = parent[last]
            if op == "nudge" and isinstance(value, int | float) and not isinstance(value, bool):
                # a plausible value: the example gets past the schema, into the checks and the run
                parent[last] = type(value)(value * draw(st.sampled_from([0.5, 0.9, 1.1, 1.5, 2, -1, 0])))
            elif op in ("replace", "nudge"):
                parent[last] = draw(junk)
            elif op == "delete":
                del parent[last]
            elif op == "rename" and isinstance(parent, dict):
                parent[str(last) + draw(st.text(min_size=1, max_size=2))] = parent.pop(last)
            elif op == "add" and isinstance(parent, dict):
                parent[draw(st.text(min_size=1, max_size=6))] = draw(junk)
            elif op == "add" and isinstance(parent, list):
                parent.append(draw(junk))
        except (KeyError, IndexError, TypeError):
            continue
    return doc


def descendants(pid: int) -> set[int]:
    parents: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                parents[int(entry)] = int(open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    found, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier} - found
        found |= frontier
    return found


def alive(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_for(predicate, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return False
