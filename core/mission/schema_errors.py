"""Turn pydantic validation errors into a key path and a sentence a user can act on."""

from __future__ import annotations

import difflib
import types
import typing
from collections.abc import Iterable
from typing import Any

from pydantic import BaseModel, ValidationError

from commsnav.core.mission.spec import NAME_PATTERN, ROBOT_ID_PATTERN

MAX_LISTED = 4
# what a pattern of the schemas means, in words
PATTERNS = {
    ROBOT_ID_PATTERN: "a robot id: a letter or digit, then letters, digits, '_' or '-' (at most 32)",
    NAME_PATTERN: "one line of text (no control characters such as newlines or tabs)",
    r"^[^\x00-\x1f\x7f]+$": "one line of text (no control characters such as newlines or tabs)",
}


def suggest(word: str, choices: Iterable[str]) -> str:
    """A ``"; did you mean 'x'?"`` hint, or an empty string."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


def _members(tp: Any) -> list[Any]:
    """Flatten Annotated / Optional / Union / list into the types they can hold."""
    origin = typing.get_origin(tp)
    if origin is typing.Annotated:
        return _members(typing.get_args(tp)[0])
    if origin in (typing.Union, types.UnionType):
        return [m for arg in typing.get_args(tp) for m in _members(arg)]
    return [tp]


def _models(tp: Any) -> list[type[BaseModel]]:
    return [m for m in _members(tp) if isinstance(m, type) and issubclass(m, BaseModel)]


def _walk(model: type[BaseModel], loc: tuple[Any, ...]) -> tuple[str, list[type[BaseModel]]]:
    """The readable key path of a pydantic loc, and the models at its parent."""
    parts: list[str] = []
    current: list[Any] = [model]
    parents: list[type[BaseModel]] = [model]
    for item in loc:
        models = [m for c in current for m in _models(c)]
        if isinstance(item, int):
            parts.append(f"[{item}]")
            inner: list[Any] = []
            for c in current:
                for m in _members(c):
                    args = typing.get_args(m)
                    if typing.get_origin(m) in (list, tuple) and args:
                        inner.extend(args if typing.get_origin(m) is tuple else [args[0]])
            current = inner or current
            continue
        owners = [m for m in models if item in m.model_fields]
        if owners:
            parents = models
            parts.append(("." if parts else "") + str(item))
            current = [owners[0].model_fields[item].annotation]
        elif models and any(item == m.__name__ for m in models):
            current = [m for m in models if m.__name__ == item]
        elif any(typing.get_origin(m) is dict for c in current for m in _members(c)):
            parts.append(f".{item}")
            current = [
                typing.get_args(m)[1] for c in current for m in _members(c) if typing.get_origin(m) is dict
            ]
        elif models:
            # an unknown key: its parents are the models here
            parents = models
            parts.append(("." if parts else "") + str(item))
        # else: a union branch tag such as 'tuple[float, float]' or 'motor_stall': skip it
    return "".join(parts), parents


def _shown(given: Any) -> str:
    shown = repr(given)
    return shown[:57] + "..." if len(shown) > 60 else shown


def _sentence(err: Any, parents: list[type[BaseModel]], key: str) -> str:
    kind = err["type"]
    given = err.get("input")
    if kind == "extra_forbidden":
        name = key.rsplit(".", 1)[-1]
        allowed = sorted({f for m in parents for f in m.model_fields})
        return f"unknown key '{name}'{suggest(name, allowed)} (allowed: {', '.join(allowed)})"
    if kind == "union_tag_invalid":
        ctx = err.get("ctx", {})
        tag = str(ctx.get("tag", ""))
        tags = [t.strip(" '") for t in str(ctx.get("expected_tags", "")).split(",")]
        field = str(ctx.get("discriminator", "type")).strip("'")
        return f"unknown {field} '{tag}'{suggest(tag, tags)} (expected one of: {', '.join(tags)})"
    if kind == "missing":
        return "required key is missing"
    if kind == "string_pattern_mismatch":
        pattern = str(err.get("ctx", {}).get("pattern", ""))
        wanted = PATTERNS.get(pattern, f"text matching {pattern}")
        return f"expected {wanted}, got {_shown(given)}"
    msg = str(err["msg"]).replace("Input should be", "expected").replace("Value error, ", "")
    if given is not None and not isinstance(given, dict | list):
        return f"{msg}, got {_shown(given)}"
    if isinstance(given, dict | list) and kind not in ("value_error", "assertion_error"):
        return f"{msg}, got a {'mapping' if isinstance(given, dict) else 'list'}"
    return msg


def describe_validation_error(exc: ValidationError, model: type[BaseModel]) -> tuple[str, str]:
    """The key path of the first problem and a description of all of them.

    Errors that pydantic reports once per branch of a union (e.g. ``[x, y]`` or a name) are
    merged into one line per key path.
    """
    merged: dict[str, list[str]] = {}
    # An unknown key usually explains a "missing" one (a typo): report it first.
    errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
    for err in errors:
        key, parents = _walk(model, tuple(err["loc"]))
        if err["type"] == "union_tag_invalid":
            key += ".type"
        text = _sentence(err, parents, key)
        if text not in merged.setdefault(key, []):
            merged[key].append(text)
    items = list(merged.items())
    first_key, first_texts = items[0]
    detail = " or ".join(first_texts) if len(first_texts) <= 2 else first_texts[0]
    rest = [f"{k or '(top)'}: {t[0]}" for k, t in items[1:MAX_LISTED]]
    if rest:
        detail += "\n  also " + "\n  also ".join(rest)
    if len(items) > MAX_LISTED:
        detail += f"\n  ... and {len(items) - MAX_LISTED} more"
    return first_key, detail
