"""Shared fixtures and hypothesis profiles."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator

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


#: The slowest tests after the marked ones (``--durations`` of a full run, 10–60 s each
#: under ``make test``), longest first: node-id prefixes.
SLOW_TESTS = (
    "tests/sweep/test_sweep.py::test_sweep_end_to_end",
    "tests/live/test_live_app.py::test_live_app_in_a_browser",
    "tests/hardware/test_franka.py::test_both_scenarios_pass_on_franky_sim",
    "tests/control/test_reaching.py::test_random_reaches_arrive_and_keep_clear",
    "tests/control/test_safety.py::test_random_cycles_never_exceed_a_limit",
    "tests/sweep/test_ray.py::test_ray_rows_equal_process_rows",
    "tests/live/test_live_record.py::test_record_writes_the_report_and_a_bag_that_reads_back",
    "tests/ros/test_nodes.py::test_every_fault_ends_in_a_protective_stop",
    "tests/cli/test_skin.py::test_simulate_and_monitor_over_a_pty",
    "tests/sim/test_scenarios.py::test_randomised_touches_keep_limits_and_raise_nothing",
    "tests/model/test_arm_angles.py::test_intervals_agree_with_dense_sampling",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The longest tests first, so that under pytest-xdist (`make test` runs ``-n auto``)
    they overlap with the many short ones instead of ending the run alone: the marked
    ones (the wheel test, the examples), then :data:`SLOW_TESTS`."""
    first = ("packaging", "examples")

    def rank(item: pytest.Item) -> int:
        for k, name in enumerate(first):
            if item.get_closest_marker(name) is not None:
                return k
        for k, prefix in enumerate(SLOW_TESTS):
            if item.nodeid.startswith(prefix):
                return len(first) + k
        return len(first) + len(SLOW_TESTS)

    items.sort(key=rank)  # stable: the rest keep their order


_WARM_DONE = "SAFETOUCH_TEST_WARM_UP_DONE"
_WARM_UP = """
import os, sys, traceback
claims, result = sys.argv[1], sys.argv[2]
try:
    from pathlib import Path
    import safetouch.jit as j
    root = Path(j.__file__).parent
    def size(name):
        return (root.joinpath(*name.split(".")[1:])).with_suffix(".py").stat().st_size
    for name in sorted(j.kernel_modules(), key=size, reverse=True):  # the largest first
        try:  # a module is warmed by the process that claims it first
            os.close(os.open(os.path.join(claims, name), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue
        j.warm_up(name)
    text = "ok"
except BaseException:
    text = traceback.format_exc()
with open(result, "w") as f:
    f.write(text)
"""


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist, fill numba's kernel cache once, before the tests that need it:
    otherwise each worker (and each process a test starts) compiles the same kernels at
    the same moment and they write the same cache files together. One warm-up process
    per worker shares the kernel modules out (each claims the next one, the largest
    first), so the compile uses every core. The warm-up runs beside the tests that need
    no kernels of this checkout (the clean-venv wheel test builds and installs its wheel
    meanwhile); every other test waits for it (:func:`pytest_runtest_setup`)."""
    workers = config.getoption("numprocesses", None)
    if hasattr(config, "workerinput") or not workers:
        return
    import subprocess
    import sys
    import tempfile
    import threading

    folder = tempfile.mkdtemp(prefix="safetouch-warm-up-")
    done = os.path.join(folder, "done")
    claims = os.path.join(folder, "claims")
    os.mkdir(claims)
    os.environ[_WARM_DONE] = done  # the workers inherit it
    count = max(1, min(int(workers) if str(workers).isdigit() else 2, os.cpu_count() or 1))
    results = [os.path.join(folder, f"result-{k}") for k in range(count)]
    procs = [subprocess.Popen([sys.executable, "-c", _WARM_UP, claims, r]) for r in results]
    config._safetouch_warm_up = procs  # type: ignore[attr-defined]
    config._safetouch_warm_up_folder = folder  # type: ignore[attr-defined]

    def watch() -> None:  # a warm-up that dies without a word (a crash) must not hang the run
        texts = []
        for proc, result in zip(procs, results, strict=True):
            code = proc.wait()
            if os.path.exists(result):
                texts.append(open(result, encoding="utf-8").read())
            else:
                texts.append(f"a warm-up process exited with code {code}")
        bad = [t for t in texts if t != "ok"]
        with open(done + ".tmp", "w", encoding="utf-8") as f:
            f.write("\n".join(bad) if bad else "ok")
        os.replace(done + ".tmp", done)

    threading.Thread(target=watch, daemon=True).start()


def pytest_unconfigure(config: pytest.Config) -> None:
    for proc in getattr(config, "_safetouch_warm_up", ()):
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    folder = getattr(config, "_safetouch_warm_up_folder", None)
    if folder:  # the claims and results (one folder a run under /tmp otherwise)
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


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


_CPU_LOG = "SAFETOUCH_TEST_CPU_LOG"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item) -> Iterator[None]:
    """With ``SAFETOUCH_TEST_CPU_LOG=FILE``, append each test's wall time and CPU time (this
    process and the child processes it waited for) to FILE, one tab-separated line a test:
    which slow tests compute and which wait (a sleep, a paced run, a subprocess's I/O)."""
    path = os.environ.get(_CPU_LOG)
    if not path:
        yield
        return
    import resource
    import time

    def cpu() -> float:
        c = resource.getrusage(resource.RUSAGE_CHILDREN)
        return time.process_time() + c.ru_utime + c.ru_stime

    wall0, cpu0 = time.perf_counter(), cpu()
    yield
    wall, used = time.perf_counter() - wall0, cpu() - cpu0
    with open(path, "a", encoding="utf-8") as f:
        f.write(f"{wall:.2f}\t{used:.2f}\t{os.getpid()}\t{item.nodeid}\n")


@pytest.fixture
def warm_up_waiter() -> Callable[[], None]:
    """:func:`wait_for_warm_up`, for a test that waits for the kernel warm-up itself."""
    return wait_for_warm_up
