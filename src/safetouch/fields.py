"""Typed reading of the fields of a parsed TOML file a user wrote, with errors that name
the file, the field and the problem.

One reader serves every TOML input of the package (robot descriptions, scenarios,
sweep families): :class:`FieldReader` raises the file's own
:class:`~safetouch.errors.FileFieldError` subclass, so a message reads
``cora.toml: joints[2].axis: not a unit vector (norm 1.2)``.

Every accessor takes the table ``d``, the ``key`` in it and ``where``, the path of ``d``
in the file (``""`` at the top), and names the field ``where.key`` when it fails.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt

from safetouch.errors import FileFieldError

#: Tolerance on |v| of a field that must be a unit vector.
UNIT_TOLERANCE = 1e-9

#: The largest magnitude of a coordinate of a point or direction field (m): a robot's
#: world is metres across; beyond this, distances computed from it overflow.
COORDINATE_LIMIT = 1e3


def kind_of(v: Any) -> str:
    """A TOML value's kind in words (``"a string"``, ``"a table"`` …), for messages."""
    names = {bool: "a boolean", int: "an integer", float: "a float", str: "a string"}
    names |= {list: "a list", dict: "a table"}
    return names.get(type(v), f"a {type(v).__name__}")


def did_you_mean(word: str, allowed: Iterable[str]) -> str:
    """``", did you mean 'x'?"`` for the allowed word closest to ``word``, else ``""``."""
    close = difflib.get_close_matches(word, sorted(allowed), n=1, cutoff=0.6)
    return f", did you mean {close[0]!r}?" if close else ""


def field_path(where: str, key: str) -> str:
    """The dotted path of ``key`` inside the table at ``where``."""
    return f"{where}.{key}" if where else key


def is_number(v: Any) -> bool:
    """Whether a TOML value is an integer or a float (a boolean is not)."""
    return isinstance(v, int | float) and not isinstance(v, bool)


class FieldReader:
    """Typed access to the fields of one file; every failure names the field.

    Args:
        source: the file's name, first in every message.
        error: the :class:`~safetouch.errors.FileFieldError` subclass to raise.
    """

    def __init__(self, source: str, error: type[FileFieldError]) -> None:
        self.source = source
        self.error = error

    def fail(self, field: str, problem: str) -> FileFieldError:
        """The error (to raise) for ``problem`` in ``field`` of this file."""
        return self.error(self.source, field, problem)

    def keys(self, d: dict[str, Any], allowed: Any, where: str, what: str = "field") -> None:
        """Fail on the first key of ``d`` that is not ``allowed`` (with a suggestion)."""
        for key in d:
            if key not in allowed:
                raise self.fail(
                    field_path(where, key),
                    f"unknown {what}{did_you_mean(key, allowed)} (allowed: {', '.join(allowed)})",
                )

    def get(self, d: dict[str, Any], key: str, where: str, expected: str = "a value") -> Any:
        """The raw value of a required field."""
        if key not in d:
            raise self.fail(field_path(where, key), f"missing: expected {expected}")
        return d[key]

    def table(
        self, d: dict[str, Any], key: str, where: str, hint: str = "", required: bool = False
    ) -> dict[str, Any]:
        """A sub-table (``{}`` when absent, unless ``required``)."""
        what = f"a table {hint}".rstrip()
        v = self.get(d, key, where, what) if required else d.get(key, {})
        if not isinstance(v, dict):
            raise self.fail(field_path(where, key), f"expected {what}, got {v!r} ({kind_of(v)})")
        return v

    def string(self, d: dict[str, Any], key: str, where: str, default: str | None = None) -> str:
        """A string; required and non-empty unless a ``default`` is given."""
        if key not in d:
            if default is None:
                raise self.fail(field_path(where, key), "missing: expected a non-empty string")
            return default
        v = d[key]
        if not isinstance(v, str):
            raise self.fail(field_path(where, key), f"expected a string, got {v!r} ({kind_of(v)})")
        if not v.strip() and default is None:
            raise self.fail(field_path(where, key), "expected a non-empty string")
        return v

    def boolean(self, d: dict[str, Any], key: str, where: str, default: bool) -> bool:
        """A boolean (``default`` when absent)."""
        v = d.get(key, default)
        if not isinstance(v, bool):
            raise self.fail(
                field_path(where, key), f"expected true or false, got {v!r} ({kind_of(v)})"
            )
        return v

    def number(
        self,
        d: dict[str, Any],
        key: str,
        where: str,
        default: float | None = None,
        lo: float = -math.inf,
        hi: float = math.inf,
        unit: str = "",
        positive: bool = False,
    ) -> float:
        """A finite number in [lo, hi] (in (0, hi] with ``positive``); ``unit`` for messages;
        required unless a ``default`` is given."""
        f = field_path(where, key)
        unit_note = f" ({unit})" if unit else ""
        if key not in d:
            if default is None:
                raise self.fail(f, f"missing: expected a number{unit_note}")
            return default
        v = d[key]
        if not is_number(v):
            raise self.fail(f, f"expected a number{unit_note}, got {v!r} ({kind_of(v)})")
        if not math.isfinite(v):
            raise self.fail(f, f"expected a finite number, got {v!r}")
        if positive and v <= 0:
            raise self.fail(f, f"{v} is outside (0, {hi:g}] {unit}: must be positive".rstrip())
        if not lo <= v <= hi:
            raise self.fail(f, f"{v} is outside [{lo:g}, {hi:g}] {unit}".rstrip())
        return float(v)

    def integer(self, d: dict[str, Any], key: str, where: str, minimum: int = 1) -> int:
        """A required integer ≥ ``minimum``."""
        f = field_path(where, key)
        v = self.get(d, key, where, "an integer")
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(f, f"expected an integer, got {v!r} ({kind_of(v)})")
        if v < minimum:
            raise self.fail(f, f"must be >= {minimum}, got {v}")
        return v

    def numbers(
        self, d: dict[str, Any], key: str, where: str, n: int | None = 3, what: str = "x, y, z in m"
    ) -> tuple[float, ...]:
        """A required list of finite numbers: ``n`` of them, or (None) at least one."""
        f = field_path(where, key)
        v = d.get(key)
        count = f"{n} " if n else ""
        if not isinstance(v, list):
            got = "nothing" if key not in d else f"{v!r} ({kind_of(v)})"
            raise self.fail(f, f"expected a list of {count}numbers ({what}), got {got}")
        if (n is not None and len(v) != n) or not v:
            want = f"{n} numbers" if n else "at least one number"
            raise self.fail(f, f"expected {want} ({what}), got {len(v)}: {v!r}")
        for i, x in enumerate(v):
            if not is_number(x):
                raise self.fail(f"{f}[{i}]", f"expected a number, got {x!r} ({kind_of(x)})")
            if not math.isfinite(x):
                raise self.fail(f"{f}[{i}]", f"expected a finite number, got {x!r}")
        return tuple(float(x) for x in v)

    def point(
        self, d: dict[str, Any], key: str, where: str, what: str = "x, y, z in m"
    ) -> tuple[float, float, float]:
        """Three finite numbers (a point or a direction), each within
        ±:data:`COORDINATE_LIMIT`."""
        x, y, z = self.numbers(d, key, where, 3, what)
        for i, c in enumerate((x, y, z)):
            if abs(c) > COORDINATE_LIMIT:
                raise self.fail(
                    f"{field_path(where, key)}[{i}]",
                    f"{c:g} is outside ±{COORDINATE_LIMIT:g} ({what})",
                )
        return x, y, z

    def vector(
        self, d: dict[str, Any], key: str, where: str, what: str = "x, y, z in m"
    ) -> npt.NDArray[np.float64]:
        """Three finite numbers as a (3,) float array."""
        return np.array(self.numbers(d, key, where, 3, what), dtype=np.float64)

    def unit(self, d: dict[str, Any], key: str, where: str) -> npt.NDArray[np.float64]:
        """A (3,) unit vector (|v| within :data:`UNIT_TOLERANCE` of 1)."""
        v = self.vector(d, key, where, "x, y, z of a unit vector")
        norm = float(np.linalg.norm(v))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise self.fail(field_path(where, key), f"not a unit vector (norm {norm:.6g})")
        return v

    def names(self, d: dict[str, Any], key: str, where: str, what: str = "names") -> list[str]:
        """A required list of strings."""
        v = self.get(d, key, where, f"a list of {what}")
        if not isinstance(v, list) or any(not isinstance(x, str) for x in v):
            raise self.fail(
                field_path(where, key), f"expected a list of {what}, got {v!r} ({kind_of(v)})"
            )
        return list(v)
