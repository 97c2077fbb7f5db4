"""The JSON files commsnav writes and reads (plans, run.json), with errors that name the file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from commsnav.core.errors import DataError


def read_json(path: Path, missing: str = "file not found") -> Any:
    """Parse a JSON file.

    Args:
        path: the file.
        missing: the message when it does not exist.

    Raises:
        DataError: the file is missing, unreadable or not JSON (with the line of the error).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(path, 0, missing) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(path, 0, f"cannot read: {exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(path, exc.lineno, f"not valid JSON: {exc.msg} (column {exc.colno})") from None


def to_jsonable(value: Any) -> Any:
    """Numpy arrays and scalars to plain JSON types, recursively."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
