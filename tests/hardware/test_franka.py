"""The Franka backend against franky-sim: a MuJoCo Franka speaking libfranka's network
protocol, started here on a free loopback address.

franky-sim brings its own MuJoCo, so it lives in a venv of its own (``make franky``:
``.venv-franky/``, pinned in requirements/franky-sim.txt); ``SAFETOUCH_FRANKY_SIM`` may
point at its ``franky-sim`` script instead. Without it these tests skip — unless
``SAFETOUCH_REQUIRE_FRANKY=1`` (set by .ci/run), when a missing simulator fails them.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

import safetouch
from safetouch.cli import main
from safetouch.errors import RobotConnectionError
from safetouch.hardware.franka import FrankaRobot, install_external_torque

ROOT = Path(__file__).resolve().parents[2]
FRANKA_PORT = 1337  # libfranka's fixed command port: each server gets its own address
START_TIMEOUT_S = 60.0


def _franky_sim() -> Path | None:
    env = os.environ.get("SAFETOUCH_FRANKY_SIM")
    for p in ([Path(env)] if env else []) + [ROOT / ".venv-franky" / "bin" / "franky-sim"]:
        if p.is_file():
            return p
    return None


def _require_franky() -> Path:
    exe = _franky_sim()
    if exe is None:
        why = "franky-sim not found (make franky, or SAFETOUCH_FRANKY_SIM=/path/to/franky-sim)"
        if os.environ.get("SAFETOUCH_REQUIRE_FRANKY") == "1":
            pytest.fail(f"SAFETOUCH_REQUIRE_FRANKY=1 but {why}")
        pytest.skip(why)
    return exe


def _free_loopback() -> str:
    """A loopback address (127.x.y.z) whose libfranka port nobody listens on."""
    rng = random.Random()
    for _ in range(100):
        host = f"127.{rng.randint(1, 254)}.{rng.randint(1, 254)}.{rng.randint(2, 254)}"
        with socket.socket() as s:
            try:
                s.bind((host, FRANKA_PORT))
            except OSError:
                continue
        return host
    raise RuntimeError("no free loopback address for franky-sim")


@contextmanager
def franky_server() -> Iterator[tuple[str, subprocess.Popen[str]]]:
    """franky-sim (MuJoCo backend) on a free loopback address; stopped afterwards."""
    exe = _require_franky()
    host = _free_loopback()
    proc = subprocess.Popen(
        [str(exe), "-s", "mujoco", "--hostname", host],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            with socket.socket() as s:
                s.settimeout(0.2)
                if s.connect_ex((host, FRANKA_PORT)) == 0:
                    break
            if proc.poll() is not None:
                pytest.fail(f"franky-sim exited: {proc.stdout.read() if proc.stdout else ''}")
            time.sleep(0.2)
        else:
            pytest.fail(f"franky-sim did not listen on {host}:{FRANKA_PORT} in {START_TIMEOUT_S} s")
        yield host, proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)


@pytest.fixture(scope="module")
def franky() -> Iterator[str]:
    with franky_server() as (host, _):
        yield host


@pytest.fixture(scope="module")
def panda() -> safetouch.Robot:
    return safetouch.load_robot("panda")


def test_both_scenarios_pass_on_franky_sim(
    franky: str, panda: safetouch.Robot, tmp_path: Path
) -> None:
    from safetouch.sim.drive import drive_scenario
    from safetouch.sim.metrics import compute_metrics
    from safetouch.sim.scenario import load_scenario

    # panda-elbow through the command line: the report, the bag and loop.json …
    args = ["drive", "--robot", f"franka:{franky}", "--scenario", "panda-elbow"]
    # The collision monitor on: franky-sim reports τ_J as tau_ext_hat_filtered (it varies
    # by up to 24 N·m here as the arm moves), so only thresholds above that keep quiet.
    args += ["--collision-thresholds", ",".join(["40"] * 7)]
    assert main([*args, "--out", str(tmp_path), "--no-realtime"]) == 0
    folder = tmp_path / "panda-elbow"
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["checks"] and all(metrics["checks"].values()), metrics["checks"]
    # … the monitor watched the robot's own estimate (recorded as the residual).
    with np.load(folder / "recording.npz") as npz:
        assert "residual" in npz.files and np.abs(npz["residual"]).max() > 0.0
    assert metrics["elbow_travel_m"] >= 0.03 and metrics["ee_deviation_max_m"] <= 0.005
    assert (folder / "bag").is_dir() and (folder / "recording.npz").is_file()
    loop = json.loads((folder / "loop.json").read_text())
    assert loop["cycles"] >= 1200  # the scenario's 1.2 s at 1 kHz
    assert all(math.isfinite(v) and v > 0 for v in loop["period_ms"].values())
    # Our share of a cycle (read → write) is part of the period between two reads.
    assert all(math.isfinite(v) and v > 0 for v in loop["compute_ms"].values())
    assert loop["compute_ms"]["p50"] <= loop["period_ms"]["p50"]
    # All our work in a cycle (busy: read → next read) holds the share and the shadow's
    # physics and skin chain after the write; it is part of the period too.
    assert loop["compute_ms"]["p50"] < loop["busy_ms"]["p50"] <= loop["period_ms"]["p50"]
    assert loop["missed_cycles"] >= 0
    print(f"panda-elbow loop: {loop}")  # the loop's figures, in the -s output
    # … panda-guide through the library (the same run, without writing the report).
    scenario = load_scenario("panda-guide")
    with FrankaRobot(panda, franky, realtime=False) as franka:
        rec = drive_scenario(
            scenario, franka, robot=panda, on_ready=lambda c: install_external_torque(c, franka)
        )
        print(f"panda-guide loop: {franka.timing().as_dict()}")
    m = compute_metrics(rec, scenario)
    assert m.checks and all(m.checks.values()), m.checks
    assert m.hand_displacement_m is not None and m.hand_displacement_m >= 0.03
    assert not m.safety_stop


def test_stopping_the_server_mid_run_is_a_clear_error_and_a_stopped_controller(
    panda: safetouch.Robot,
) -> None:
    from safetouch.sim.drive import drive_scenario
    from safetouch.sim.scenario import load_scenario

    seen = {}
    with franky_server() as (host, proc):
        franka = FrankaRobot(panda, host, realtime=False)
        franka.connect()

        def ready(ctl: object) -> None:
            install_external_torque(ctl, franka)
            seen["ctl"] = ctl
            threading.Timer(0.5, lambda: os.killpg(proc.pid, signal.SIGKILL)).start()

        t0 = time.monotonic()
        with pytest.raises(RobotConnectionError, match=rf"Franka at '{host}'.*(lost|rejected)"):
            drive_scenario(load_scenario("panda-guide"), franka, robot=panda, on_ready=ready)
        assert time.monotonic() - t0 < 30.0  # no hang: libfranka's 1 s receive timeout
    ctl = seen["ctl"]
    assert ctl.safety.stopped
    assert ctl.events[-1].reason.startswith("robot: Franka at")


def test_an_unreachable_robot_is_a_clear_error(
    panda: safetouch.Robot, capsys: pytest.CaptureFixture[str]
) -> None:
    host = _free_loopback()  # nobody listens there
    with pytest.raises(RobotConnectionError, match=rf"Franka at '{host}': cannot connect"):
        FrankaRobot(panda, host, realtime=False).connect()
    assert (
        main(["drive", "--robot", f"franka:{host}", "--scenario", "panda-guide", "--no-realtime"])
        == 1
    )
    assert f"safetouch: error: Franka at '{host}': cannot connect" in capsys.readouterr().err


def test_a_bad_robot_spec_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["drive", "--robot", "kuka:1.2.3.4", "--scenario", "panda-guide"])
    assert e.value.code == 2
    assert "expected franka:HOST" in capsys.readouterr().err


def test_external_torque_observer_is_the_bias_free_robot_estimate(panda: safetouch.Robot) -> None:
    ctl = safetouch.control.HapticController(panda)
    tau = np.arange(7.0)
    franka = FrankaRobot(panda, "127.0.0.1", realtime=False)
    franka.tau_ext = tau.copy()
    install_external_torque(ctl, franka)
    obs = ctl.collision.observer
    obs.reset(np.zeros(7), np.zeros(7))
    franka.tau_ext = tau + np.array([0, 5.0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(
        obs.update(np.zeros(7), np.zeros(7), np.zeros(7)), [0, 5, 0, 0, 0, 0, 0]
    )
    np.testing.assert_allclose(obs.residual, [0, 5, 0, 0, 0, 0, 0])


def test_ctrl_c_stops_the_controller_and_brakes_the_robot(
    franky: str, panda: safetouch.Robot
) -> None:
    import _thread

    from safetouch.sim.drive import drive_scenario
    from safetouch.sim.scenario import load_scenario

    seen = {}
    franka = FrankaRobot(panda, franky, realtime=False)
    franka.connect()

    def ready(ctl: object) -> None:
        seen["ctl"] = ctl
        threading.Timer(0.5, _thread.interrupt_main).start()  # what Ctrl-C does

    # Python's own Ctrl-C handler, as `safetouch drive` has it: interrupt_main() does
    # nothing where a library imported earlier in this test process (xdist worker) left
    # SIGINT ignored or handled otherwise.
    old_handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            drive_scenario(load_scenario("panda-guide"), franka, robot=panda, on_ready=ready)
    finally:
        signal.signal(signal.SIGINT, old_handler)
    ctl = seen["ctl"]
    assert ctl.safety.stopped and ctl.events[-1].reason == "operator: Ctrl-C"
    # The robot braked to a zero command and ended the motion (motion_finished): a new
    # connection finds it out of motion control. (franky-sim's idle arm is not held still,
    # so its measured speed after the stop says nothing about the brake.)
    assert not np.any(franka._qd_sent) and franka._ctrl is None
    franka.close()  # franky-sim serves one connection at a time
    import pylibfranka

    state = pylibfranka.Robot(franky, pylibfranka.RealtimeConfig.kIgnore).read_once()
    assert state.robot_mode != pylibfranka.RobotMode.Move


def test_the_collision_monitor_detects_on_the_robots_own_estimate() -> None:
    """Through the controller's cycle, not the observer alone: with the robot's
    tau_ext_hat_filtered installed, the monitor's residual is that estimate minus its
    value at the start (not a momentum residual of the measured torques, which here are
    zero and would read gravity as an external torque), and a rise on one joint stops
    the arm naming that joint."""
    from safetouch.control import ControllerConfig, HapticController, JointState, KinematicRobot

    cora = safetouch.load_robot("cora")
    q0 = np.array([0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0])
    cfg = ControllerConfig().with_changes(collision={"model_error": 0.0, "reaction": "stop"})
    ctl = HapticController(cora, cfg)
    franka = FrankaRobot(cora, "127.0.0.1", realtime=False)  # never connected
    franka.tau_ext = np.full(cora.dof, 3.0)  # a bias: a payload, a model offset
    install_external_torque(ctl, franka)
    arm = KinematicRobot(cora, q0)
    th = ctl.collision.thresholds.as_array()
    t = 0.0
    for k in range(120):
        t += ctl.dt
        if k == 60:
            franka.tau_ext[4] += 1.5 * th[4]
        s = arm.read_state()
        arm.send(ctl.step(JointState(s.t, s.q, s.qd, np.zeros(cora.dof)), [], t))
        expected = franka.tau_ext - 3.0
        np.testing.assert_allclose(ctl.collision.observer.residual, expected, atol=1e-12)
    assert ctl.events and ctl.events[0].reason.startswith("collision (joints): joint 4"), ctl.events
