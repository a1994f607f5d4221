"""The simulation at wall-clock pace, in a thread of its own.

:class:`LiveLoop` steps a :class:`~safetouch.sim.runner.Simulation` — the same closed loop
``safetouch run`` records: MuJoCo, the person's hand, the skin board and its decoding
chain, the controller — one control cycle at a time, no faster than the wall clock. The
app talks to it only through :meth:`LiveLoop.submit` (commands run between two cycles, in
the loop's thread) and reads :attr:`LiveLoop.frame`, the newest :class:`Frame` (replaced,
never mutated, after every cycle).

Pace: the loop runs cycles while the simulation is behind ``sim time = wall time −
pauses``; when it falls more than :data:`MAX_LAG_S` behind (the machine is too slow) it
drops the backlog, keeps going from where it is and says so (``Frame.lagging``). Its time
goes to the cycles: a frame is published at most :data:`FRAME_HZ` times a second (and
after every command), so a faster control cycle is all gain for the pace.

Recording: :meth:`LiveLoop.record` keeps every cycle (the rows of ``safetouch run``'s
recording, :class:`~safetouch.sim.cycle_record.CycleRecorder`) until it is called again, at
most :data:`RECORD_MAX_S`; then the run's report and bag are written into a folder in a
thread of their own (:func:`~safetouch.live.record.write_live_run`).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from safetouch.errors import SafetouchError
from safetouch.live.hand import MouseHand, idle_spec
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot, load_robot
from safetouch.sim.cycle_record import CycleRecorder, CycleSample
from safetouch.sim.runner import Simulation
from safetouch.sim.scenario import ObstacleSpec, Scenario, load_scenario

#: Falling further behind the wall clock than this (s) drops the backlog.
MAX_LAG_S = 0.2
#: The plots' window (s) and how often they take a sample (s).
HISTORY_S = 10.0
HISTORY_DT = 0.02
#: Length of the hand's trail (s).
TRAIL_S = 4.0
#: A contact-force arrow's length per newton (m/N).
ARROW_M_PER_N = 0.005
#: A real-time factor below this is "cannot keep up".
KEEP_UP = 0.95
#: While it runs cycles the loop publishes a new frame at most this often (Hz).
FRAME_HZ = 60.0
#: How often the frames' plot arrays are rebuilt (s of wall time).
HISTORY_EVERY_S = 0.25
#: The longest recording (s of sim time; its rows are allocated when it starts).
RECORD_MAX_S = 60.0


#: Obstacles the panel can add: they wait, unseen and out of reach, under the floor.
SPARES = 2
SPARE_AT = (0.0, 0.0, -3.0)
SPARE_RADIUS = 0.05


def live_scenario(scenario: Scenario, robot: Robot) -> Scenario:
    """``scenario`` as the live app runs it: the person is the mouse (the scenario's own
    script is left out), :data:`SPARES` spheres wait to be added and the run never ends."""
    spares = tuple(
        ObstacleSpec(f"added_{k + 1}", "sphere", SPARE_AT, SPARE_AT, SPARE_RADIUS, False)
        for k in range(SPARES)
    )
    return replace(
        scenario,
        human=idle_spec(robot),
        duration=math.inf,
        obstacles=scenario.obstacles + spares,
    )


@dataclass(frozen=True, eq=False)
class Frame:
    """The state of the live simulation after one control cycle (arrays are copies).

    Attributes:
        t: sim time (s).
        xpos, xquat: (nbody, 3) m and (nbody, 4) (w, x, y, z): every body's pose.
        geom_xpos, geom_xmat: (ngeom, 3) m and (ngeom, 9): the pose of every geom.
        pad_force: (pads,) N, the decoded force on each board pad.
        arrows: (k, 2, 3) m, contact-force arrows on the robot (from the contact point,
            :data:`ARROW_M_PER_N` per newton).
        hand: (3,) m, the tool's position; ``trail`` (k, 3) m its recent path.
        mode: the controller's mode; ``arm_angle`` rad.
        rtf: real-time factor over the last second; ``lagging``: it cannot keep up.
        paused: the loop is paused; ``error``: why it stopped by itself ('' if not).
        events: (t, kind, reason) of every safety event.
        press: (goal, actual) force of the mouse's press (N), or None.
        history: the last :data:`HISTORY_S` seconds: ``t`` (k,) s, ``arm_angle`` (k,)
            rad, ``skin`` (k, cuffs) N, ``clearance`` (k,) m (NaN: no obstacle).
        latency_ms: how long the last command waited for the simulation (ms).
        elbow: (3,) m, the elbow point (on the elbow axis, :meth:`Robot.elbow`): what a
            push on the upper-arm cuff moves round its redundancy circle. (The upper-arm
            link's origin sits 6 cm from the shoulder and moves ~5× less.)
        recording: s of sim time recorded so far, or None (not recording).
        record_note: what the last recording became ('' before the first).
    """

    t: float = 0.0
    xpos: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    xquat: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))
    geom_xpos: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    geom_xmat: FloatArray = field(default_factory=lambda: np.zeros((0, 9)))
    pad_force: FloatArray = field(default_factory=lambda: np.zeros(0))
    arrows: FloatArray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    hand: FloatArray = field(default_factory=lambda: np.zeros(3))
    trail: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    mode: str = "hold"
    arm_angle: float = 0.0
    rtf: float = 0.0
    lagging: bool = False
    paused: bool = False
    error: str = ""
    events: tuple[tuple[float, str, str], ...] = ()
    press: tuple[float, float] | None = None
    history: dict[str, FloatArray] = field(default_factory=dict)
    latency_ms: float = 0.0
    elbow: FloatArray = field(default_factory=lambda: np.zeros(3))
    recording: float | None = None
    record_note: str = ""


class LiveLoop:
    """A scenario's closed loop run in real time.

    Args:
        scenario: a scenario name, file or :class:`Scenario`.
        seed: the skin board's seed.
        out: the folder recordings go into (one sub-folder each).
    """

    def __init__(
        self, scenario: str | Scenario, seed: int = 0, out: str | Path = "out/live"
    ) -> None:
        self.seed = seed
        self.out = Path(out)
        self.record_note = ""
        self.written: list[dict[str, Path]] = []  # the files of every finished recording
        self._writers: list[threading.Thread] = []
        self.last_command_at = 0.0  # perf_counter() when the last command ran
        self.released_at = 0.0  # perf_counter() when the last release reached the simulation
        self._commands: deque[tuple[float, Callable[[], None]]] = deque()
        self._wake = threading.Condition()
        self._stop = False
        self._thread: threading.Thread | None = None
        self.paused = False
        self.frame = Frame()
        self.generation = 0
        self.frames = 0  # frames published so far
        self.latencies: deque[float] = deque(maxlen=200)  # s, command waits
        self._load(scenario)

    # --- building -------------------------------------------------------------------

    def _load(self, scenario: str | Scenario) -> None:
        base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        robot = load_robot(base.robot)
        self.base = base
        self.scenario = live_scenario(base, robot)
        sim = Simulation(self.scenario, self.seed, robot, human=None)
        self.hand = MouseHand(robot, sim.world)
        sim.human = self.hand
        self.sim = sim
        self.robot = robot
        self.error = ""
        self.known: dict[int, bool] = {}  # obstacle index → known (as the panel set it)
        self.shift: dict[int, FloatArray] = {}  # obstacle index → how far it was moved (m)
        self.added = len(base.obstacles)  # obstacles in play (the rest are spares)
        self.paused = False
        self.generation += 1
        self._trail: deque[FloatArray] = deque(maxlen=round(TRAIL_S / HISTORY_DT))
        k = round(HISTORY_S / HISTORY_DT)
        self._hist: dict[str, deque[object]] = {
            name: deque(maxlen=k) for name in ("t", "arm_angle", "skin", "clearance")
        }
        self._next_sample = 0.0
        self._rtf_marks: deque[tuple[float, float]] = deque()
        self._lagging_until = -math.inf
        self._pad_force = np.zeros(sim.skin.pad_count)
        self._robot_qpos = np.asarray(sim.world.robot_qpos, np.intp)
        self._recorder: CycleRecorder | None = None
        # wall s, sim.wall and sim time s at the start of the recording
        self._record_from: tuple[float, dict[str, float], float] = (0.0, {}, 0.0)
        self._published = -math.inf
        self._history: dict[str, FloatArray] = {}
        self._history_at = -math.inf
        target = self.scenario.target
        self.target = None if target is None else np.asarray(target, float)
        self._sync_clock()
        self._publish(None, time.perf_counter())

    def _sync_clock(self, keep_rate: bool = False) -> None:
        """Pace from here on; ``keep_rate``: the real-time factor's window stays."""
        self._wall0 = time.perf_counter()
        self._sim0 = float(self.sim.data.time)
        if not keep_rate:
            self._rtf_marks.clear()

    # --- the thread -----------------------------------------------------------------

    def start(self) -> None:
        """Start the loop's thread."""
        self._thread = threading.Thread(target=self._run, name="safetouch-live", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the thread (waits for it and for recordings being written)."""
        with self._wake:
            self._stop = True
            self._wake.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        for w in self._writers:
            w.join(timeout=60.0)

    def submit(self, command: Callable[[], None]) -> None:
        """Run ``command()`` in the loop's thread before its next cycle."""
        with self._wake:
            self._commands.append((time.perf_counter(), command))
            self._wake.notify_all()

    def _run_commands(self) -> None:
        while self._commands:
            stamp, command = self._commands.popleft()
            self.last_command_at = now = time.perf_counter()
            self.latencies.append(now - stamp)
            try:
                command()
            except SafetouchError as err:
                self.error = str(err)

    def _run(self) -> None:
        clock = time.perf_counter
        while True:
            with self._wake:
                if self._stop:
                    return
                ran = bool(self._commands)
            if ran:
                self._run_commands()
                self._publish(None, clock())
            if self.paused or self.error:
                with self._wake:
                    if not self._commands and not self._stop:
                        self._wake.wait(0.05)
                self._sync_clock()
                continue
            now = clock()
            due = self._sim0 + (now - self._wall0)
            t = float(self.sim.data.time)
            if t >= due:
                with self._wake:
                    if not self._commands and not self._stop:
                        self._wake.wait(min(t - due, 0.01))
                continue
            try:
                sample = self.sim.cycle()
            except SafetouchError as err:  # a MuJoCo warning: the run is not trustworthy
                self.error = str(err)
                self._publish(None, clock())
                continue
            now = clock()
            self._keep(sample)
            if due - float(self.sim.data.time) > MAX_LAG_S:
                self._lagging_until = now + 2.0
                self._sync_clock(keep_rate=True)
            if now - self._published >= 1.0 / FRAME_HZ:
                self._publish(sample, now)

    # --- what the app asks for (each runs in the loop's thread) ---------------------

    def press(
        self, cuff: str, p_link: FloatArray, direction: FloatArray, pointer: FloatArray
    ) -> None:
        """Press ``cuff`` where the pointer grabbed it, the link-frame point ``p_link``
        (m), pushing along the world direction ``direction`` (unit) towards the pointer
        at ``pointer`` (m, world): the force is the pointer's lead over the grabbed
        point (see :class:`~safetouch.live.hand.MouseHand`)."""

        def run() -> None:
            t = float(self.sim.data.time)
            if not self.hand.pressing:
                self.sim.press = (t, math.inf)
            self.hand.press(cuff, p_link, direction, pointer, t)

        self.submit(run)

    def release(self) -> None:
        """Let go of the cuff."""

        def run() -> None:
            self.released_at = time.perf_counter()
            self.hand.release()
            t = float(self.sim.data.time)
            let_go = self.hand.force / 100.0 + 0.3  # the slew to zero, then pulling back
            self.sim.press = (self.sim.press[0], t + let_go)

        self.submit(run)

    def set_target(self, position: FloatArray) -> None:
        """Move the goal to ``position`` (m, base frame)."""

        def run() -> None:
            self.sim.target_set = True
            self.sim.ctl.set_target(np.asarray(position, float))
            self.target = np.asarray(position, float)

        self.submit(run)

    def pause(self, paused: bool) -> None:
        """Pause (True) or continue (False)."""

        def run() -> None:
            self.paused = paused

        self.submit(run)

    def resume(self) -> None:
        """Ask the controller to resume after a protective stop."""
        self.submit(lambda: self.sim.ctl.resume())

    def reset(self, scenario: str | Scenario | None = None) -> None:
        """Start again (from ``scenario`` if given, else the current one); a recording
        under way is written first."""

        def run() -> None:
            self._finish_recording()
            self._load(self.base if scenario is None else scenario)

        self.submit(run)

    def record(self) -> None:
        """Start recording, or, while recording, stop and write the recording into a new
        folder under :attr:`out` (see :func:`~safetouch.live.record.write_live_run`)."""

        def run() -> None:
            if self._recorder is not None:
                self._finish_recording()
                return
            sim = self.sim
            self._recorder = CycleRecorder.of(sim, round(RECORD_MAX_S / sim.cfg.cycle.dt))
            self._record_from = (time.perf_counter(), dict(sim.wall), float(sim.data.time))

        self.submit(run)

    def _finish_recording(self) -> None:
        """Stop recording and write it (in a thread of its own); in the loop's thread."""
        from safetouch.live.record import next_folder, write_live_run

        rec, self._recorder = self._recorder, None
        if rec is None:
            return
        if rec.count == 0:
            self.record_note = "nothing recorded (the simulation did not run)"
            return
        wall0, split0, _ = self._record_from
        split = {k: v - split0.get(k, 0.0) for k, v in self.sim.wall.items()}
        recording = rec.recording(self.sim, time.perf_counter() - wall0, split)
        folder = next_folder(self.out, self.base.name)
        scenario, robot = self.scenario, self.robot
        target = self.target if self.sim.target_set else None
        self.record_note = f"writing {folder} …"

        def write() -> None:
            try:
                written = write_live_run(recording, scenario, robot, folder, target)
            except SafetouchError as err:
                self.record_note = f"⚠ recording not written: {err}"
                return
            self.written.append(written)
            self.record_note = f"wrote {folder}: " + ", ".join(
                sorted(p.name for p in written.values())
            )

        writer = threading.Thread(target=write, name="safetouch-live-record", daemon=True)
        self._writers.append(writer)
        writer.start()

    # --- publishing -----------------------------------------------------------------

    def _keep(self, sample: CycleSample) -> None:
        """Keep what the plots, the trail and a recording need of one cycle."""
        t = sample.t
        if t >= self._next_sample:
            self._next_sample = t + HISTORY_DT
            h = self._hist
            h["t"].append(t)
            h["arm_angle"].append(sample.arm_angle)
            h["skin"].append(np.array(sample.skin_force))
            clear = sample.clearance
            h["clearance"].append(float(np.min(clear)) if clear is not None else math.nan)
            self._trail.append(np.array(sample.hand))
        rec = self._recorder
        if rec is not None:
            rec.add_cycle(sample, self.sim.cuff_index)
            if rec.count >= rec.t.size:  # full: write what it holds
                self._finish_recording()

    def _publish(self, sample: CycleSample | None, now: float) -> None:
        sim, d = self.sim, self.sim.data
        self._published = now
        t = float(d.time)
        marks = self._rtf_marks
        marks.append((now, t))
        while len(marks) > 2 and now - marks[0][0] > 1.0:
            marks.popleft()
        span = marks[-1][0] - marks[0][0]
        rtf = (marks[-1][1] - marks[0][1]) / span if span > 0.2 else 0.0
        pad_force = self._pad_force
        pad_force[:] = 0.0
        for c in sim.contacts:
            pad_force[c.pad] += c.force
        hand = self.hand
        rec = self._recorder
        self.frame = Frame(
            t=t,
            xpos=d.xpos.copy(),
            xquat=d.xquat.copy(),
            geom_xpos=d.geom_xpos.copy(),
            geom_xmat=d.geom_xmat.copy(),
            pad_force=pad_force.copy(),
            arrows=self._arrows(),
            hand=d.site_xpos[sim._tool_site].copy(),
            trail=np.array(self._trail) if self._trail else np.zeros((0, 3)),
            mode=sim.ctl.mode,
            arm_angle=sim.ctl.arm_angle,
            rtf=rtf,
            lagging=now < self._lagging_until or (span > 0.5 and rtf < KEEP_UP),
            paused=self.paused,
            error=self.error,
            events=tuple((e.t, e.kind, e.reason) for e in sim.ctl.events),
            press=(hand.goal, hand.force) if hand.pressing else None,
            history=self._plot_history(now),
            latency_ms=1e3 * self.latencies[-1] if self.latencies else 0.0,
            elbow=self.robot.elbow(d.qpos[self._robot_qpos]),
            recording=None if rec is None else t - self._record_from[2],
            record_note=self.record_note,
        )
        self.frames += 1

    def _plot_history(self, now: float) -> dict[str, FloatArray]:
        """The plots' samples as arrays, rebuilt at most every :data:`HISTORY_EVERY_S`."""
        if now - self._history_at >= HISTORY_EVERY_S and self._hist["t"]:
            self._history_at = now
            self._history = {k: np.array(v) for k, v in self._hist.items()}
        return self._history

    def _arrows(self) -> FloatArray:
        sim = self.sim
        m, d = sim.model, sim.data
        robot = sim.contact_scan.is_robot
        f6 = np.zeros(6)
        out = []
        for i, (g1, g2) in enumerate(d.contact.geom.tolist()):
            if not (robot[g1] or robot[g2]) or sim.world.geom_partner[g2 if robot[g1] else g1] < 0:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            if f6[0] <= 0.1:
                continue
            normal = d.contact.frame[i][:3]
            # the contact normal points from geom1 to geom2: the force on the robot
            sign = 1.0 if robot[g2] else -1.0
            p = d.contact.pos[i]
            out.append((p - sign * normal * ARROW_M_PER_N * f6[0], p))
        return np.array(out, float).reshape(-1, 2, 3)
