"""A config group's values checked against the field types of its dataclass: dataclasses do not check
types, so ``model.dim=abc`` would otherwise fail deep inside model building, after the data loaded."""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any

from streammotp.cli_errors import ConfigError


def check_types(cls: type, values: Mapping[str, Any], prefix: str, error: type[Exception] = ConfigError) -> None:
    """Raise ``error`` naming the first ``prefix.key=value`` whose value does not fit ``cls``'s field type
    (nested dataclass fields are checked inside); keys that are not fields are the caller's business."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name not in values:
            continue
        value, hint = values[f.name], hints[f.name]
        if dataclasses.is_dataclass(hint) and isinstance(value, Mapping):
            check_types(hint, value, f"{prefix}.{f.name}", error)
        elif not _fits(value, hint):
            raise error(f"{prefix}.{f.name}={value!r}: expected {_describe(hint)} (set {prefix}.{f.name}=<value>)")


def _fits(value: Any, hint: Any) -> bool:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if origin in (typing.Union, types.UnionType):
        return any(_fits(value, a) for a in args)
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if dataclasses.is_dataclass(hint):
        return isinstance(value, (hint, Mapping))
    if (origin or hint) in (tuple, list):
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            return False
        if origin is tuple and args and args[-1] is not Ellipsis:
            return len(value) == len(args) and all(_fits(v, a) for v, a in zip(value, args))
        return not args or all(_fits(v, args[0]) for v in value)
    if (origin or hint) in (dict, Mapping):
        return isinstance(value, Mapping) and (len(args) != 2 or all(_fits(v, args[1]) for v in value.values()))
    if isinstance(hint, type):
        return isinstance(value, hint)
    return True


def _describe(hint: Any) -> str:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in typing.get_args(hint))
    if hint is type(None):
        return "null"
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    if hint in names:
        return names[hint]
    origin = typing.get_origin(hint) or hint
    if origin in (tuple, list):
        return "a list"
    if origin in (dict, Mapping) or dataclasses.is_dataclass(hint):
        return "a mapping"
    return getattr(hint, "__name__", str(hint))
