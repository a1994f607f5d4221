"""Compiled kernels: the one place for numba's settings, lazy loading and warm-up.

Every hot path in safetouch (kinematics, IK, the skin chain, the control cycle) is a numba
kernel in a ``*_kernels.py`` module. This module holds what they share:

- :func:`kernel` — the decorator with the project's JIT settings (``cache=True`` so a
  compile happens once per checkout, ``nogil=True``, ``error_model="numpy"`` so a division
  by zero gives inf/NaN like numpy instead of raising inside the kernel);
- :func:`kernels` — the lazy loader: ``import safetouch`` must stay light (no numba
  import, no compile), so public modules fetch their kernel module on first use;
- :func:`warm_up_hook` and :func:`warm_up` — a registry of warm-up functions, one per
  kernel module, each calling its kernels once with tiny inputs of the argument types the
  public code passes. Warm-up is explicit: constructors (``TouchDecoder``,
  ``HapticController.reset``, ``Simulator``...) call :func:`warm_up` with the modules
  they need, so a compile or a cache load never lands inside a real-time loop. Each
  warm-up runs at most once per process.

Kernel parameters travel as ``NamedTuple``s of arrays and floats (numba supports them
as arguments), built from the frozen config dataclasses, never as hand-indexed flat
arrays.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable
from types import ModuleType
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

JIT_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}
"""numba ``njit`` options every kernel uses. No kernel asks numba to inline a helper
(``inline="always"``): LLVM inlines small callees into their callers anyway, and numba's own
inlining types the helper again inside every caller — ~5 % of the whole cold compile (every
kernel module in one process: 97–99 s of CPU against 102–105 s, side by side on an idle
2-core machine) for no speed the benchmarks can tell apart (``bench_sim.py``'s loop cost
over MuJoCo alone 17.8× against 18.1×, back to back)."""

_MODULES: dict[str, ModuleType] = {}
_WARM_UPS: dict[str, Callable[[], None]] = {}
_WARMED: set[str] = set()
_LOCK = threading.Lock()


def kernel(fn: F | None = None, **options: Any) -> Any:
    """Compile ``fn`` with the project's JIT settings (``@kernel`` or ``@kernel(...)``).

    ``options`` override or extend :data:`JIT_OPTIONS`. numba is imported here, so only
    kernel modules pay for it.
    """
    from numba import njit

    settings = {**JIT_OPTIONS, **options}
    if fn is None:
        return njit(**settings)
    return njit(**settings)(fn)


def kernels(module: str) -> ModuleType:
    """The kernel module ``module`` (a dotted name), imported on first use and cached."""
    mod = _MODULES.get(module)
    if mod is None:
        mod = importlib.import_module(module)
        _MODULES[module] = mod
    return mod


def entry_point(dispatcher: Any, *example: object) -> Any:
    """The compiled entry point of a kernel for the argument types of ``example`` (the
    kernel is called with them once), or the kernel itself on another numba version.

    numba's per-call type dispatch costs ~10 µs for a ``NamedTuple`` argument (numba 0.6x
    computes its type in Python, field by field), more than many kernels take. A hot
    path whose arguments always have exactly the example's types (C-ordered float64
    arrays of the same dimensions, Python floats, ints and bools — the caller's boundary
    guarantees it) calls the entry point directly. Never hand it other types: there is
    no check.
    """
    from numba import typeof

    dispatcher(*example)
    try:
        return dispatcher.overloads[tuple(typeof(a) for a in example)].entry_point
    except (AttributeError, KeyError):  # pragma: no cover - another numba version
        return dispatcher


def has_code_for(dispatcher: Any, *args: object) -> bool:
    """Whether ``dispatcher`` (a kernel) already has compiled code in this process for the
    types of ``args``: calling it with them then neither compiles nor loads from the
    cache (a new signature costs a compile, or ~10–20 ms of cache loading — never inside
    a real-time loop). False on another numba version."""
    from numba import typeof

    try:
        return tuple(typeof(a) for a in args) in dispatcher.overloads
    except (AttributeError, ValueError):  # pragma: no cover - another numba version
        return False


def warm_up_hook(fn: Callable[[], None]) -> Callable[[], None]:
    """Register ``fn`` as the warm-up of the kernel module that defines it.

    ``fn`` calls that module's kernels once with tiny inputs of the argument types the
    public wrappers pass (C-ordered float64, read-only buffers where the decoder passes
    them...). It is not run at import; :func:`warm_up` runs it.
    """
    _WARM_UPS[fn.__module__] = fn
    return fn


def warm_up(*modules: str) -> None:
    """Compile (or load from the on-disk cache) the kernels of ``modules``, once each.

    Call this from constructors or ``reset`` — never inside a loop. A name is the dotted
    module path of a kernel module, e.g. ``"safetouch.skin.touch_kernels"``.
    """
    for name in modules:
        if name in _WARMED:
            continue
        with _LOCK:
            if name in _WARMED:
                continue
            kernels(name)  # importing the module registers its hook
            hook = _WARM_UPS.get(name)
            if hook is None:
                raise LookupError(f"kernel module {name} registers no warm-up hook")
            hook()
            _WARMED.add(name)


def kernel_modules() -> tuple[str, ...]:
    """The dotted names of every kernel module in the package (``safetouch.*.*_kernels``)."""
    from pathlib import Path

    root = Path(__file__).resolve().parent
    return tuple(
        sorted(
            "safetouch." + ".".join(p.relative_to(root).with_suffix("").parts)
            for p in root.rglob("*_kernels.py")
        )
    )


def warm_up_all() -> tuple[str, ...]:
    """Compile (or load from the cache) every kernel module's kernels; their names.

    One process filling numba's on-disk cache before several start at once (test
    workers, the live nodes) spares each of them the compile and keeps them from
    writing the same cache files together (the test suite's conftest does this).
    """
    names = kernel_modules()
    warm_up(*names)
    return names


def is_warm(module: str) -> bool:
    """Whether :func:`warm_up` has run for ``module`` in this process."""
    return module in _WARMED
