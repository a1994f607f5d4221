"""Record a scenario's controller inputs and commands once; replay them on today's code.

The recording (``tests/control/data/commands-NAME.npz``) holds, for the first cycles of a
simulated scenario, everything :class:`~safetouch.control.HapticController` was given —
the reset state, every cycle's measured joint state, skin contacts and time, the
target — and every command it returned. :func:`replay` feeds the same inputs to a fresh
controller, open loop (no simulator: the comparison cannot drift), and returns its
commands. A speed-up of the cycle must leave them as they were (bit-identical, or within
1e-12 rad and rad/s).

``bench`` is ``benchmarks/bench_control.py``'s scripted run instead of a scenario (CORA,
default configuration, the ideal kinematic robot with its torque sensor, so the
momentum observer runs; both cuffs pressed, then the upper arm, then none, the target
switching): the cycle whose time issue 11 measures.

Regenerate (only on purpose, from the code whose commands are the reference):

    PYTHONPATH=$PWD/src python tests/control/command_replay.py fig6 fig8 panda-elbow bench
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

import safetouch
from safetouch.control import HapticController, JointState
from safetouch.control.types import SkinInput
from safetouch.skin.cuff import SkinContact

DATA = Path(__file__).parent / "data"
CYCLES = {"fig6": 1600, "fig8": 1800, "panda-elbow": 1200, "bench": 1500}
"""Cycles recorded per scenario: through the target, the press and its release."""


def path(name: str) -> Path:
    return DATA / f"commands-{name}.npz"


BENCH_OBSTACLES = (safetouch.Sphere([0.3, 0.3, 0.3], 0.05),)
"""The obstacle ``bench_control`` gives its controller."""


class _BenchRun:
    """``bench_control``'s scripted loop, ``cycle()`` at a time (the recording's driver):
    the warm-up without touches, then phases of 250 cycles (both cuffs, upper arm,
    none, none), each press ramping over 50 cycles, the goal switching every 750."""

    def __init__(self) -> None:
        root = Path(__file__).resolve().parents[2] / "benchmarks"
        sys.path.insert(0, str(root))
        import bench_control as b
        from safetouch.control import KinematicRobot

        self.b = b
        self.robot = robot = safetouch.load_robot("cora")
        self.kin = KinematicRobot(robot, b.Q0)
        self.ctl = HapticController(robot, obstacles=BENCH_OBSTACLES)
        self.ctl.reset(self.kin.read_state())
        T0 = robot.fk(b.Q0)
        self.goals = [T0[:3, 3] + d for d in ([0.08, -0.08, 0.04], [-0.05, 0.06, -0.03])]
        self.contacts = [
            b.touch(robot, b.Q0, "upper_arm_cuff", 6.0),
            b.touch(robot, b.Q0, "forearm_cuff", 8.0),
        ]
        self.sensor = b.TorqueSensing(robot, self.kin, self.ctl.dt)
        self.k = -50  # 50 cycles untouched first (the benchmark's warm-up, shortened)

    def cycle(self) -> None:
        ctl, k, dt = self.ctl, self.k, self.ctl.dt
        t = (k + 50) * dt
        skin: list[SkinContact] = []
        if k >= 0:
            if k % 750 == 0:
                ctl.set_target(self.goals[(k // 750) % 2])
            phase = (k // 250) % 4
            ramp = min(1.0, (k % 250) / 50.0, (250 - k % 250) / 50.0)
            touched = self.contacts if phase == 0 else self.contacts[:1] if phase == 1 else []
            skin = [
                SkinContact(c.cuff, c.link, c.point, c.normal, c.force * ramp, c.pad, t)
                for c in touched
            ]
        s = self.sensor.read(skin)
        self.kin.send(ctl.step(s, SkinInput(t, tuple(skin)), t))
        self.k += 1


def record(name: str, n_cycles: int) -> dict[str, Any]:
    """Run ``name`` in the simulation (or ``bench``'s loop) for ``n_cycles`` cycles and
    log the controller's inputs and outputs (arrays for :func:`numpy.savez_compressed`)."""
    from safetouch.sim.runner import Simulation
    from safetouch.sim.scenario import load_scenario

    sim: Any = _BenchRun() if name == "bench" else Simulation(load_scenario(name))
    ctl = sim.ctl
    robot = sim.robot
    cuffs = [c.name for c in robot.description.cuffs]
    links = list(robot.link_names)
    log: dict[str, list[Any]] = {k: [] for k in ("t", "q", "qd", "tau", "stamp", "cmd_q")}
    log["cmd_qd"], contacts, targets = [], [], []
    step, set_target = ctl.step, ctl.set_target

    def logged_step(state: JointState, skin: SkinInput, t: float) -> Any:
        assert not skin.faults, "the recording holds no pad faults"
        k = len(log["t"])
        log["t"].append(t)
        log["q"].append(np.array(state.q, float))
        log["qd"].append(np.array(state.qd, float))
        log["tau"].append(np.array(state.tau, float))
        log["stamp"].append(skin.stamp)
        for c in skin.contacts:
            row = [k, cuffs.index(c.cuff), links.index(c.link), *c.point, *c.normal]
            contacts.append([*row, c.force, c.pad, c.stamp])
        cmd = step(state, skin, t)
        log["cmd_q"].append(np.array(cmd.q))
        log["cmd_qd"].append(np.array(cmd.qd))
        return cmd

    def logged_target(target: Any) -> None:
        targets.append([len(log["t"]), *np.asarray(target, float).ravel()])
        set_target(target)

    ctl.step = logged_step  # type: ignore[method-assign]
    ctl.set_target = logged_target  # type: ignore[method-assign]
    q0 = np.array(ctl.state.q)  # reset (in Simulation) took the measured start as the command
    for _ in range(n_cycles):
        sim.cycle()
    out = {k: np.array(v, dtype=float) for k, v in log.items()}
    out["contacts"] = np.array(contacts, dtype=float).reshape(-1, 12)
    out["targets"] = np.array(targets, dtype=float)
    out["q0"] = q0
    return out


def replay(name: str, rec: Any) -> tuple[np.ndarray, np.ndarray]:
    """The commands (q, qd), each (N, n), today's controller gives for the recorded inputs."""
    from safetouch.sim.runner import controller_config, known_obstacles
    from safetouch.sim.scenario import load_scenario

    if name == "bench":
        robot = safetouch.load_robot("cora")
        ctl = HapticController(robot, obstacles=BENCH_OBSTACLES)
    else:
        scenario = load_scenario(name)
        robot = safetouch.load_robot(scenario.robot)
        ctl = HapticController(robot, controller_config(scenario), known_obstacles(scenario))
    n = robot.dof
    ctl.reset(JointState(0.0, rec["q0"], np.zeros(n), np.zeros(n)))
    cuffs = [c.name for c in robot.description.cuffs]
    links = list(robot.link_names)
    by_cycle: dict[int, list[SkinContact]] = {}
    for row in rec["contacts"]:
        by_cycle.setdefault(int(row[0]), []).append(
            SkinContact(
                cuffs[int(row[1])],
                links[int(row[2])],
                row[3:6].copy(),
                row[6:9].copy(),
                float(row[9]),
                int(row[10]),
                float(row[11]),
            )
        )
    targets = {int(r[0]): r[1:] for r in rec["targets"]}
    ts, qs, qds, taus, stamps = rec["t"], rec["q"], rec["qd"], rec["tau"], rec["stamp"]
    cmd_q, cmd_qd = np.empty_like(qs), np.empty_like(qs)
    for k in range(len(ts)):
        if k in targets:
            v = targets[k]
            ctl.set_target(v if v.size == 3 else v.reshape(4, 4))
        t = float(ts[k])
        skin = SkinInput(float(stamps[k]), tuple(by_cycle.get(k, ())))
        cmd = ctl.step(JointState(t, qs[k], qds[k], taus[k]), skin, t)
        cmd_q[k], cmd_qd[k] = cmd.q, cmd.qd
    return cmd_q, cmd_qd


if __name__ == "__main__":
    DATA.mkdir(exist_ok=True)
    for scenario_name in sys.argv[1:]:
        arrays = record(scenario_name, CYCLES[scenario_name])
        np.savez_compressed(path(scenario_name), **arrays)
        print(scenario_name, {k: v.shape for k, v in arrays.items()}, path(scenario_name))
