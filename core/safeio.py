"""Safe file primitives shared by the loader, the run logs and the commands.

Pure primitives, no policy beyond the file system's:

* :func:`read_regular` reads a regular file only (never a FIFO, a device or a kernel
  pseudo-file, which could block or never end), with a size limit per kind of file;
* :func:`grey_image` checks an image's header (format and dimensions) before decoding it;
* :func:`atomic_write` replaces a file whole: a private temporary file in the same
  directory, fsync, rename; on any failure the previous file is left as it was;
* :class:`RowFile` appends whole rows to a new file and, when a write fails (a full disk),
  cuts the file back to its last complete row;
* :func:`safe_name` turns text from data (a robot id, a system name) into one file-name
  component.

Every problem is a :class:`~commsnav.core.errors.DataError` that names the path (exit 2).
"""

from __future__ import annotations

import io
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any

from commsnav.core.errors import DataError

MiB = 1024 * 1024

#: Largest file of each kind that commsnav reads, in bytes (docs/testing.md).
LIMITS = {
    "mission": 1 * MiB,
    "map": 8 * MiB,
    "image": 64 * MiB,
    "plan": 256 * MiB,
    "run.json": 64 * MiB,
    "log": 512 * MiB,
}
#: Largest occupancy-grid image, in pixels (a 4000 x 4000 ROS map: 200 m square at 5 cm).
MAX_IMAGE_PIXELS = 16_000_000
#: Image formats a map may use (Pillow's names: PGM is a PPM-family format).
IMAGE_FORMATS = ("PPM", "PNG")
#: Trees commsnav never reads or writes: kernel pseudo-files can block, never end, or act.
PSEUDO_ROOTS = ("/proc", "/sys", "/dev")
FILE_MODE = 0o644

_KINDS = {
    stat.S_IFDIR: "a directory",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFIFO: "a FIFO (named pipe)",
    stat.S_IFSOCK: "a socket",
    stat.S_IFLNK: "a symbolic link",
}


def _kind(mode: int) -> str:
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


def _problem(exc: OSError) -> str:
    if isinstance(exc, FileNotFoundError):
        return "no such file or directory"
    if isinstance(exc, NotADirectoryError):
        return "a component of the path is not a directory"
    return exc.strerror or type(exc).__name__


def _pseudo(path: Path) -> bool:
    try:
        full = os.path.realpath(path)
    except (OSError, ValueError):
        return False
    return any(full == root or full.startswith(root + "/") for root in PSEUDO_ROOTS)


def _refuse_pseudo(path: Path) -> None:
    if _pseudo(path):
        raise DataError(path, 0, f"refusing a path under {', '.join(PSEUDO_ROOTS)} (kernel pseudo-files)")


def read_regular(path: Path, limit: int, missing: str = "file not found") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes.

    The file is checked before it is opened (a FIFO or a device is never opened) and again
    on the open descriptor, and read no further than the limit.

    Args:
        path: the file (symbolic links are followed: the file they name must be regular).
        limit: largest size accepted, bytes (see :data:`LIMITS`).
        missing: the message when the file does not exist.

    Raises:
        DataError: missing, not a regular file, under /proc, /sys or /dev, unreadable or
            larger than ``limit``.
    """
    path = Path(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise DataError(path, 0, missing) from None
    except (OSError, ValueError) as exc:
        detail = _problem(exc) if isinstance(exc, OSError) else str(exc)
        raise DataError(path, 0, f"cannot read: {detail}") from None
    if not stat.S_ISREG(info.st_mode):
        raise DataError(path, 0, f"not a regular file ({_kind(info.st_mode)})")
    _refuse_pseudo(path)
    _check_size(path, info.st_size, limit)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError as exc:
        raise DataError(path, 0, f"cannot read: {_problem(exc)}") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):  # replaced between stat and open
            raise DataError(path, 0, "not a regular file")
        chunks: list[bytes] = []
        size = 0
        while size <= limit:
            chunk = os.read(fd, min(MiB, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise DataError(path, 0, f"cannot read: {_problem(exc)}") from None
    finally:
        os.close(fd)
    _check_size(path, size, limit)
    return b"".join(chunks)


def _check_size(path: Path, size: int, limit: int) -> None:
    if size > limit:
        raise DataError(path, 0, f"too large: {size} bytes or more; at most {limit} are read for this kind")


def read_text(path: Path, limit: int, missing: str = "file not found") -> str:
    """A regular UTF-8 text file (see :func:`read_regular`).

    Raises:
        DataError: as :func:`read_regular`, or the bytes are not UTF-8.
    """
    raw = read_regular(path, limit, missing)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DataError(path, 0, f"not UTF-8 text (byte {exc.start})") from None


def grey_image(raw: bytes, path: Path, max_pixels: int = MAX_IMAGE_PIXELS) -> Any:
    """Decode a PGM or PNG image to grey levels 0..255, checking its header first.

    Args:
        raw: the file's bytes.
        path: the file, for messages.
        max_pixels: largest width x height accepted.

    Returns:
        (H, W) float64 array of grey levels.

    Raises:
        DataError: not a PGM/PNG image, too many pixels, or truncated or corrupt data.
    """
    import warnings

    import numpy as np
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(raw), formats=list(IMAGE_FORMATS)) as img:
                width, height = img.size
                if width < 1 or height < 1 or width * height > max_pixels:
                    raise DataError(
                        path, 0, f"image of {width} x {height} pixels: at most {max_pixels} pixels are read"
                    )
                grey = np.asarray(img.convert("L"), dtype=np.float64)
    except DataError:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise DataError(
            path, 0, f"image too large: its header declares more than {Image.MAX_IMAGE_PIXELS} pixels, "
            f"at most {max_pixels} are read"
        ) from None
    except UnidentifiedImageError:
        raise DataError(path, 0, "not a readable image (expected PGM or PNG)") from None
    except Exception as exc:  # Pillow raises many types for corrupt data: all mean "not readable"
        detail = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise DataError(path, 0, f"not a readable image (expected PGM or PNG): {detail}") from None
    if grey.shape != (height, width):
        raise DataError(path, 0, "the image data does not match its header")
    return grey


def check_target(path: Path) -> None:
    """Raise unless ``path`` may be (re)written as a regular file.

    Raises:
        DataError: the path is under /proc, /sys or /dev, exists and is a directory, a
            device, a FIFO or a socket, or lies under something that is not a directory.
    """
    path = Path(path)
    _refuse_pseudo(path)
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        _check_ancestor(path)
        return
    except NotADirectoryError:
        raise DataError(path, 0, "cannot write: a component of the path is not a directory") from None
    except OSError as exc:
        raise DataError(path, 0, f"cannot write: {_problem(exc)}") from None
    if stat.S_ISDIR(info.st_mode):
        raise DataError(path, 0, "cannot write: it is a directory (give a file name)")
    if not (stat.S_ISREG(info.st_mode) or stat.S_ISLNK(info.st_mode)):
        raise DataError(path, 0, f"cannot write: not a regular file ({_kind(info.st_mode)})")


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
    _refuse_pseudo(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise DataError(path, 0, "cannot create the directory: a file of that name exists") from None
    except OSError as exc:
        raise DataError(path, 0, f"cannot create the directory: {_problem(exc)}") from None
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
        raise DataError(path, 0, f"cannot write: {_problem(exc)}") from None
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
        raise DataError(path, 0, f"cannot write: {_problem(exc)} (the previous file is unchanged)") from None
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
        _refuse_pseudo(self.path)
        mode = os.O_RDWR if resume else os.O_WRONLY | os.O_EXCL  # resume reads the last row back
        flags = mode | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
        try:
            self._fd: int | None = os.open(self.path, flags | os.O_NONBLOCK, FILE_MODE)
        except FileExistsError:
            raise DataError(self.path, 0, "exists already: a run log is never appended to") from None
        except OSError as exc:
            raise DataError(self.path, 0, f"cannot create: {_problem(exc)}") from None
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
            raise DataError(self.path, 0, f"not a regular file ({_kind(info.st_mode)})")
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
            raise DataError(self.path, 0, f"cannot write: {_problem(exc)} (kept the rows before)") from None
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
                raise DataError(self.path, 0, f"cannot write: {_problem(exc)}") from None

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


_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def safe_name(text: str, fallback: str = "unnamed", max_length: int = 64) -> str:
    """One file-name component made from ``text``: letters, digits, ``_``, ``.``, ``-`` only.

    Separators, ``..``, control characters and anything else become ``-``; the result never
    starts with ``.`` or ``-``, is never empty, and is at most ``max_length`` long.
    """
    name = _UNSAFE.sub("-", str(text)).strip(".-")[:max_length].strip(".-")
    return name or fallback


def child(directory: Path, name: str, fallback: str = "unnamed") -> Path:
    """``directory / safe_name(name)``: a path that stays directly inside ``directory``."""
    return Path(directory) / safe_name(name, fallback)
