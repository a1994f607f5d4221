"""Collision-free runs of the simulated arm for the collision thresholds (issue 11).

The sim-side half of the calibration: :func:`free_run` closes the loop (MuJoCo arm,
controller, no person, no skin contact) and records (q, q̇, τ) as the controller reads
them; :func:`calibrate` replays the controller's observer over such runs with several
seeds of its model error (``safetouch.control.collision.calibrate_from_runs``);
:func:`campaign` checks the shipped thresholds on held-out free reaches (no false alarm
allowed) and reports the margin per joint.

    PYTHONPATH=src python tests/sim/collision_runs.py          # the thresholds to ship
    PYTHONPATH=src python tests/sim/collision_runs.py check 100 # 100 held-out reaches per robot
"""

from __future__ import annotations

import dataclasses
import sys

import mujoco
import numpy as np

from safetouch.control import HapticController
from safetouch.control.collision import (
    CollisionThresholds,
    FreeMotionRun,
    calibrate_from_runs,
    replay_residuals,
)
from safetouch.errors import UnreachableTargetError
from safetouch.model.dynamics import RigidBodyDynamics, nominal_parameters, perturbed_parameters
from safetouch.model.robot import Robot, load_robot
from safetouch.sim.robot import MujocoRobot
from safetouch.sim.runner import controller_config
from safetouch.sim.scenario import Scenario, load_scenario
from safetouch.sim.world import build_world

IIWA_START = (0.0, 0.6, 0.0, -1.3, 0.0, 0.9, 0.0)
"""A start posture of the iiwa14 for the free reaches (rad)."""
CORA_START = (0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0)
"""CORA's start posture for the free reaches (rad): fig8's before issue 16 (fig8 now starts
further back), so the campaign the shipped thresholds were calibrated on is unchanged."""


def free_run(
    scenario: Scenario, robot: Robot, seed: int = 0, elbow: float = 0.0
) -> FreeMotionRun | None:
    """Run ``scenario`` without its person; record q, q̇, τ each control cycle.

    None if the robot touched anything (the run was not collision-free: e.g. a random
    reach into the table). ``elbow`` (rad) moves the preferred arm angle at 0.2 s: the
    elbow's self-motion without a touch (as fig6/fig7 move it by a press)."""
    world = build_world(robot, scenario)
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[world.robot_qpos] = scenario.start
    mujoco.mj_forward(m, d)
    arm = MujocoRobot(world, d, seed=seed)
    cfg = controller_config(scenario).with_changes(collision={"enabled": False})
    ctl = HapticController(robot, cfg)
    state = arm.read_state()
    ctl.reset(state)
    steps = max(1, round(cfg.cycle.dt / scenario.physics_dt))
    n = round(scenario.duration / (steps * scenario.physics_dt))
    q, qd, tau = (np.zeros((n, robot.dof)) for _ in range(3))
    target_set = scenario.target is None
    robot_geoms = set(world.robot_geoms.tolist())
    for k in range(n):
        t = float(d.time)
        if elbow and k == round(0.2 / cfg.cycle.dt):
            ctl.state.alpha_pref += elbow
        if not target_set and t >= scenario.target_time:
            ctl.set_target(np.asarray(scenario.target, float))
            target_set = True
        arm.send(ctl.step(state, [], t))
        for _ in range(steps):
            arm.apply()
            mujoco.mj_step(m, d)
            for g1, g2 in d.contact.geom.tolist():
                if g1 in robot_geoms or g2 in robot_geoms:
                    return None
        state = arm.read_state()
        assert state.tau is not None
        q[k], qd[k], tau[k] = state.q, state.qd, state.tau
    return FreeMotionRun(q, qd, tau)


def reach_scenarios(robot: Robot, count: int, seed: int = 0) -> list[Scenario]:
    """``count`` randomized free reaches of ``robot`` (targets 0.1–0.35 m away, checked
    reachable), built from the fig8 scenario without its person and obstacle."""
    base = load_scenario("fig8-no-human", robot=load_robot("cora"))
    start = np.asarray(CORA_START if robot.name == "cora" else IIWA_START, float)
    hand = robot.fk(start)[:3, 3]
    rng = np.random.default_rng(seed)
    ctl = HapticController(robot)
    from safetouch.control import JointState

    ctl.reset(JointState(0.0, start, np.zeros(robot.dof)))
    out: list[Scenario] = []
    while len(out) < count:
        d = rng.normal(size=3)
        target = hand + d / np.linalg.norm(d) * rng.uniform(0.1, 0.35)
        try:
            ctl.set_target(target)
        except UnreachableTargetError:
            continue
        out.append(
            dataclasses.replace(
                base,
                name=f"reach{len(out)}",
                robot=robot.name,
                start=tuple(float(x) for x in start),
                target=tuple(float(x) for x in target),
                target_time=0.1,
                duration=2.5,
                obstacles=(),
                config={"attractor": {"accel_max": float(rng.uniform(0.5, 1.0))}},
            )
        )
    return out


def models(robot: Robot, seeds: int = 4) -> list[RigidBodyDynamics]:
    """The controller's model of ``robot`` for ``seeds`` draws of its ±10 % model error
    (seed 0 is the shipped controller's, ``collision.model_seed``)."""
    cfg = controller_config(load_scenario("fig8-no-human", robot=load_robot("cora")))
    nominal = nominal_parameters(robot)
    return [
        RigidBodyDynamics(
            robot,
            perturbed_parameters(nominal, np.random.default_rng(s), cfg.collision.model_error),
        )
        for s in range(seeds)
    ]


def calibrate(
    robot: Robot, runs: list[FreeMotionRun], seeds: int = 4, margin: float = 0.3, floor: float = 1.0
) -> tuple[CollisionThresholds, np.ndarray]:
    """Thresholds over ``runs`` for ``seeds`` draws of the controller's ±10 % model error
    (seed 0 is the shipped controller's)."""
    cfg = controller_config(load_scenario("fig8-no-human", robot=load_robot("cora")))
    return calibrate_from_runs(
        models(robot, seeds),
        runs,
        cfg.collision.observer_gain,
        cfg.cycle.dt,
        margin=margin,
        floor=floor,
    )


@dataclasses.dataclass
class CampaignResult:
    """Held-out free reaches replayed against the shipped thresholds.

    Attributes:
        robot: robot name.
        runs: contact-free reaches replayed; ``dropped``: reaches that touched something.
        worst: (n,) largest |r_i| over every run, shipped model (seed 0) (N·m).
        worst_any_model: (n,) the same over all model seeds.
        thresholds: (n,) the shipped thresholds (N·m).
        alarms: runs in which the shipped model's residual crossed a threshold;
            ``alarms_any_model``: in which any model seed's did.
    """

    robot: str
    runs: int
    dropped: int
    worst: np.ndarray
    worst_any_model: np.ndarray
    thresholds: np.ndarray
    alarms: int
    alarms_any_model: int

    @property
    def margin(self) -> np.ndarray:
        """th_i − worst_i (N·m) with the shipped model; > 0 on every joint: no alarm."""
        return self.thresholds - self.worst


def campaign(
    robot: Robot, count: int, seed: int = 1000, seeds: int = 4, progress: bool = False
) -> CampaignResult:
    """``count`` contact-free randomized reaches of ``robot``, held out from the
    calibration (reach seed ``seed`` and up; the calibration used seed 1; the simulated
    robot's friction and sensor noise seeded per run), replayed with the observer of
    ``seeds`` draws of the ±10 % model against the shipped ``collision.thresholds``."""
    cfg = controller_config(load_scenario("fig8-no-human", robot=load_robot("cora")))
    th_list = cfg.collision.thresholds_for(robot.name)
    assert th_list is not None, f"no shipped thresholds for {robot.name}"
    th = np.asarray(th_list, float)
    dyn = models(robot, seeds)
    gain, dt = cfg.collision.observer_gain, cfg.cycle.dt
    worst = np.zeros((seeds, robot.dof))
    alarms = np.zeros(seeds, int)
    done = dropped = batch = 0
    bar = _Progress(f"{robot.name} free reaches", count) if progress else None
    while done < count:
        for i, sc in enumerate(reach_scenarios(robot, count - done, seed=seed + batch)):
            run = free_run(sc, robot, seed=seed + 10_000 * batch + i)
            if run is None:
                dropped += 1
                continue
            peak = np.stack([np.abs(replay_residuals(m, run, gain, dt)).max(axis=0) for m in dyn])
            worst = np.maximum(worst, peak)
            alarms += np.any(peak > th, axis=1)
            done += 1
            if bar is not None:
                bar.step(done, f"dropped {dropped}, alarms {int(alarms[0])}")
        batch += 1
    if bar is not None:
        bar.close()
    return CampaignResult(
        robot.name,
        done,
        dropped,
        worst[0],
        worst.max(axis=0),
        th,
        int(alarms[0]),
        int(np.count_nonzero(alarms)),
    )


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, label: str, total: int) -> None:
        self.label, self.total = label, total
        self.step(0, "")

    def step(self, done: int, note: str) -> None:
        w = 30
        k = w * done // max(self.total, 1)
        sys.stderr.write(f"\r{self.label} [{'#' * k}{'.' * (w - k)}] {done}/{self.total} {note}")
        sys.stderr.flush()

    def close(self) -> None:
        sys.stderr.write("\n")


def campaign_table(results: list[CampaignResult]) -> str:
    """The Markdown table of docs/safety.md for ``results``."""

    def row(x: np.ndarray) -> str:
        return " ".join(f"{v:.2f}" for v in x)

    lines = [
        "| robot | reaches (dropped) | alarms (shipped model / any of 4) | worst free residual "
        "(N·m) | threshold (N·m) | margin th − worst (N·m) |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r.robot} | {r.runs} ({r.dropped}) | {r.alarms} / {r.alarms_any_model} | "
            f"{row(r.worst)} | {row(r.thresholds)} | {row(r.margin)} |"
        )
    return "\n".join(lines)


def elbow_runs(robot: Robot, count: int, seed: int = 0) -> list[FreeMotionRun]:
    """``count`` free elbow self-motions (preferred arm angle moved by ±0.3–0.9 rad)."""
    rng = np.random.default_rng(seed)
    base = reach_scenarios(robot, 1, seed)[0]
    sc = dataclasses.replace(base, target=None, duration=2.0)
    out = []
    for i in range(count):
        a = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.9))
        r = free_run(sc, robot, seed=100 + i, elbow=a)
        if r is not None:
            out.append(r)
    return out


def main(reaches: int = 20) -> None:
    """Calibrate and print the thresholds of cora and iiwa14."""
    for name in ("cora", "iiwa14"):
        robot = load_robot(name)
        scenarios = reach_scenarios(robot, reaches, seed=1)
        if name == "cora":
            cora = robot
            scenarios += [load_scenario(f"{s}-no-human", robot=cora) for s in ("fig6", "fig8")]
        runs = [r for i, s in enumerate(scenarios) if (r := free_run(s, robot, seed=i))]
        runs += elbow_runs(robot, max(2, reaches // 2))
        print(name, len(runs), "of", len(scenarios), "runs collision-free")
        th, worst = calibrate(robot, runs)
        print(name, "worst", np.round(worst, 3).tolist())
        print(name, "thresholds", [round(x, 2) for x in th.torque])
        sys.stdout.flush()


def check(count: int = 100) -> None:
    """The no-false-alarm campaign: ``count`` held-out reaches per robot; prints the
    table of docs/safety.md."""
    results = []
    for name in ("cora", "iiwa14"):
        results.append(r := campaign(load_robot(name), count, progress=True))
        print(campaign_table(results))
        print(r.robot, "worst over the model seeds", np.round(r.worst_any_model, 2).tolist())
        sys.stdout.flush()


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "check":
        check(int(sys.argv[2]) if len(sys.argv) > 2 else 100)
    else:
        main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
