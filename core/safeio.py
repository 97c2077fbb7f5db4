"""Safe reading primitives of the loader and the run-log readers.

Writing is in :mod:`commsnav.runlog.safewrite`.

Pure primitives, no policy beyond the file system's:

* :func:`read_regular` reads a regular file only (never a FIFO, a device or a kernel
  pseudo-file, which could block or never end), with a size limit per kind of file;
* :func:`grey_image` checks an image's header (format and dimensions) before decoding it;
* :func:`safe_name` turns text from data (a robot id, a system name) into one file-name
  component.

Every problem is a :class:`~commsnav.core.errors.DataError` that names the path (exit 2).
"""

from __future__ import annotations

import io
import os
import re
import stat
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
    "key": 4096,
}
#: Largest occupancy-grid image, in pixels (a 4000 x 4000 ROS map: 200 m square at 5 cm).
MAX_IMAGE_PIXELS = 16_000_000
#: Image formats a map may use (Pillow's names: PGM is a PPM-family format).
IMAGE_FORMATS = ("PPM", "PNG")
#: Trees commsnav never reads or writes: kernel pseudo-files can block, never end, or act.
PSEUDO_ROOTS = ("/proc", "/sys", "/dev")

_KINDS = {
    stat.S_IFDIR: "a directory",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFIFO: "a FIFO (named pipe)",
    stat.S_IFSOCK: "a socket",
    stat.S_IFLNK: "a symbolic link",
}


def kind_of(mode: int) -> str:
    """What a non-regular file is, for messages (``mode`` from ``os.stat``)."""
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


def problem_of(exc: OSError) -> str:
    """An OS error in a few words, for messages."""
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


def refuse_pseudo(path: Path) -> None:
    """Raise :class:`DataError` for a path under /proc, /sys or /dev."""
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
        detail = problem_of(exc) if isinstance(exc, OSError) else str(exc)
        raise DataError(path, 0, f"cannot read: {detail}") from None
    if not stat.S_ISREG(info.st_mode):
        raise DataError(path, 0, f"not a regular file ({kind_of(info.st_mode)})")
    refuse_pseudo(path)
    _check_size(path, info.st_size, limit)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError as exc:
        raise DataError(path, 0, f"cannot read: {problem_of(exc)}") from None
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
        raise DataError(path, 0, f"cannot read: {problem_of(exc)}") from None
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


_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def safe_name(text: str, fallback: str = "unnamed", max_length: int = 64) -> str:
    """One file-name component made from ``text``: letters, digits, ``_``, ``.``, ``-`` only.

    Separators, ``..``, control characters and anything else become ``-``; the result never
    starts with ``.`` or ``-``, is never empty, and is at most ``max_length`` long.
    """
    name = _UNSAFE.sub("-", str(text)).strip(".-")[:max_length].strip(".-")
    return name or fallback
