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


#: The slowest tests (node-id prefixes) and their rough seconds in an idle ``make test``
#: (two or three workers; ``--durations`` of full runs): only their order matters.
SLOW_TESTS: tuple[tuple[str, float], ...] = (
    ("tests/test_packaging.py::test_wheel_installs_into_a_clean_venv_and_runs", 63.0),
    ("tests/live/test_live_app.py::test_live_app_in_a_browser", 50.0),
    ("tests/sim/test_scenarios.py::test_fig8_touch_avoids_the_unseen_obstacle", 25.0),
    ("tests/ros/test_nodes.py::test_every_fault_ends_in_a_protective_stop", 21.0),
    ("tests/hardware/test_franka.py::test_both_scenarios_pass_on_franky_sim", 18.0),
    ("tests/skin/test_protocol.py::test_decoder_equals_the_python_decoder_on_mutated", 18.0),
    ("tests/sweep/test_sweep.py::test_sweep_end_to_end", 16.0),
    ("tests/control/test_safety.py::test_random_cycles_never_exceed_a_limit", 16.0),
    ("tests/control/test_reaching.py::test_random_reaches_arrive_and_keep_clear", 16.0),
    ("tests/sim/test_scenarios.py::test_fig6_elbow_moves_hand_keeps_its_path", 15.0),
    ("tests/sim/test_scenarios.py::test_trunk_turns_the_shoulder_toward_a_far_object", 12.0),
    ("tests/skin/test_protocol.py::test_fuzz_random_and_mutated_strings", 11.0),
    ("tests/test_examples.py::test_example_runs_and_writes_its_outputs[06_", 10.0),
    ("tests/test_examples.py::test_example_runs_and_writes_its_outputs[04_", 10.0),
    ("tests/sim/test_scenarios.py::test_shoulder_elevation_keeps_the_arm_off_full", 10.0),
    ("tests/live/test_live_record.py::test_record_writes_the_report_and_a_bag", 9.0),
    ("tests/skin/test_pad_model.py::test_compiled_step_equals_the_numpy_model[32-True]", 8.0),
    ("tests/sim/test_scenario_errors.py::test_garbage_fields_are_scenario_errors", 8.0),
    ("tests/test_examples.py::test_example_runs_and_writes_its_outputs[03_", 8.0),
    ("tests/sim/test_scenarios.py::test_randomised_touches_keep_limits_and_raise", 8.0),
    ("tests/sweep/test_ray.py::test_ray_rows_equal_process_rows", 8.0),
    ("tests/ros/test_nodes.py::test_a_skin_stream_that_never_starts_stops_the_arm", 7.0),
    ("tests/skin/test_touch_kernel.py::test_idle_and_touched_batches_of_two_like_the_sim", 7.0),
    ("tests/control/test_limits.py::test_random_wanted_velocities_never_break_a_limit", 7.0),
    ("tests/report/test_sim_report.py::test_plots_", 6.0),
    ("tests/test_examples.py::test_example_runs_and_writes_its_outputs[02_", 6.0),
    ("tests/skin/test_serial_link.py::test_pty_end_to_end_at_1khz", 6.0),
    ("tests/cli/test_skin.py::test_simulate_and_monitor_over_a_pty", 6.0),
    ("tests/model/test_arm_angles.py::test_intervals_agree_with_dense_sampling", 5.0),
    ("tests/test_examples.py::test_example_runs_and_writes_its_outputs[01_", 4.0),
)

#: Timing-sensitive tests (real-time loops, a browser, processes talking at 1 kHz): on one
#: worker, one after another, beside the other worker's tests (as when they all ran first).
TIMED_TESTS = (
    "tests/live/test_live_app.py::",
    "tests/hardware/test_franka.py::test_both_scenarios",
    "tests/ros/test_nodes.py::",
    "tests/skin/test_serial_link.py::test_pty_end_to_end",
)


def _seconds(item: pytest.Item) -> float | None:
    for prefix, seconds in SLOW_TESTS:
        if item.nodeid.startswith(prefix):
            return seconds
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The longest tests first on every worker, so that none ends the run alone.

    pytest-xdist's ``worksteal`` hands each of the N workers one contiguous share of the
    collected order (the first ``len // N``, then of the rest…) and later moves queued
    tests from a busy worker's end to an idle one. So the known-slow tests
    (:data:`SLOW_TESTS`) are dealt out longest first, each to the share with the least
    seconds so far (the :data:`TIMED_TESTS` all into one share), at the front of that
    share; the other tests fill the shares in their collected order."""
    workers = int(getattr(config, "workerinput", {}).get("workercount", 1))
    slow = sorted(
        ((s, k, item) for k, item in enumerate(items) if (s := _seconds(item)) is not None),
        key=lambda t: (-t[0], t[1]),
    )
    marked = {id(item) for _, _, item in slow}
    rest = [item for item in items if id(item) not in marked]
    shares: list[list[pytest.Item]] = [[] for _ in range(max(workers, 1))]
    loads = [0.0] * len(shares)
    timed: int | None = None
    for seconds, _, item in slow:
        k = min(range(len(shares)), key=loads.__getitem__)
        if any(item.nodeid.startswith(p) for p in TIMED_TESTS):
            timed = k if timed is None else timed
            k = timed
        shares[k].append(item)
        loads[k] += seconds
    left = len(items)
    for k, share in enumerate(shares):  # the scheduler's split: len // N, then of the rest
        size = left // (len(shares) - k)
        left -= size
        take = max(0, size - len(share)) if k < len(shares) - 1 else len(rest)
        share.extend(rest[:take])
        del rest[:take]
    items[:] = [item for share in shares for item in share]


def _kernels_run_so_far() -> list[str]:
    """The kernel modules of safetouch that this process has warmed, or one of whose
    kernels it has compiled or loaded from the cache (a dispatcher with code)."""
    import sys

    from safetouch import jit

    found = set(jit._WARMED)
    for name, module in list(sys.modules.items()):
        if name.startswith("safetouch.") and name.endswith("_kernels"):
            if any(getattr(v, "overloads", None) for v in vars(module).values()):
                found.add(name)
    return sorted(found)


def pytest_collection_finish(session: pytest.Session) -> None:
    """No kernel runs while the tests are collected: module-level code of a test file
    that builds a skin, a calibration or a layout loads its kernels in every worker — and
    on a cold cache compiles them there, in each worker at once, before the warm-up
    (:func:`pytest_configure`) has cached them (~15 s of CPU a worker). Build such values
    on first use (a ``functools.cache`` function or a fixture)."""
    ran = _kernels_run_so_far()
    if ran:
        raise pytest.UsageError(
            "kernels ran while the tests were collected (module-level code of a test "
            f"file; build it on first use instead): {', '.join(ran)}"
        )


_WARM_DONE = "SAFETOUCH_TEST_WARM_UP_DONE"
_WARM_UP = """
import os, re, sys, time, traceback
claims, result = sys.argv[1], sys.argv[2]
try:
    from pathlib import Path
    import safetouch.jit as j
    root = Path(j.__file__).parent
    names = j.kernel_modules()
    src = {n: root.joinpath(*n.split(".")[1:]).with_suffix(".py").read_text() for n in names}
    # the kernel modules each one calls into: warmed first (by either process), so that
    # their kernels load from the cache instead of compiling in both processes
    calls = r"^from (safetouch\\.\\S+_kernels) import"
    deps = {n: set(re.findall(calls, src[n], re.M)) & set(names) for n in names}
    weight = {}
    def chain(n):  # its source's size and the largest chain of modules that wait for it
        if n not in weight:
            weight[n] = len(src[n]) + max((chain(m) for m in names if n in deps[m]), default=0)
        return weight[n]
    todo = sorted(names, key=chain, reverse=True)
    def done(n):
        return os.path.exists(os.path.join(claims, n + ".done"))
    give_up = time.monotonic() + 300.0  # a process that died holding a dependency
    while todo:
        todo = [n for n in todo if not os.path.exists(os.path.join(claims, n))]
        if not todo:
            break
        ready = [n for n in todo if all(done(d) for d in deps[n])]
        if not ready and time.monotonic() < give_up:
            time.sleep(0.05)
            continue
        name = (ready or todo)[0]
        todo.remove(name)
        try:  # a module is warmed by the process that claims it first
            os.close(os.open(os.path.join(claims, name), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue
        j.warm_up(name)
        open(os.path.join(claims, name + ".done"), "w").close()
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
    per worker shares the kernel modules out (each claims the next one whose own kernel
    imports are warmed, the longest chain of modules waiting on it first), so the compile
    uses every core and no two processes compile the same dependency. The warm-up runs
    beside the tests that need no kernels of this checkout (the clean-venv wheel test
    builds and installs its wheel meanwhile); every other test waits for it
    (:func:`pytest_runtest_setup`)."""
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
