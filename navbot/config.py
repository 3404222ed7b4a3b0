"""One typed config layer: dataclasses read from TOML tables by their type hints.

A config is a dataclass (frozen where it is a value) whose fields carry their bounds in
metadata, written with ``setting``::

    @dataclass(frozen=True)
    class Eval:
        grid: int = setting(50, lo=2, hi=1000)
        \"\"\"starts per axis of the evaluation grid\"\"\"

``read(cls, table, where)`` checks a plain table (unknown keys, types from the hints,
bounds from the metadata) and builds the instance; ``check(obj)`` checks an instance built
in code (a ``__post_init__`` can call it). Every error is a ``ConfigError`` (a ValueError)
whose message names the field and the expected form; scenario files prefix the file.
``parse_text`` reads one value typed as text (``--grid``, ``--set``) by the same hints.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from typing import Any

__all__ = [
    "ConfigError",
    "setting",
    "read",
    "check",
    "check_value",
    "parse_text",
    "expected",
    "config_from_dict",
]

_MISSING = dataclasses.MISSING


class ConfigError(ValueError):
    """A config value of the wrong type or out of its bounds; names field and form."""

    def __init__(self, field: str, detail: str):
        super().__init__(f"{field}: {detail}" if field else detail)
        self.field, self.detail = field, detail


def setting(
    default: Any = _MISSING,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    choices: tuple | None = None,
    max_items: int | None = None,
    min_items: int | None = None,
    default_factory: Any = _MISSING,
) -> Any:
    """A dataclass field with its bounds: ``lo <= v <= hi`` (``lo < v`` with ``lo_open``),
    one of ``choices``, ``min_items`` to ``max_items`` array items (each within the bounds)."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices}
    meta |= {"max_items": max_items, "min_items": min_items}
    meta = {k: v for k, v in meta.items() if v is not None and v is not False}
    if default_factory is not _MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _show(value: Any) -> str:
    try:
        return json.dumps(value)
    except (TypeError, ValueError):
        return repr(value)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _n(v: float) -> str:
    return str(v) if _is_int(v) else f"{v:g}"


def _bounds_text(meta: dict) -> str:
    lo, hi = meta.get("lo"), meta.get("hi")
    op = ">" if meta.get("lo_open") else ">="
    if lo is not None and hi is not None:
        return f" in {'(' if meta.get('lo_open') else '['}{_n(lo)}, {_n(hi)}]"
    if lo is not None:
        return f" {op} {_n(lo)}"
    if hi is not None:
        return f" <= {_n(hi)}"
    return ""


def expected(hint: Any, meta: dict | None = None) -> str:
    """The expected form of a value of type ``hint`` within ``meta``'s bounds, in words."""
    meta = meta or {}
    if meta.get("choices"):
        return f"one of {list(meta['choices'])}"
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return " or ".join(expected(a, meta) for a in inner)
    if origin is typing.Literal:
        return f"one of {list(args)}"
    if hint is bool:
        return "true or false"
    if hint is int:
        return "an integer" + _bounds_text(meta)
    if hint is float:
        return "a number" + _bounds_text(meta)
    if hint is str:
        return "a string"
    if origin in (tuple, list) or hint in (tuple, list):
        inner = args[0] if args and args[0] is not Ellipsis else Any
        lo_n, hi_n = meta.get("min_items"), meta.get("max_items")
        n = f"{lo_n or 0} to {hi_n} " if hi_n else f"at least {lo_n} " if lo_n else ""
        what = expected(inner, {k: v for k, v in meta.items() if not k.endswith("_items")})
        return f"an array of {n}items, each {what}"
    if origin is dict or hint is dict:
        return "a table"
    if dataclasses.is_dataclass(hint):
        return "a table"
    return "a value"


def _type_ok(hint: Any, v: Any) -> bool:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any or hint is None:
        return True
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(a, v) for a in args)
    if hint is type(None):
        return v is None
    if origin is typing.Literal:
        return v in args
    if hint is bool:
        return isinstance(v, bool)
    if hint is int:
        return _is_int(v)
    if hint is float:
        return _is_num(v) and math.isfinite(v)
    if hint is str:
        return isinstance(v, str)
    if origin in (tuple, list) or hint in (tuple, list):
        inner = args[0] if args and args[0] is not Ellipsis else Any
        return isinstance(v, list | tuple) and all(_type_ok(inner, x) for x in v)
    if origin is dict or hint is dict:
        return isinstance(v, dict)
    if dataclasses.is_dataclass(hint):
        return isinstance(v, dict | hint)
    return True


def _in_bounds(v: Any, meta: dict) -> bool:
    if meta.get("choices") and v not in meta["choices"]:
        return False
    if isinstance(v, list | tuple):
        if meta.get("max_items") is not None and len(v) > meta["max_items"]:
            return False
        if meta.get("min_items") is not None and len(v) < meta["min_items"]:
            return False
        return all(
            _in_bounds(x, {k: m for k, m in meta.items() if not k.endswith("_items")}) for x in v
        )
    if not _is_num(v):
        return True
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (v <= lo if meta.get("lo_open") else v < lo):
        return False
    return hi is None or v <= hi


def check_value(hint: Any, meta: dict, v: Any, where: str) -> None:
    """Raise ``ConfigError`` unless ``v`` has type ``hint`` and lies within ``meta``."""
    if not _type_ok(hint, v) or (v is not None and not _in_bounds(v, meta)):
        raise ConfigError(where, f"expected {expected(hint, meta)}, got {_show(v)}")


def _fields(cls: type) -> dict[str, tuple[dataclasses.Field, Any]]:
    hints = typing.get_type_hints(cls)
    return {f.name: (f, hints.get(f.name, Any)) for f in dataclasses.fields(cls) if f.init}


def read(cls: type, table: Any, where: str) -> Any:
    """Build dataclass ``cls`` from the plain ``table``, checking keys, types and bounds
    first (nested dataclass fields are read from nested tables); ``where`` is the dotted
    name of the table in messages. The class's own ``__post_init__`` checks run last."""
    if not isinstance(table, dict):
        raise ConfigError(where, f"expected a table, got {_show(table)}")
    fields = _fields(cls)
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(
            _j(where, unknown[0]), f"expected one of the keys {sorted(fields)} (unknown key)"
        )
    kwargs = {}
    for name, value in table.items():
        f, hint = fields[name]
        if dataclasses.is_dataclass(hint) and isinstance(value, dict):
            kwargs[name] = read(hint, value, _j(where, name))
            continue
        check_value(hint, dict(f.metadata), value, _j(where, name))
        kwargs[name] = _plain(hint, value)
    for name, (f, _) in fields.items():
        if name not in kwargs and f.default is _MISSING and f.default_factory is _MISSING:
            raise ConfigError(_j(where, name), f"expected {expected(fields[name][1])} (missing)")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(where, str(exc)) from None


def _plain(hint: Any, value: Any) -> Any:
    """Integers where a float is declared become floats; arrays of a tuple field, tuples."""
    if value is None:
        return None
    inner = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and len(inner) == 1:
        hint = inner[0]
    if hint is float:
        return float(value)
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        return tuple(_plain(args[0], v) for v in value) if args else tuple(value)
    return value


def check(obj: Any, where: str = "") -> None:
    """Check every field of a dataclass instance against its type hint and bounds."""
    for name, (f, hint) in _fields(type(obj)).items():
        v = getattr(obj, name)
        if dataclasses.is_dataclass(hint) and dataclasses.is_dataclass(v):
            check(v, _j(where, name))
        else:
            check_value(hint, dict(f.metadata), v, _j(where, name) if where else name)


def parse_text(hint: Any, text: str, where: str) -> Any:
    """One value of type ``hint`` from text (bool, int, float, str, optional of one)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if type(None) in args and text.lower() in ("none", "null"):
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return parse_text(inner[0], text, where)
    elif hint is bool:
        if text.lower() in ("true", "false"):
            return text.lower() == "true"
        raise ConfigError(f"{where}={text!r}", "expected true or false")
    elif hint is int:
        try:
            return int(text)
        except ValueError:
            raise ConfigError(f"{where}={text!r}", "expected an integer") from None
    elif hint is float:
        try:
            v = float(text)
        except ValueError:
            raise ConfigError(f"{where}={text!r}", "expected a number") from None
        if not math.isfinite(v):
            raise ConfigError(f"{where}={text!r}", "expected a finite number")
        return v
    elif hint is str:
        quoted = len(text) >= 2 and text[0] == text[-1] and text[0] in "'\""
        return text[1:-1] if quoted else text
    raise ConfigError(where, f"has a type ({hint}) that cannot be given as text")


def _j(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def config_from_dict(cls, d: dict | None, where: str = "config"):
    """Build dataclass ``cls`` from ``d``, naming unknown keys and bad values."""
    d = dict(d or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; expected some of {sorted(fields)}")
    try:
        return cls(**d)
    except TypeError as exc:
        raise ValueError(f"{where}: {exc}") from exc
