"""The per-mission radio key: written once with ``commsnav deploy --new-key FILE``, read with ``--key``.

The file holds the 32-byte key as 64 hexadecimal digits and a newline, mode 0600 (readable by
its owner only). Copy the same file to the base station and every robot of the team.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from commsnav.core.control.auth import KEY_SIZE
from commsnav.core.errors import CommsnavError


class KeyFileError(CommsnavError):
    """A key file that is missing, unreadable or not a key (exit code 2)."""

    def __init__(self, path: Path, detail: str) -> None:
        self.path, self.detail = path, detail
        super().__init__(f"key file {path}: {detail}")


def new_key(path: Path) -> bytes:
    """Write a fresh random key to ``path`` (mode 0600); refuses to overwrite a file.

    Raises:
        KeyFileError: the file exists or cannot be written.
    """
    key = secrets.token_bytes(KEY_SIZE)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise KeyFileError(path, "already exists (a new key would lock out the robots holding it)") from None
    except OSError as exc:
        raise KeyFileError(path, f"cannot create: {exc.strerror}") from None
    with os.fdopen(fd, "w") as fh:
        fh.write(key.hex() + "\n")
    os.chmod(path, 0o600)
    return key


def read_key(path: Path) -> tuple[bytes, str | None]:
    """Read a key file; returns the key and a warning if others may read the file.

    Raises:
        KeyFileError: missing, unreadable, or not 64 hexadecimal digits.
    """
    try:
        text = path.read_text(encoding="ascii").strip()
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise KeyFileError(path, "not found (commsnav deploy --new-key FILE writes one)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(path, f"cannot read: {exc}") from None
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
