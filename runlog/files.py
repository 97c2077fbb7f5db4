"""The JSON files commsnav writes and reads (plans, run.json), with errors that name the file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from commsnav.core import safeio
from commsnav.core.errors import DataError


def read_json(path: Path, missing: str = "file not found", kind: str = "run.json") -> Any:
    """Parse a JSON file (a regular file of at most ``safeio.LIMITS[kind]`` bytes).

    ``NaN`` and ``Infinity`` (which Python's json writes and reads, but JSON has not) are
    refused, and so is nesting deeper than Python's recursion limit.

    Args:
        path: the file.
        missing: the message when it does not exist.
        kind: which size limit applies (``plan`` or ``run.json``).

    Raises:
        DataError: the file is missing, not a regular file, too large, unreadable or not
            JSON (with the line of the error).
    """
    text = safeio.read_text(path, safeio.LIMITS[kind], missing)
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise DataError(path, exc.lineno, f"not valid JSON: {exc.msg} (column {exc.colno})") from None
    except ValueError as exc:
        raise DataError(path, 0, f"not valid JSON: {exc}") from None
    except RecursionError:
        raise DataError(path, 0, "not valid JSON here: nested too deeply") from None
    return data


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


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
