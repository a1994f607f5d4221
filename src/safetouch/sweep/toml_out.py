"""A small TOML writer for the scenario files of a sweep (``tomllib`` only reads).

It writes what a sampled case holds: strings, booleans, integers, floats (``repr``, so
they read back bit for bit), lists of those, tables and arrays of tables.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

from safetouch.errors import SweepError


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise SweepError(f"TOML value {v!r}: not a finite number")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_scalar(x)}" for k, x in v.items()) + " }"
    raise SweepError(f"TOML value {v!r}: cannot write a {type(v).__name__}")


def _key(k: str) -> str:
    bare = k.replace("_", "").replace("-", "").isalnum() and k.isascii()
    return k if bare else json.dumps(k)


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _body(table: Mapping[str, Any], path: str, out: list[str]) -> None:
    nested = []
    for k, v in table.items():
        if _section(v):
            nested.append((k, v))
        else:
            out.append(f"{_key(k)} = {_scalar(v)}")
    for k, v in nested:
        name = f"{path}.{_key(k)}" if path else _key(k)
        if isinstance(v, Mapping):
            if not v or not all(_section(x) for x in v.values()):
                out.append(f"\n[{name}]")  # a table of only sub-tables needs no header
            _body(v, name, out)
        else:
            for item in v:
                out.append(f"\n[[{name}]]")
                _body(item, name, out)


def _section(v: Any) -> bool:
    """Written as its own ``[table]`` or ``[[array]]``, not as ``key = value``."""
    return (isinstance(v, Mapping) and not _inline(v)) or _is_table_array(v)


def _inline(v: Mapping[str, Any]) -> bool:
    """A table written inline (``{ max = 1.0 }``): one of ``[checks]``' rules."""
    return bool(v) and set(v) <= {"min", "max"}


def dumps(data: Mapping[str, Any], header: str = "") -> str:
    """``data`` as TOML text, after the comment lines of ``header``."""
    out = [f"# {line}".rstrip() for line in header.splitlines()]
    _body(data, "", out)
    return "\n".join(out).strip("\n") + "\n"
