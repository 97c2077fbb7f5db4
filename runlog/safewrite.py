"""Safe writing primitives of the run logs and the commands (reading is :mod:`commsnav.core.safeio`).

* :func:`atomic_write` replaces a file whole: a private temporary file in the same
  directory, fsync, rename; on any failure the previous file is left as it was;
* :class:`RowFile` appends whole rows to a new file and, when a write fails (a full disk),
  cuts the file back to its last complete row;
* :func:`check_target` / :func:`make_dirs` refuse kernel pseudo-files, directories and devices
  as targets; :func:`child` keeps a data-made name directly inside its directory.

Every problem is a :class:`~commsnav.core.errors.DataError` that names the path (exit 2).
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

from commsnav.core.errors import DataError
from commsnav.core.safeio import MiB, kind_of, problem_of, refuse_pseudo, safe_name

FILE_MODE = 0o644


def check_target(path: Path) -> None:
    """Raise unless ``path`` may be (re)written as a regular file.

    Raises:
        DataError: the path is under /proc, /sys or /dev, exists and is a directory, a
            device, a FIFO or a socket, or lies under something that is not a directory.
    """
    path = Path(path)
    refuse_pseudo(path)
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        _check_ancestor(path)
        return
    except NotADirectoryError:
        raise DataError(path, 0, "cannot write: a component of the path is not a directory") from None
    except OSError as exc:
        raise DataError(path, 0, f"cannot write: {problem_of(exc)}") from None
    if stat.S_ISDIR(info.st_mode):
        raise DataError(path, 0, "cannot write: it is a directory (give a file name)")
    if not (stat.S_ISREG(info.st_mode) or stat.S_ISLNK(info.st_mode)):
        raise DataError(path, 0, f"cannot write: not a regular file ({kind_of(info.st_mode)})")


def _check_ancestor(path: Path) -> None:
    """The nearest existing ancestor of a missing path must be a directory."""
    for parent in path.absolute().parents:
        if os.path.lexists(parent):
            if not parent.is_dir():
                raise DataError(path, 0, f"cannot write: {parent} is not a directory")
            return


def make_dirs(path: Path) -> Path:
    """Create a directory and its parents (existing ones are fine).

    Raises:
        DataError: under /proc, /sys or /dev, a component is a file, or creation fails.
    """
    path = Path(path)
    refuse_pseudo(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise DataError(path, 0, "cannot create the directory: a file of that name exists") from None
    except OSError as exc:
        raise DataError(path, 0, f"cannot create the directory: {problem_of(exc)}") from None
    return path


def atomic_write(path: Path, data: bytes | str) -> None:
    """Replace ``path`` whole with ``data``, or leave it as it was.

    Writes a private temporary file in the same directory (created with ``O_EXCL``, so no
    link is followed), fsyncs it, renames it over ``path`` (which replaces a symbolic link
    rather than the file it names) and fsyncs the directory. The parent directory is created
    when missing.

    Raises:
        DataError: the target is not writable (see :func:`check_target`), or a write fails
            (a full disk, a read-only file system); the previous file is untouched.
    """
    path = Path(path)
    payload = data.encode("utf-8") if isinstance(data, str) else data
    check_target(path)
    parent = path.parent
    make_dirs(parent)
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise DataError(path, 0, f"cannot write: {problem_of(exc)}") from None
    try:
        try:
            _write_all(fd, payload)
            os.fchmod(fd, FILE_MODE)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except OSError as exc:
        _unlink(Path(tmp))
        detail = f"cannot write: {problem_of(exc)} (the previous file is unchanged)"
        raise DataError(path, 0, detail) from None
    except BaseException:
        _unlink(Path(tmp))
        raise
    _sync_dir(parent)


def _write_all(fd: int, payload: bytes) -> None:
    view = memoryview(payload)
    while view:
        written = os.write(fd, view)
        view = view[written:]


def _unlink(path: Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _sync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class RowFile:
    """A new file that grows by whole rows (CSV lines), never a partial one.

    The file is created (never opened if it exists, never through a link) and every
    :meth:`write` adds complete lines; if it fails part way (a full disk, or an interrupt
    between two system calls) the file is cut back to its last complete row before the
    error is raised. Numbered batches make a repeated write harmless (see :meth:`write`).

    Args:
        path: the file to create.
        header: the first line(s), written at once.
        resume: continue an existing file (a restarted robot agent) instead of refusing it:
            it must be a regular file (never a link); an incomplete last line is cut off
            first, and the header is not written again.

    Raises:
        DataError: the file exists (and not ``resume``), or cannot be created or written.
    """

    def __init__(self, path: Path, header: str = "", resume: bool = False) -> None:
        self.path = Path(path)
        refuse_pseudo(self.path)
        mode = os.O_RDWR if resume else os.O_WRONLY | os.O_EXCL  # resume reads the last row back
        flags = mode | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
        try:
            self._fd: int | None = os.open(self.path, flags | os.O_NONBLOCK, FILE_MODE)
        except FileExistsError:
            raise DataError(self.path, 0, "exists already: a run log is never appended to") from None
        except OSError as exc:
            raise DataError(self.path, 0, f"cannot create: {problem_of(exc)}") from None
        size = self._resume_at() if resume else 0
        self._mark = (size, -1)  # (bytes written, last batch number): one attribute, set at once
        if header and size == 0:
            self.write(header)

    def _resume_at(self) -> int:
        """Where an existing file's complete rows end (the file is cut there)."""
        assert self._fd is not None
        info = os.fstat(self._fd)
        if not stat.S_ISREG(info.st_mode):
            os.close(self._fd)
            self._fd = None
            raise DataError(self.path, 0, f"not a regular file ({kind_of(info.st_mode)})")
        size = info.st_size
        if size:
            tail = os.pread(self._fd, min(size, MiB), max(0, size - MiB))
            end = tail.rfind(b"\n")
            size = size - len(tail) + end + 1 if end >= 0 else (0 if size <= MiB else size)
        self._cut(size)
        return size

    @property
    def size(self) -> int:
        """Bytes of complete rows in the file."""
        return self._mark[0]

    def write(self, text: str, batch: int | None = None) -> None:
        """Append complete lines (``text`` ends with a newline).

        Args:
            text: the lines.
            batch: a number that increases with every batch of rows; a batch that was written
                already is skipped, so a caller interrupted after the write may repeat it.

        Raises:
            DataError: the write failed; the file ends with the last complete row.
        """
        if self._fd is None:
            raise DataError(self.path, 0, "written after it was closed")
        size, last = self._mark
        if batch is not None and batch <= last:
            return
        payload = text.encode("utf-8")
        try:
            _write_all(self._fd, payload)
        except OSError as exc:
            self._cut(size)
            raise DataError(self.path, 0, f"cannot write: {problem_of(exc)} (kept the rows before)") from None
        except BaseException:  # KeyboardInterrupt part way: no half row either
            self._cut(size)
            raise
        self._mark = (size + len(payload), last if batch is None else batch)

    def _cut(self, size: int) -> None:
        assert self._fd is not None
        try:
            os.ftruncate(self._fd, size)
            os.lseek(self._fd, size, os.SEEK_SET)
        except OSError:
            pass

    def sync(self) -> None:
        """Flush the file to the disk (fsync)."""
        if self._fd is not None:
            try:
                os.fsync(self._fd)
            except OSError as exc:
                raise DataError(self.path, 0, f"cannot write: {problem_of(exc)}") from None

    def close(self) -> None:
        """Flush to the disk (best effort) and close; closing twice is fine."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            os.fsync(fd)
        except OSError:
            pass
        os.close(fd)


def child(directory: Path, name: str, fallback: str = "unnamed") -> Path:
    """``directory / safe_name(name)``: a path that stays directly inside ``directory``."""
    return Path(directory) / safe_name(name, fallback)
