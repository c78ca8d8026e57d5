"""Validate a TOML table against a frozen dataclass schema.

Field metadata understood: ``min`` / ``max`` (bounds), ``strict`` (exclusive min), ``unit`` and
``doc`` (for messages and docs), and :data:`LATER` (see :func:`later`). Types: bool, int,
float, str, Literal, ``X | None``, dict and tuple/list of those.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, Literal, Union, get_args, get_origin

from climbopt.errors import SpecError

_WORDS = {int: ("an integer", "integers"), float: ("a number", "numbers"),
          str: ("a string", "strings"), bool: ("true or false", "booleans"),
          dict: ("a table", "tables")}


def _describe(tp) -> str:
    """``tp`` in the words of a TOML user (TOML has lists, no tuples)."""
    if tp in _WORDS:
        return _WORDS[tp][0]
    if get_origin(tp) in (tuple, list):
        args = [a for a in get_args(tp) if a is not Ellipsis]
        if len(set(args)) == 1 and args[0] in _WORDS:
            return f"a list of {_WORDS[args[0]][1]}"
        return "a list"
    if get_origin(tp) is Literal:
        return " or ".join(repr(a) for a in get_args(tp))
    if get_origin(tp) is dict:
        vt = (get_args(tp) or (str, Any))[1]
        return f"a table of {_WORDS[vt][1]}" if vt in _WORDS else "a table"
    if get_origin(tp) in (Union, types.UnionType):
        return " or ".join(_describe(a) for a in get_args(tp))
    if tp is type(None):
        return "none"
    return getattr(tp, "__name__", str(tp))


def check_value(value: Any, tp, field: str, meta: typing.Mapping | None = None) -> Any:
    """Return ``value`` converted to ``tp`` or raise a SpecError naming ``field``."""
    meta = meta or {}
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise SpecError(field, f"must be one of {', '.join(repr(a) for a in allowed)}; "
                            f"got {value!r}")
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        others = [a for a in args if a is not type(None)]
        if (len(others) == 1 and isinstance(value, (dict, list, tuple))
                and get_origin(others[0]) in (dict, tuple, list)):
            # a table or list for ``X | None``: X's own message, naming the entry at fault
            return check_value(value, others[0], field, meta)
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return check_value(value, a, field, meta)
            except SpecError as e:
                errors.append(e)
        if len(errors) == 1 and errors[0].field != field:  # one kind, one bad element: say it
            raise errors[0]
        raise SpecError(field, f"must be {_describe(tp)}; got {value!r}")
    if origin in (dict, typing.Mapping) or tp is dict:
        if not isinstance(value, dict):
            raise SpecError(field, f"must be a table; got {value!r}")
        kt, vt = (get_args(tp) or (str, Any))
        return {str(k): check_value(v, vt, f"{field}.{k}", meta) for k, v in value.items()}
    if origin in (tuple, list) or tp in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise SpecError(field, f"must be a list; got {value!r}")
        args = get_args(tp)
        et = args[0] if args else Any
        return tuple(check_value(v, et, f"{field}[{i}]", meta) for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise SpecError(field, f"must be true or false; got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SpecError(field, f"must be a string; got {value!r}")
        return value
    if tp in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SpecError(field, f"must be {'an integer' if tp is int else 'a number'}"
                            f"{' (' + meta['unit'] + ')' if meta.get('unit', '1') != '1' else ''}"
                            f"; got {value!r}")
        if tp is int and not float(value).is_integer():
            raise SpecError(field, f"must be an integer; got {value!r}")
        if not math.isfinite(value):
            raise SpecError(field, f"must be finite; got {value!r}")
        value = tp(value)
        lo, hi = meta.get("min"), meta.get("max")
        unit = f" {meta['unit']}" if meta.get("unit", "1") != "1" else ""  # "1": no unit
        if lo is not None:
            if meta.get("strict", False) and not value > lo:
                raise SpecError(field, f"must be > {lo:g}{unit}; got {value!r}")
            if not meta.get("strict", False) and not value >= lo:
                raise SpecError(field, f"must be >= {lo:g}{unit}; got {value!r}")
        if hi is not None and not value <= hi:
            raise SpecError(field, f"must be <= {hi:g}{unit}; got {value!r}")
        return value
    raise TypeError(f"unsupported option type {tp!r} for {field}")


def build(cls: type, table: typing.Mapping[str, Any], field: str) -> Any:
    """Instantiate dataclass ``cls`` from ``table``; unknown keys list the allowed ones."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in table.items():
        if key not in fields:
            allowed = ", ".join(sorted(fields)) or "(none)"
            raise SpecError(f"{field}.{key}", f"unknown key; allowed here: {allowed}")
        kwargs[key] = check_value(value, hints[key], f"{field}.{key}", fields[key].metadata)
    try:
        return cls(**kwargs)
    except SpecError:
        raise  # already names its field (e.g. backend.blasfeo from __post_init__)
    except (TypeError, ValueError) as exc:
        raise SpecError(field, str(exc)) from None


def num(default: float, unit: str, doc: str = "", min: float | None = None,
        strict: bool = False, max: float | None = None):
    """A numeric dataclass field with documented unit and bounds."""
    meta = {"unit": unit, "doc": doc, "strict": strict}
    if min is not None:
        meta["min"] = min
    if max is not None:
        meta["max"] = max
    return dataclasses.field(default=default, metadata=meta)


#: field metadata: an option added after runs were recorded, left out of ``Spec.hash`` while
#: it holds its default, so that those runs keep their resume keys
LATER = "later"


def later(default: Any) -> Any:
    """A plugin option added after runs were recorded (:data:`LATER`), with its default."""
    return dataclasses.field(default=default, metadata={LATER: True})


def later_at_default(obj: Any) -> list[str]:
    """The fields of the dataclass ``obj`` marked :data:`LATER` that hold their default."""
    if not dataclasses.is_dataclass(obj):
        return []
    return [f.name for f in dataclasses.fields(obj)
            if f.metadata.get(LATER) and getattr(obj, f.name) == f.default]


def as_dict(obj: Any) -> Any:
    """Plain data (dict/list/scalars) of a dataclass tree, for JSON and MLflow."""
    if dataclasses.is_dataclass(obj):
        return {f.name: as_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: as_dict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [as_dict(v) for v in obj]
    return obj
