"""Shared fixtures and hypothesis profiles."""

from __future__ import annotations

import os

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


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist, fill numba's kernel cache once, in the controller, before the
    workers start: otherwise each worker (and each process a test starts) compiles the
    same kernels at the same moment and they write the same cache files together."""
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return
    import subprocess
    import sys

    subprocess.run(
        [sys.executable, "-c", "import safetouch.jit as j; j.warm_up_all()"],
        check=True,
        timeout=1200,
    )
