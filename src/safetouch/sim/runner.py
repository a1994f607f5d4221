"""The closed loop: physics, skin, controller — one scenario run, recorded.

Each physics step (``scenario.physics_dt``, 1 kHz): the person's hand and the robot's
motors are set, MuJoCo steps, and the skin board samples the contacts on the cuffs. Each
control period (``scenario.control_rate``): the host decodes the board's bytes into
``SkinContact``s and the controller computes the next command. The run is deterministic
for a given seed (the board's noise; physics has none).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Protocol

import mujoco
import numpy as np

from safetouch import jit
from safetouch.control import ControllerConfig, HapticController, SkinInput
from safetouch.errors import ScenarioError, SimulationWarning
from safetouch.model.geometry import Capsule, Sphere
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot, load_robot
from safetouch.sim.contact_scan import ContactScan, press_window
from safetouch.sim.cycle_record import RECORDER_KERNELS, CycleRecorder, CycleSample, _residuals
from safetouch.sim.human import HumanScript
from safetouch.sim.recording import Recording
from safetouch.sim.robot import MujocoRobot
from safetouch.sim.scenario import Scenario
from safetouch.sim.scenario_checks import check_scenario
from safetouch.sim.skin_bridge import SkinBridge
from safetouch.sim.world import World, build_world, drive_gripper
from safetouch.skin.cuff import SkinContact
from safetouch.skin.pad_model import PadFault


def controller_config(scenario: Scenario) -> ControllerConfig:
    """The controller configuration a run of ``scenario`` uses (its overrides applied)."""
    cfg = ControllerConfig()
    changes = {k: dict(v) for k, v in scenario.config.items()}
    changes.setdefault("cycle", {})["rate_hz"] = scenario.control_rate
    return cfg.with_changes(**changes)


def known_obstacles(scenario: Scenario) -> list[Sphere | Capsule]:
    """The scenario's obstacles the controller knows of (``known``), as its shapes."""
    out: list[Sphere | Capsule] = []
    for o in scenario.obstacles:
        if o.known:
            out.append(Sphere(o.a, o.radius) if o.kind == "sphere" else Capsule(o.a, o.b, o.radius))
    return out


_CLEARANCE_KERNELS = "safetouch.sim.clearance_kernels"

#: Lower bounds this much above the best distance so far skip the exact query (m): far
#: above MuJoCo's distance tolerance, so the pruning never changes a clearance.
_PRUNE_SLACK_M = 1e-4


class Clearances:
    """Signed distance of the robot's geometry to each obstacle (m; at most 0.5, the
    query's range), :meth:`of` a state of ``world``.

    The robot's geoms are queried nearest first by a lower bound of their distance: the
    gap between the obstacle's bounding ball and the capsule around each geom's segment
    (a capsule or cylinder: its own; any other geom: its bounding sphere) or its
    bounding sphere, whichever is larger. One whose
    bound is above the best distance so far cannot be nearer, so the scan stops there.
    The bounds and their order are compiled
    (:func:`~safetouch.sim.clearance_kernels.nearest_first`), the exact distances are
    MuJoCo's (``mj_geomDistance``); the world's constant parts (geom ids, segments,
    radii, which geoms can be pruned) are fetched once.
    """

    def __init__(self, world: World) -> None:
        m = world.model
        self.model = m
        self.geoms = np.ascontiguousarray(world.robot_geoms, dtype=np.int64)
        self._geom_ids = self.geoms.tolist()
        self.rbound = np.ascontiguousarray(m.geom_rbound[self.geoms], dtype=np.float64)
        self.unprunable = ~(self.rbound > 0.0)  # 0: an unbounded geom (plane), always queried
        # the segment capsule around each geom: half-length (m) along its z axis, radius (m)
        kinds = m.geom_type[self.geoms]
        segment = (kinds == mujoco.mjtGeom.mjGEOM_CAPSULE) | (
            kinds == mujoco.mjtGeom.mjGEOM_CYLINDER
        )
        size = m.geom_size[self.geoms]
        self.half = np.ascontiguousarray(np.where(segment, size[:, 1], 0.0), dtype=np.float64)
        self.radius = np.ascontiguousarray(np.where(segment, size[:, 0], self.rbound))
        self.obstacles = [(int(og), float(m.geom_rbound[og])) for og in world.obstacle_geoms]
        self._gap = np.empty(len(self._geom_ids))
        self._fromto = np.zeros(6)
        jit.warm_up(_CLEARANCE_KERNELS)
        k = jit.kernels(_CLEARANCE_KERNELS)
        # its arguments always have the example's types (MjData's geom_xpos and geom_xmat,
        # the arrays above, a Python int and float): the entry point skips the dispatch
        self._nearest_first = jit.entry_point(k.nearest_first, *k.example(max(m.ngeom, 1)))
        self._views_of: mujoco.MjData | None = None  # the MjData of _args
        self._args: tuple[object, ...] = ()

    def of(self, data: mujoco.MjData) -> np.ndarray:
        """(obstacles,) clearances (m) in the state of ``data``."""
        if self._views_of is not data:  # MjData's arrays, fetched once (a wrapper per read)
            self._args = (
                data.geom_xpos, data.geom_xmat, self.geoms, self.half, self.radius,
                self.rbound, self.unprunable,
            )  # fmt: skip
            self._views_of = data
        m, geoms, fromto, gap = self.model, self._geom_ids, self._fromto, self._gap
        args, nearest_first, distance = self._args, self._nearest_first, mujoco.mj_geomDistance
        slack = _PRUNE_SLACK_M
        out = []
        for og, og_rbound in self.obstacles:
            order = nearest_first(*args, og, og_rbound, gap)
            gaps = gap.tolist()
            best = math.inf
            for i in order.tolist():
                if gaps[i] > best + slack:
                    break
                d = distance(m, data, geoms[i], og, 0.5, fromto)
                if d < best:
                    best = d
            out.append(best)
        return np.array(out)


class _Hand(Protocol):
    """A person's hand: :class:`HumanScript` or anything that moves it the same way."""

    def apply(self, data: mujoco.MjData) -> None: ...

    def position(self, data: mujoco.MjData) -> FloatArray: ...


class Simulation:
    """The closed loop of one scenario, stepped one control cycle at a time.

    :func:`run_scenario` drives it for the scenario's duration; the live app
    (``safetouch live``) drives it at wall-clock pace and puts its own hand in.

    Args:
        scenario: the experiment.
        seed: seed of the skin board's variation and noise (the scenario's
            ``[skin] seed`` wins); its ``[skin] faults`` are injected at their times.
        robot: the robot (loaded from ``scenario.robot`` if None).
        human: the person's hand; None: the scenario's scripted person (if any).

    Attributes:
        contacts: the skin contacts the controller got in the last cycle.
        press: (start, end) s of the deliberate press: the person's contact with a cuff
            in this window is not an unplanned contact.
        wall: wall time per stage (s): ``physics``, ``skin_board``, ``skin_host``,
            ``controller``, ``person_servo``.

    Raises:
        ScenarioError: the scenario does not fit the robot (checked first by
            :func:`~safetouch.sim.scenario_checks.check_scenario`, also for a
            :class:`Scenario` built in code).
    """

    def __init__(
        self,
        scenario: Scenario,
        seed: int = 0,
        robot: Robot | None = None,
        human: _Hand | None = None,
    ) -> None:
        robot = robot or load_robot(scenario.robot)
        check_scenario(scenario, robot)  # parse_scenario checks; a code-built one is checked here
        self.scenario = scenario
        self.robot = robot
        self.world = world = build_world(robot, scenario)
        self.model = m = world.model
        self.data = d = mujoco.MjData(m)
        q0 = np.asarray(scenario.start, float)
        if q0.shape != (robot.dof,):
            raise ScenarioError(
                scenario.source,
                "start",
                f"{q0.size} values, the robot {robot.name} has {robot.dof} joints",
            )
        d.qpos[world.robot_qpos] = q0
        mujoco.mj_forward(m, d)
        self.arm = arm = MujocoRobot(world, d)
        board_seed = seed if scenario.skin.seed is None else scenario.skin.seed
        self.skin = SkinBridge(robot, world, seed=board_seed)
        self._faults = sorted(scenario.skin.faults)  # (t, pad, fault) still to inject
        if human is None and scenario.human:
            human = HumanScript(scenario.human, robot, world, scenario.source)
        self.human = human
        self.cfg = cfg = controller_config(scenario)
        self.ctl = ctl = HapticController(robot, cfg, obstacles=known_obstacles(scenario))
        ctl.reset(arm.read_state())
        # run_scenario's recorder: loaded here, not when the run starts (on a hardware
        # robot that is inside its first cycle: a ~15 ms stall, a dozen missed cycles)
        jit.warm_up(RECORDER_KERNELS)
        self.steps_per_cycle = max(1, round(cfg.cycle.dt / scenario.physics_dt))
        self.clearances = Clearances(world) if world.obstacle_geoms else None
        self._target = None if scenario.target is None else np.asarray(scenario.target, float)
        self.target_set = scenario.target is None
        self.cuff_index = {c.name: i for i, c in enumerate(robot.description.cuffs)}
        self.press = press_window(scenario)
        self.contact_scan = ContactScan(world, self.press)
        self._tool_site = m.site(robot.description.tool_name).id
        # MjData's arrays the cycle reads, fetched once (each attribute read builds a numpy
        # wrapper): the warning counters, the tool's position (a row), qpos, mocap_pos
        self._warnings = d.warning.number
        self._tool_xpos = d.site_xpos[self._tool_site]
        self._qpos, self._mocap_pos = d.qpos, d.mocap_pos
        self._state = arm.read_state()
        # The collision monitor's thresholds (constant), recorded beside its residuals; the
        # residual itself is read straight from the monitor each cycle (no status snapshot).
        _, self._threshold = _residuals(ctl)
        self.contacts: list[SkinContact] = []  # the skin contacts of the last cycle
        self.wall = dict.fromkeys(
            ("physics", "skin_board", "skin_host", "controller", "person_servo"), 0.0
        )
        # called in each cycle right after the command is sent (run_scenario records the
        # previous cycle there: on a hardware robot, out of the read → write span)
        self.after_send: Callable[[], None] | None = None

    def cycle(self) -> CycleSample:
        """Run one control cycle: read the skin, step the controller, then the physics
        for one control period (the person, the servos, MuJoCo, the skin board).

        Raises:
            SimulationWarning: MuJoCo reported a warning (the run is not trustworthy).
        """
        scenario, world, m, d = self.scenario, self.world, self.model, self.data
        arm, skin, human, ctl = self.arm, self.skin, self.human, self.ctl
        scan = self.contact_scan
        clock = time.perf_counter
        w_phys = w_board = w_host = w_ctl = w_drive = 0.0
        t = float(d.time)
        if not self.target_set and t >= scenario.target_time:
            ctl.set_target(np.asarray(scenario.target, float))  # a fresh array: the controller's
            self.target_set = True
        while self._faults and self._faults[0][0] <= t:
            _, pad, fault = self._faults.pop(0)
            skin.inject_fault(pad, PadFault.parse(fault))
        c0 = clock()
        contacts, faults = skin.read()
        self.contacts = contacts
        c1 = clock()
        cmd = ctl.step(self._state, SkinInput(t, tuple(contacts), faults), t)
        arm.send(cmd)
        drive_gripper(world, d, self._target if self.target_set else None)
        c2 = clock()
        w_host += c1 - c0
        w_ctl += c2 - c1
        if self.after_send is not None:
            self.after_send()
        scan.begin()
        mj_step, hand, servo, sense, scan_step = (
            mujoco.mj_step,
            None if human is None else human.apply,
            arm.apply,
            skin.sense,
            scan.step,
        )
        for _ in range(self.steps_per_cycle):
            c0 = clock()
            if hand is not None:
                hand(d)
            servo()
            c1 = clock()
            mj_step(m, d)
            c2 = clock()
            sense(d)
            c3 = clock()
            w_drive += c1 - c0
            w_phys += c2 - c1
            w_board += c3 - c2
            if d.ncon:  # (no contact, the common case: nothing to scan, no call)
                scan_step(d)
        # the period's board frames, pad model and encoding, now (the board's time), not
        # in the next cycle's host read: the same samples, noise and bytes
        c0 = clock()
        skin.flush()
        w_board += clock() - c0
        if any(self._warnings.tolist()):  # (a Python any: numpy's costs µs on 8 counters)
            kinds = [mujoco.mjtWarning(i).name for i in np.nonzero(d.warning.number)[0]]
            raise SimulationWarning(f"{scenario.name}: MuJoCo warning {kinds} at t = {t:.3f} s")
        per_cuff = np.zeros(len(self.cuff_index))
        for c in contacts:
            per_cuff[self.cuff_index[c.cuff]] += c.force
        # everything the sample takes from the world and the controller, before the read
        # (on a hardware robot it blocks for the robot's next cycle; what follows it until
        # the next command is time the robot waits)
        residual = ctl.collision.residual  # None while the monitor is inactive
        if residual is not None:  # the monitor's own array, updated in place each step
            residual = residual.copy()
        clearance = None if self.clearances is None else self.clearances.of(d)
        hand_pos = human.position(d) if human else None
        body_force = np.array(scan.body_peak)
        self._state = state = arm.read_state()
        wall = self.wall
        wall["physics"] += w_phys
        wall["skin_board"] += w_board
        wall["skin_host"] += w_host
        wall["controller"] += w_ctl
        wall["person_servo"] += w_drive
        # positional (a NamedTuple's keywords cost a µs): the fields' order, t … contacts
        return CycleSample(
            t, state.q, cmd.q, self._tool_xpos, ctl.arm_angle, per_cuff, scan.peak,
            clearance, hand_pos, ctl.mode, self._qpos, self._mocap_pos, body_force,
            scan.unplanned, residual,
            self._threshold,  # fixed at the start: nothing to read
            state.qd, state.tau, cmd.qd, contacts,
        )  # fmt: skip


def run_scenario(
    scenario: Scenario,
    seed: int = 0,
    robot: Robot | None = None,
    progress: Callable[[float], None] | None = None,
    snapshots: int = 4,
    simulation: Simulation | None = None,
) -> Recording:
    """Simulate ``scenario`` and record every control cycle.

    Args:
        scenario: the experiment.
        seed: seed of the skin board's variation and noise.
        robot: the robot (loaded from ``scenario.robot`` if None).
        progress: called with the share of the run done, now and then.
        snapshots: number of evenly spread storyboard frames to mark.
        simulation: a :class:`Simulation` of ``scenario`` built already (e.g. one whose
            robot is a hardware robot, :mod:`safetouch.sim.drive`); None: a new one.

    Raises:
        ScenarioError: the start configuration or the person's cuff does not fit the robot.
        SimulationWarning: MuJoCo reported a warning (the run is not trustworthy).
    """
    sim = simulation if simulation is not None else Simulation(scenario, seed, robot)
    n_cycles = round(scenario.duration / (sim.steps_per_cycle * scenario.physics_dt))
    samples = CycleRecorder.of(sim, n_cycles)
    cuff_index = sim.cuff_index
    pending: list[CycleSample] = []  # the cycle to record once the next command is out

    def record() -> None:
        if pending:
            samples.add_cycle(pending.pop(), cuff_index)

    sim.after_send = record
    clock = time.perf_counter
    wall0 = clock()
    try:
        for k in range(n_cycles):
            pending.append(sim.cycle())
            if progress is not None and k % 50 == 0:
                progress(k / n_cycles)
    finally:
        sim.after_send = None
    record()
    wall = clock() - wall0
    if progress is not None:
        progress(1.0)
    return samples.recording(sim, wall, dict(sim.wall), snapshots)


def reference_run(
    scenario: Scenario,
    seed: int = 0,
    robot: Robot | None = None,
    progress: Callable[[float], None] | None = None,
) -> Recording | None:
    """The undisturbed run of a scenario with a target (:meth:`Scenario.reference`: no
    touch, no unseen obstacle), the path ``ee_deviation_max_m`` is measured from; None
    for a scenario without a target. Every way of running a scenario (``safetouch run``,
    a sweep case, ``safetouch drive``) simulates it first, with the same arguments as
    :func:`run_scenario`."""
    if scenario.target is None:
        return None
    return run_scenario(scenario.reference(), seed=seed, robot=robot, progress=progress)
