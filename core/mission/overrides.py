"""Overrides: set values in a mission's data by key path, before the schema sees it.

A key path names one value of a mission file, as the error messages do: ``flows[0].a_min``,
or with the index as a dotted part, ``flows.0.a_min``; ``channel.l0_dbm``, ``planner.margin``.
Overrides are applied to the parsed YAML (plain dicts and lists) before validation, so a bad
value is reported by the schema with its key path like any mistake in the file. A missing
mapping on the way is created (``planner.margin`` in a mission without a ``planner``
section); a list index must exist.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Iterable, Mapping
from typing import Any

from commsnav.core.mission.schema_errors import suggest

Part = str | int
KeyPath = tuple[Part, ...]

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_PART = re.compile(rf"(?:^|\.)({_NAME}|[0-9]+)|\[([0-9]+)\]")
KEY_PATH_PATTERN = rf"^{_NAME}(?:\.(?:{_NAME}|[0-9]+)|\[[0-9]+\])*$"
_WHOLE = re.compile(KEY_PATH_PATTERN)


class OverrideError(ValueError):
    """An override cannot be applied: its key path, and why.

    Attributes:
        key_path: the key path as the mission's errors write it (``flows[3]``).
        detail: what is wrong.
    """

    def __init__(self, key_path: str, detail: str) -> None:
        self.key_path = key_path
        self.detail = detail
        super().__init__(f"{key_path}: {detail}")


def parse_key_path(text: str) -> KeyPath:
    """The parts of a key path: ``"flows.0.a_min"`` and ``"flows[0].a_min"`` give ``("flows", 0, "a_min")``.

    Raises:
        OverrideError: the text is not a key path.
    """
    if not _WHOLE.match(text):
        raise OverrideError(text, "not a key path (expected names and list indices, e.g. flows.0.a_min)")
    parts: list[Part] = []
    for match in _PART.finditer(text):
        word = match.group(1) if match.group(1) is not None else match.group(2)
        parts.append(int(word) if word.isdigit() else word)
    return tuple(parts)


def format_key_path(parts: KeyPath) -> str:
    """A key path in the style of the mission's error messages: ``flows[0].a_min``."""
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of ``data`` with every override set; ``data`` is not changed.

    Args:
        data: a mission file's parsed YAML.
        overrides: key path -> value.

    Raises:
        OverrideError: a key path is malformed, indexes past a list's end, or goes through
            a value that is not a mapping or a list.
    """
    out: dict[str, Any] = copy.deepcopy(dict(data))
    for text, value in overrides.items():
        parts = parse_key_path(text)
        node: Any = out
        for depth, part in enumerate(parts[:-1]):
            node = _child(node, part, parts[: depth + 1], parts[depth + 1])
        _set(node, parts[-1], parts, copy.deepcopy(value))
    return out


def _child(node: Any, part: Part, where: KeyPath, next_part: Part) -> Any:
    """The container at ``node[part]``, creating a mapping when a name leads on."""
    if isinstance(part, int):
        _check_index(node, part, where)
        child = node[part]
    else:
        _check_mapping(node, where)
        if part not in node:
            if isinstance(next_part, int):
                hint = suggest(part, [str(k) for k in node])
                raise OverrideError(format_key_path(where), f"no list '{part}' in the mission to index{hint}")
            node[part] = {}
        child = node[part]
    if not isinstance(child, dict | list):
        raise OverrideError(
            format_key_path(where), f"is {type(child).__name__} {child!r}, not a mapping or list to go into"
        )
    return child


def _set(node: Any, part: Part, where: KeyPath, value: Any) -> None:
    if isinstance(part, int):
        _check_index(node, part, where)
    else:
        _check_mapping(node, where)
    node[part] = value


def _check_index(node: Any, index: int, where: KeyPath) -> None:
    if not isinstance(node, list):
        raise OverrideError(format_key_path(where), "is a mapping, not a list: use a name, not an index")
    if index >= len(node):
        count = f"{len(node)} item" + ("" if len(node) == 1 else "s")
        raise OverrideError(format_key_path(where), f"no such item: the list has {count}")


def _check_mapping(node: Any, where: KeyPath) -> None:
    if not isinstance(node, dict):
        raise OverrideError(format_key_path(where), "is a list, not a mapping: use an index, not a name")


def overrides_at(key_path: str, keys: Iterable[str]) -> list[str]:
    """The overrides (of ``keys``) whose values an error at ``key_path`` is about.

    An error is about an override when it is at the overridden value, inside it (the value is
    a mapping or list) or at a mapping that holds it (a check across fields, e.g. l < u).
    """
    found = []
    for key in keys:
        try:
            where = format_key_path(parse_key_path(key))
        except OverrideError:
            continue
        inside = key_path.startswith((where + ".", where + "["))
        holds = bool(key_path) and where.startswith((key_path + ".", key_path + "["))
        if key_path == where or inside or holds:
            found.append(key)
    return found
