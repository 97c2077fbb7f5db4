"""The safe file primitives (core/safeio.py) on real files, FIFOs and devices."""

from __future__ import annotations

import os
import stat
import time
from pathlib import Path

import pytest

from commsnav.core import safeio
from commsnav.core.errors import DataError
from commsnav.runlog import safewrite


def test_reads_a_regular_file_within_its_limit(tmp_path):
    (tmp_path / "f").write_bytes(b"x" * 100)
    assert safeio.read_regular(tmp_path / "f", 100) == b"x" * 100
    with pytest.raises(DataError, match="too large"):
        safeio.read_regular(tmp_path / "f", 99)


@pytest.mark.parametrize("kind", ["fifo", "dir", "/dev/zero", "/dev/null", "/proc/self/status", "missing"])
def test_refuses_what_is_not_a_regular_file_without_blocking(tmp_path, kind):
    path = {"fifo": tmp_path / "fifo", "dir": tmp_path, "missing": tmp_path / "nope"}.get(kind, kind)
    if kind == "fifo":
        os.mkfifo(path)  # nobody writes to it: opening it for reading would block forever
    started = time.monotonic()
    with pytest.raises(DataError) as info:
        safeio.read_regular(path, 1000)
    assert time.monotonic() - started < 1.0
    assert info.value.file == str(path)


def test_a_link_to_a_device_is_refused(tmp_path):
    (tmp_path / "link").symlink_to("/dev/zero")
    with pytest.raises(DataError, match="character device"):
        safeio.read_regular(tmp_path / "link", 1000)


def test_text_must_be_utf8(tmp_path):
    (tmp_path / "f").write_bytes(b"\xff\xfe")
    with pytest.raises(DataError, match="not UTF-8"):
        safeio.read_text(tmp_path / "f", 100)


def test_atomic_write_replaces_whole_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "sub" / "plan.json"
    safewrite.atomic_write(target, "one")
    safewrite.atomic_write(target, b"two")
    assert target.read_text() == "two" and os.listdir(tmp_path / "sub") == ["plan.json"]
    assert stat.S_IMODE(target.stat().st_mode) == safewrite.FILE_MODE


def test_atomic_write_replaces_a_link_not_what_it_names(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("keep")
    (tmp_path / "out.json").symlink_to(victim)
    safewrite.atomic_write(tmp_path / "out.json", "new")
    assert victim.read_text() == "keep" and not (tmp_path / "out.json").is_symlink()


@pytest.mark.parametrize("target", ["dir", "/dev/null", "under-file", "/proc/self/x"])
def test_atomic_write_refuses(tmp_path, target):
    (tmp_path / "file").write_text("x")
    path = {"dir": tmp_path, "under-file": tmp_path / "file" / "x"}.get(target, target)
    with pytest.raises(DataError):
        safewrite.atomic_write(path, "data")
    assert (tmp_path / "file").read_text() == "x"


def test_row_file_is_new_and_skips_a_repeated_batch(tmp_path):
    rows = safewrite.RowFile(tmp_path / "log.csv", "a,b\n")
    rows.write("1,2\n", batch=0)
    rows.write("1,2\n", batch=0)  # the same batch again, after an interrupt: not doubled
    rows.write("3,4\n", batch=1)
    rows.close()
    assert (tmp_path / "log.csv").read_text() == "a,b\n1,2\n3,4\n"
    with pytest.raises(DataError, match="never appended"):
        safewrite.RowFile(tmp_path / "log.csv")


def test_row_file_never_opens_through_a_link(tmp_path):
    (tmp_path / "log.csv").symlink_to(tmp_path / "elsewhere.csv")
    with pytest.raises(DataError):
        safewrite.RowFile(tmp_path / "log.csv")
    assert not (tmp_path / "elsewhere.csv").exists()


def test_image_header_is_checked_before_decoding(tmp_path):
    raw = b"P5\n6000 6000\n255\n" + bytes(10)
    started = time.monotonic()
    with pytest.raises(DataError, match="at most"):
        safeio.grey_image(raw, tmp_path / "x.pgm")
    assert time.monotonic() - started < 1.0
    with pytest.raises(DataError, match="not a readable image"):
        safeio.grey_image(b"GIF89a" + bytes(100), tmp_path / "x.gif")


def test_safe_names():
    assert safeio.safe_name("../../etc/passwd") == "etc-passwd"
    assert safeio.safe_name("...") == "unnamed" and safeio.safe_name("", "run") == "run"
    assert safewrite.child(Path("/r"), "a/../b") == Path("/r/a-..-b")  # one component


def test_a_resumed_row_file_continues_after_its_last_complete_row(tmp_path):
    path = tmp_path / "radio.csv"
    path.write_text("a,b\n1,2\n3,")  # a restarted agent: its last row was cut
    rows = safewrite.RowFile(path, "a,b\n", resume=True)
    rows.write("5,6\n")
    rows.close()
    assert path.read_text() == "a,b\n1,2\n5,6\n"
    (tmp_path / "link.csv").symlink_to(path)
    with pytest.raises(DataError):
        safewrite.RowFile(tmp_path / "link.csv", "a,b\n", resume=True)
