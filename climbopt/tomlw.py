"""A small TOML writer for what ``climbopt validate`` prints (plain data: tables, lists,
strings, numbers, booleans; None is left out with a comment, as TOML has no null)."""

from __future__ import annotations

import json
import math
from typing import Any


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()
                                if x is not None) + " }"
    return json.dumps(str(v))


def _key(k: str) -> str:
    k = str(k)
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def dumps(data: dict[str, Any], comments: dict[str, str] | None = None,
          notes: dict[str, str] | None = None) -> str:
    """``data`` as TOML: top-level dicts become tables (nested dicts sub-tables); a list of
    dicts becomes an array of tables. ``comments`` maps a dotted table name to a comment line
    printed above it; ``notes`` maps a dotted key to a comment after its value (units). A list
    of dicts inside a table is written as a multi-line array of inline tables."""
    comments, notes = comments or {}, notes or {}
    lines: list[str] = []

    def table(name: str, d: dict[str, Any]) -> None:
        if name in comments:
            lines.append(f"# {comments[name]}")
        lines.append(f"[{name}]")
        subs = []
        for k, v in d.items():
            if v is None:
                lines.append(f"# {_key(k)}: not set")
            elif isinstance(v, dict) and v and all(isinstance(x, dict) for x in v.values()):
                subs.append((k, v))
            elif isinstance(v, dict) and len(v) > 4:
                subs.append((k, v))
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                lines.append(f"{_key(k)} = [")
                lines.extend(f"  {_value(x)}," for x in v)
                lines.append("]")
            else:
                note = notes.get(f"{name}.{k}")
                lines.append(f"{_key(k)} = {_value(v)}" + (f"  # {note}" if note else ""))
        lines.append("")
        for k, v in subs:
            table(f"{name}.{_key(k)}", v)

    for k, v in data.items():
        if isinstance(v, dict):
            table(_key(k), v)
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            if k in comments:
                lines.append(f"# {comments[k]}")
            for x in v:
                lines.append(f"[[{_key(k)}]]")
                lines += [f"{_key(a)} = {_value(b)}" for a, b in x.items() if b is not None]
                lines.append("")
        elif v is not None:
            lines.insert(0, f"{_key(k)} = {_value(v)}")
    return "\n".join(lines).rstrip() + "\n"
