"""stdout that cannot be written: full, closed, an ASCII-only encoding (exit 2, one message);
a broken pipe ends the command quietly with 141, as a Unix tool killed by SIGPIPE."""

from __future__ import annotations

import os
import subprocess

import pytest

from hostile_kit import COMMSNAV

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def _run(args, **kw):
    env = {**ENV, **kw.pop("env", {})}
    return subprocess.run([*COMMSNAV, *args], capture_output=True, text=True, env=env, timeout=120, **kw)


@pytest.mark.parametrize("args", [["validate", "lab-tee"], ["validate", "lab-tee", "--json"], ["schema"]])
def test_a_full_stdout_is_exit_2(args):
    with open("/dev/full", "w") as full:
        res = subprocess.run([*COMMSNAV, *args], stdout=full, stderr=subprocess.PIPE, text=True, env=ENV,
                             timeout=120)
    assert res.returncode == 2, res.stderr
    assert "standard output: cannot write: No space left on device" in res.stderr
    assert "Traceback" not in res.stderr and "internal error" not in res.stderr


def test_a_closed_stdout_is_exit_2():
    res = subprocess.run(["sh", "-c", 'exec "$@" >&-', "sh", *COMMSNAV, "validate", "lab-tee"],
                         stderr=subprocess.PIPE, text=True, env=ENV, timeout=120)
    assert res.returncode == 2, res.stderr
    assert "standard output: cannot write" in res.stderr and "Traceback" not in res.stderr


def test_an_ascii_only_stdout_is_exit_2_and_the_message_is_readable():
    res = _run(["validate", "lab-tee"], env={"PYTHONIOENCODING": "ascii", "LC_ALL": "C", "LANG": "C"})
    assert res.returncode == 2, res.stderr
    assert "its encoding ascii cannot show" in res.stderr and "PYTHONIOENCODING=utf-8" in res.stderr
    assert "Traceback" not in res.stderr
    json_res = _run(["validate", "lab-tee", "--json"], env={"PYTHONIOENCODING": "ascii", "LC_ALL": "C"})
    assert json_res.returncode == 0, json_res.stderr  # JSON is ASCII


@pytest.mark.parametrize("args", [["validate", "lab-tee"], ["validate", "lab-tee", "--json"], ["schema"]])
def test_a_broken_pipe_ends_quietly_with_141(args):
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first write: every write meets a broken pipe
    try:
        res = subprocess.run([*COMMSNAV, *args], stdout=write, stderr=subprocess.PIPE, text=True, env=ENV,
                             timeout=120)
    finally:
        os.close(write)
    assert res.returncode == 141, res.stderr
    assert res.stderr == ""
