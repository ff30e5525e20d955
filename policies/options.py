"""Typed policy options: each policy declares a dataclass of its options (type, default, one line of doc each);
``parse_options`` turns ``key=value`` strings into it, refusing unknown keys and bad values with the valid ones
listed, and ``describe_options`` prints them (``python -m policies.evaluate --policy NAME --list-opts``).

    @dataclass(frozen=True)
    class MyOptions:
        samples: int = opt(100, "CEM candidates per iteration")
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Literal


def opt(default: Any, doc: str):
    """A dataclass field with a default and its one-line documentation."""
    return dataclasses.field(default=default, metadata=dict(doc=doc))


@dataclasses.dataclass(frozen=True)
class NoOptions:
    """A policy without options."""


class OptionError(ValueError):
    pass


def _type_name(tp) -> str:
    if typing.get_origin(tp) is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in typing.get_args(tp))
    return "None" if tp is type(None) else getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp, key: str):
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if type(None) in args and (value is None or (isinstance(value, str) and value.lower() in ("none", "null", ""))):
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, key)
            except OptionError:
                pass
        raise OptionError(f"option {key}={value!r}: expected {_type_name(tp)}")
    if origin is Literal:
        choices = typing.get_args(tp)
        for c in choices:
            if value == c or str(value) == str(c):
                return c
        raise OptionError(f"option {key}={value!r}: choose one of {', '.join(map(str, choices))}")
    if tp is bool:
        if isinstance(value, bool):
            return value
        s = str(value).strip().lower()
        if s in ("1", "true", "yes", "on"):
            return True
        if s in ("0", "false", "no", "off"):
            return False
        raise OptionError(f"option {key}={value!r}: expected a boolean (1/0, true/false)")
    if tp in (int, float, str):
        try:
            if tp in (int, float) and isinstance(value, bool):
                raise ValueError(value)
            if tp is int and isinstance(value, str) and not value.strip().lstrip("+-").isdigit():
                raise ValueError(value)
            if tp is int and isinstance(value, float) and not value.is_integer():
                raise ValueError(value)
            return tp(value)
        except (TypeError, ValueError):
            raise OptionError(f"option {key}={value!r}: expected {tp.__name__}") from None
    raise OptionError(f"option {key}: unsupported option type {tp!r}")


def parse_options(cls, raw: dict[str, Any], policy: str = "") -> Any:
    """``cls`` (an options dataclass) from ``raw`` (strings as given on the command line, or typed values)."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - set(fields))
    who = f"policy {policy!r}" if policy else cls.__name__
    if unknown:
        valid = ", ".join(fields) if fields else "none"
        raise OptionError(
            f"unknown option(s) {', '.join(unknown)} for {who}; valid options: {valid} "
            f"(--list-opts shows their types and defaults)"
        )
    values = {}
    for k, v in raw.items():
        try:
            values[k] = _convert(v, hints[k], k)
        except OptionError as e:
            raise OptionError(f"{who}: {e}") from None
    return cls(**values)


def describe_options(cls) -> str:
    hints = typing.get_type_hints(cls)
    fields = dataclasses.fields(cls)
    if not fields:
        return "  (no options)\n"
    lines = []
    for f in fields:
        lines.append(f"  {f.name}: {_type_name(hints[f.name])} = {f.default!r}\n      {f.metadata.get('doc', '')}")
    return "\n".join(lines) + "\n"
