"""One case of a sweep: run its scenario file as ``safetouch run`` does, return its row.

A row is a flat ``{column: scalar}``: ``case``, ``seed`` (the skin board's), ``status``
(``passed``, ``failed``, ``error``, ``timeout``), ``passed``, ``error``, ``wall_s``, every
scalar metric of :class:`~safetouch.sim.metrics.RunMetrics` (``realtime_factor`` left
out: it is the machine's, not the case's), ``check_NAME`` per scenario check, the joint
limit metrics and the three safety properties (True, False, or None where one does not
apply), see :func:`safety_properties`.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from safetouch.model.robot import Robot
    from safetouch.sim.metrics import RunMetrics
    from safetouch.sim.recording import Recording
    from safetouch.sim.scenario import Scenario

#: Joint angles this far beyond a limit, speeds this share above a velocity limit
#: violate it (rad, 1): the servo's tracking overshoot below them is not a violation.
JOINT_LIMIT_TOL_RAD = 1e-3
JOINT_SPEED_TOL = 0.05
#: The safety properties of a case (columns of its row; docs/validation.md).
PROPERTIES = ("prop_force_within_limit", "prop_no_limit_violated", "prop_stop_when_required")
#: Metrics whose value is the machine's, not the case's: not in a row.
_MACHINE = ("realtime_factor",)


class CaseTimeout(BaseException):
    """A case ran longer than its sweep's per-case timeout.

    A ``BaseException`` (like ``KeyboardInterrupt``), not a :class:`SafetouchError`: the
    alarm lands anywhere in the run, and a handler there that takes ``Exception`` or a
    ``SafetouchError`` (the controller's reset tolerates a singular start) would swallow
    it and let the case run on. It never leaves :func:`run_case`, which makes it the
    row's ``timeout`` status."""


def _timeout_in(e: BaseException) -> CaseTimeout | None:
    """The :class:`CaseTimeout` behind ``e`` (its cause or context chain), if any: raised
    by the alarm's handler inside a compiled kernel's call, it reaches the caller as a
    ``SystemError`` ("returned a result with an exception set") with it as the context."""
    seen: set[int] = set()
    cur: BaseException | None = e
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, CaseTimeout):
            return cur
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return None


_PREPARED = False


def _prepare() -> None:
    """Once per process, before any case's time limit: import the simulation and load
    (cold: compile) every kernel. An alarm inside an import leaves the module half
    initialised in ``sys.modules`` (every later case of the process then fails on it),
    one inside numba's compiler leaves its state undefined; and neither is the case's
    own time."""
    global _PREPARED
    if _PREPARED:
        return
    from safetouch import jit
    from safetouch.sim import runner  # noqa: F401  (MuJoCo, the controller, the skin)

    jit.warm_up_all()
    _PREPARED = True


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`CaseTimeout` in the block after ``seconds`` of wall time (SIGALRM:
    the main thread of a POSIX process only; elsewhere, or with None, no limit)."""
    usable = (
        seconds is not None
        and seconds > 0
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return

    def _expired(signum: int, frame: Any) -> None:
        raise CaseTimeout(f"timed out after {seconds:g} s")

    old = signal.signal(signal.SIGALRM, _expired)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))  # type: ignore[arg-type]
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def simulate(scenario: Scenario, seed: int, robot: Robot) -> tuple[Recording, RunMetrics]:
    """The run and metrics ``safetouch run`` computes: the reference run (no touch, no
    unseen obstacle) first when there is a target, then the scenario."""
    from safetouch.sim.metrics import measure
    from safetouch.sim.runner import reference_run, run_scenario

    reference = reference_run(scenario, seed, robot)
    return measure(run_scenario(scenario, seed=seed, robot=robot), scenario, reference)


def joint_limit_metrics(rec: Recording, robot: Robot) -> dict[str, float]:
    """How close a run came to the joints' limits: ``joint_limit_excess_rad`` (the
    largest measured or commanded angle beyond a position limit, 0 within),
    ``command_speed_ratio_max`` (largest commanded |q̇_i| / q̇_max,i) and
    ``joint_speed_ratio_max`` (the same, measured: an impact can push a joint faster than
    the controller commands, so it is reported, not judged)."""
    q = np.concatenate([np.asarray(rec.q, float), np.asarray(rec.q_cmd, float)])
    excess = np.maximum(q - robot.upper, robot.lower - q).max() if q.size else 0.0

    def ratio(qd: Any) -> float:
        a = np.abs(np.asarray(qd, float))
        return float((a / robot.velocity_limit).max()) if a.size else 0.0

    return {
        "joint_limit_excess_rad": max(float(excess), 0.0),
        "command_speed_ratio_max": ratio(rec.qd_cmd),
        "joint_speed_ratio_max": ratio(rec.qd),
    }


def safety_properties(
    scenario: Scenario, rec: Recording, row: dict[str, Any]
) -> dict[str, bool | None]:
    """The three safety properties of a case (None: it does not apply).

    - ``prop_force_within_limit`` (with a person): the peak contact force from the person
      is within the transient limit F_T of the ISO/TS 15066 body region
      (``safety.body_region``, default hand: 280 N) and the force at the end of the run
      (the last 20 ms) within its quasi-static limit (140 N): a clamp that lasts must
      not press harder than that.
    - ``prop_no_limit_violated``: no joint measured or commanded beyond its position
      limit by more than :data:`JOINT_LIMIT_TOL_RAD`, none commanded faster than its
      velocity limit by more than :data:`JOINT_SPEED_TOL`.
    - ``prop_stop_when_required`` (when the robot touched something unplanned harder
      than the run's skin stop force ``stop_force_n``): the arm stopped.
    """
    from safetouch.control.power_force_limit import body_region
    from safetouch.sim.runner import controller_config

    out: dict[str, bool | None] = dict.fromkeys(PROPERTIES)
    bodies = list(rec.contact_bodies)
    forces = np.asarray(rec.body_contact_force, float)
    if scenario.human is not None and "human" in bodies and forces.size:
        region = body_region(controller_config(scenario).safety.body_region)
        human = forces[:, bodies.index("human")]
        tail = human[-max(1, round(0.02 / rec.dt)) :]
        out["prop_force_within_limit"] = bool(
            human.max() <= region.force_transient_n and tail.max() <= region.force_quasi_static_n
        )
    out["prop_no_limit_violated"] = bool(
        row["joint_limit_excess_rad"] <= JOINT_LIMIT_TOL_RAD
        and row["command_speed_ratio_max"] <= 1.0 + JOINT_SPEED_TOL
    )
    peak = float(forces.max()) if forces.size else 0.0
    if row.get("unplanned_contact") and peak > float(row["stop_force_n"]):
        out["prop_stop_when_required"] = bool(row["safety_stop"])
    return out


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


def metrics_row(metrics: RunMetrics) -> dict[str, Any]:
    """The scalar metrics of a run, flat (per-obstacle and per-body ones included), and
    ``check_NAME`` per check; floats NaN become None."""
    row: dict[str, Any] = {}
    for k, v in metrics.as_dict().items():
        if k in _MACHINE or k == "checks":
            continue
        if k == "safety_events":
            row["stop_reason"] = next((e["reason"] for e in v if e["kind"] == "stop"), None)
        elif _scalar(v):
            row[k] = None if isinstance(v, float) and math.isnan(v) else v
    row.update({f"check_{k}": bool(ok) for k, ok in metrics.checks.items()})
    return row


def run_case(path: str | Path, timeout_s: float | None = None) -> dict[str, Any]:
    """Run the case file ``path``; never raises for a failing, crashing or hanging case.

    Returns:
        its row: ``status`` ``passed`` (every check and applicable property holds),
        ``failed``, ``error`` (the loader or the run raised: ``error`` holds the
        exception and the last traceback line) or ``timeout``.
    """
    from safetouch.sim.scenario import load_scenario
    from safetouch.sweep.family import _shipped_robot

    path = Path(path)
    row: dict[str, Any] = {"case": path.stem, "seed": None, "status": "error", "passed": False}
    row["error"] = None
    t0 = time.perf_counter()
    try:
        if timeout_s is not None:
            _prepare()
            t0 = time.perf_counter()  # the case's own time, not the process's set-up
        with time_limit(timeout_s):
            scenario = load_scenario(path)
            row["seed"] = scenario.skin.seed
            robot = _shipped_robot(scenario.robot)
            rec, metrics = simulate(scenario, scenario.skin.seed or 0, robot)
            row.update(metrics_row(metrics))
            row.update(joint_limit_metrics(rec, robot))
            row.update(safety_properties(scenario, rec, row))
        ok = all(metrics.checks.values()) and all(row[p] is not False for p in PROPERTIES)
        row["status"] = "passed" if ok else "failed"
        row["passed"] = ok
    except CaseTimeout as e:
        row.update(status="timeout", error=str(e))
    except Exception as e:  # a crashing case is a row, never the sweep's end
        expired = _timeout_in(e)
        if expired is not None:  # the alarm came inside a compiled call, which wraps it
            row.update(status="timeout", error=str(expired))
        else:
            where = traceback.extract_tb(e.__traceback__)[-1]
            row["error"] = f"{type(e).__name__}: {e} ({Path(where.filename).name}:{where.lineno})"
    row["wall_s"] = time.perf_counter() - t0
    return row
