"""The per-mission radio key: written once with ``commsnav deploy --new-key FILE``, read with ``--key``.

The file holds the 32-byte key as 64 hexadecimal digits and a newline, mode 0600 (readable by
its owner only). Copy the same file to the base station and every robot of the team.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
import tempfile
from pathlib import Path

from commsnav.core import safeio
from commsnav.core.control.auth import KEY_SIZE
from commsnav.core.errors import CommsnavError, DataError


class KeyFileError(CommsnavError):
    """A key file that is missing, unreadable or not a key (exit code 2)."""

    def __init__(self, path: Path, detail: str) -> None:
        self.path, self.detail = path, detail
        super().__init__(f"key file {path}: {detail}")


_EXISTS = "already exists (a new key would lock out the robots holding it)"


def new_key(path: Path) -> bytes:
    """Write a fresh random key to ``path`` (mode 0600); refuses to overwrite a file.

    The key is written to a private temporary file in the same directory (``O_EXCL``, mode
    0600) and fsynced, then hard-linked to ``path``, which fails if ``path`` exists: the key
    file appears whole or not at all (a full disk leaves no empty key file behind).

    Raises:
        KeyFileError: the file exists or cannot be written.
    """
    key = secrets.token_bytes(KEY_SIZE)
    path = Path(path)
    if os.path.lexists(path):
        raise KeyFileError(path, _EXISTS)
    try:
        safeio.refuse_pseudo(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:64]}.", suffix=".tmp", dir=path.parent or ".")
    except (DataError, OSError) as exc:
        raise KeyFileError(path, f"cannot create: {_detail(exc)}") from None
    try:
        try:
            with os.fdopen(fd, "w", encoding="ascii") as fh:
                fh.write(key.hex() + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o600)
            os.link(tmp, path)
        except FileExistsError:
            raise KeyFileError(path, _EXISTS) from None
        except OSError as exc:
            raise KeyFileError(path, f"cannot write: {_detail(exc)}") from None
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    return key


def _detail(exc: Exception) -> str:
    if isinstance(exc, DataError):
        return exc.detail
    if isinstance(exc, OSError):
        return safeio.problem_of(exc)
    return str(exc)


def read_key(path: Path) -> tuple[bytes, str | None]:
    """Read a key file; returns the key and a warning if others may read the file.

    The file is read with :func:`commsnav.core.safeio.read_text` (a regular file only, at
    most ``safeio.LIMITS["key"]`` bytes): a FIFO, a device or a link to one is refused.

    Raises:
        KeyFileError: missing, unreadable, not a regular file, too large, or not 64
            hexadecimal digits.
    """
    path = Path(path)
    try:
        text = safeio.read_text(path, safeio.LIMITS["key"],
                                missing="not found (commsnav deploy --new-key FILE writes one)").strip()
        mode = path.stat().st_mode
    except DataError as exc:
        raise KeyFileError(path, _detail(exc)) from None
    except OSError as exc:
        raise KeyFileError(path, f"cannot read: {_detail(exc)}") from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_SIZE:
        raise KeyFileError(path, f"expected {2 * KEY_SIZE} hexadecimal digits (written by --new-key)")
    warning = None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        warning = f"key file {path} is readable by others: chmod 600 {path}"
    return key, warning
