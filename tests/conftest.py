"""Shared fixtures and hypothesis profiles."""

from __future__ import annotations

import os
from collections.abc import Callable

# MuJoCo picks its OpenGL backend when first imported; offscreen rendering needs EGL
# (or OSMesa) on a machine without a display. `make test` exports the same default.
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
from hypothesis import HealthCheck, settings

import safetouch

settings.register_profile(
    "ci", max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("dev", max_examples=60, deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")

ROBOTS = ["cora", "cora9", "iiwa14"]


@pytest.fixture(params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> safetouch.Robot:
    """Each shipped robot."""
    return safetouch.load_robot(request.param)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The longest tests first, so that under pytest-xdist (`make test` runs ``-n auto``)
    they overlap with the many short ones instead of ending the run alone."""
    first = ("packaging", "examples")

    def rank(item: pytest.Item) -> int:
        for k, name in enumerate(first):
            if item.get_closest_marker(name) is not None:
                return k
        return len(first)

    items.sort(key=rank)  # stable: the rest keep their order


_WARM_DONE = "SAFETOUCH_TEST_WARM_UP_DONE"
_WARM_UP = """
import sys, traceback
done = sys.argv[1]
try:
    import safetouch.jit as j
    j.warm_up_all()
    text = "ok"
except BaseException:
    text = traceback.format_exc()
with open(done + ".tmp", "w") as f:
    f.write(text)
import os
os.replace(done + ".tmp", done)
"""


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist, fill numba's kernel cache once, in one process the controller
    starts, while the workers begin: otherwise each worker (and each process a test
    starts) compiles the same kernels at the same moment and they write the same cache
    files together. The warm-up runs beside the tests that need no kernels of this
    checkout (the clean-venv wheel test, which compiles its own); every other test waits
    for it (:func:`pytest_runtest_setup`)."""
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return
    import subprocess
    import sys
    import tempfile
    import threading

    done = os.path.join(tempfile.mkdtemp(prefix="safetouch-warm-up-"), "done")
    os.environ[_WARM_DONE] = done  # the workers inherit it
    proc = subprocess.Popen([sys.executable, "-c", _WARM_UP, done])
    config._safetouch_warm_up = proc  # type: ignore[attr-defined]

    def watch() -> None:  # a warm-up that dies without a word (a crash) must not hang the run
        code = proc.wait()
        if not os.path.exists(done):
            with open(done, "w", encoding="utf-8") as f:
                f.write(f"the warm-up process exited with code {code}")

    threading.Thread(target=watch, daemon=True).start()


def pytest_unconfigure(config: pytest.Config) -> None:
    proc = getattr(config, "_safetouch_warm_up", None)
    if proc is not None and proc.poll() is None:
        proc.kill()


def wait_for_warm_up() -> None:
    """Wait for the controller's kernel warm-up (see :func:`pytest_configure`), once per
    worker; a failed warm-up is reported once and then ignored (the tests compile what
    they need themselves). Returns at once without pytest-xdist."""
    done = os.environ.get(_WARM_DONE)
    if not done:
        return
    import time

    deadline = time.monotonic() + 1200.0
    while not os.path.exists(done):
        if time.monotonic() > deadline:
            pytest.fail("the kernel warm-up (tests/conftest.py) did not finish in 20 min")
        time.sleep(0.2)
    text = open(done, encoding="utf-8").read()
    os.environ.pop(_WARM_DONE, None)  # checked once per worker
    if text != "ok":
        import warnings

        warnings.warn(f"the kernel warm-up failed; tests compile themselves:\n{text}", stacklevel=1)


def pytest_runtest_setup(item: pytest.Item) -> None:
    """Wait for the kernel warm-up before every test not marked ``packaging`` (the wheel
    test waits itself, once it has built and installed the wheel)."""
    if item.get_closest_marker("packaging") is None:
        wait_for_warm_up()


@pytest.fixture
def warm_up_waiter() -> Callable[[], None]:
    """:func:`wait_for_warm_up`, for a test that waits for the kernel warm-up itself."""
    return wait_for_warm_up
