"""The base of every file schema: numbers are numbers, never YAML booleans.

pydantic's lax mode takes ``true`` for ``1`` and ``false`` for ``0`` in an ``int`` or
``float`` field (Python's ``bool`` is an ``int``). A mission, map or sweep file that writes
``radius: true`` means something else, so :class:`NumbersModel` refuses a boolean wherever
the field's type holds only numbers (a number, a tuple or list of numbers, a mapping to
numbers, optionally ``None``); a field that also takes ``bool`` keeps taking it.
"""

from __future__ import annotations

import types
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, model_validator

_NUMBERS = (int, float)


def _number_type(annotation: Any) -> bool:
    """The annotation accepts numbers only (``int``/``float``, ``Annotated`` of one, ``| None``)."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _number_type(get_args(annotation)[0])
    if origin is Union or origin is types.UnionType:
        members = [a for a in get_args(annotation) if a is not type(None)]
        return bool(members) and all(_number_type(a) for a in members)
    return annotation in _NUMBERS


def boolean_where_number(annotation: Any, value: Any) -> bool:
    """``value`` holds a boolean at a place where ``annotation`` wants a number only."""
    if isinstance(value, bool):
        return _number_type(annotation)
    origin = get_origin(annotation)
    args = get_args(annotation)
    if origin is Annotated:
        return boolean_where_number(args[0], value)
    if origin is Union or origin is types.UnionType:
        members = [a for a in args if a is not type(None)]
        return len(members) == 1 and boolean_where_number(members[0], value)
    if origin in (tuple, list) and isinstance(value, list | tuple):
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            return any(boolean_where_number(a, v) for a, v in zip(args, value, strict=False))
        return bool(args) and any(boolean_where_number(args[0], v) for v in value)
    if origin is dict and isinstance(value, dict) and len(args) == 2:
        return any(boolean_where_number(args[1], v) for v in value.values())
    return False


class NumbersModel(BaseModel):
    """A model whose numeric fields refuse booleans (``true`` is not 1)."""

    @model_validator(mode="before")
    @classmethod
    def _no_boolean_numbers(cls, data: Any) -> Any:
        """Refuse a boolean in a field (or an element of one) that takes numbers only."""
        if isinstance(data, dict):
            for name, field in cls.model_fields.items():
                if name in data and boolean_where_number(field.annotation, data[name]):
                    raise ValueError(f"{name}: expected a number, got a boolean (true/false)")
        return data
