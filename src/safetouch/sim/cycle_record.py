"""A run's record, cycle by cycle: :class:`CycleSample` (what one control cycle of a
:class:`~safetouch.sim.runner.Simulation` produced) and :class:`CycleRecorder` (the
preallocated rows they are copied into, one compiled call a cycle, and the
:class:`~safetouch.sim.recording.Recording` they become)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from safetouch import jit
from safetouch.model.lie import FloatArray
from safetouch.sim.recording import Recording
from safetouch.skin.cuff import SkinContact

if TYPE_CHECKING:
    from safetouch.sim.runner import Simulation

RECORDER_KERNELS = "safetouch.sim.recorder_kernels"
"""The recorder's kernel module (:class:`~safetouch.sim.runner.Simulation` loads it)."""


def _array_or_none(value: object) -> FloatArray | None:
    """``value`` as a 1-D float array, or None (missing, callable-less or not numeric)."""
    if value is None:
        return None
    as_array = getattr(value, "as_array", None)
    if callable(as_array):
        value = as_array()
    try:
        out = np.asarray(value, float).ravel()
    except (TypeError, ValueError):
        return None
    return out if out.size else None


def _residuals(ctl: object) -> tuple[FloatArray | None, FloatArray | None]:
    """The controller's collision residuals r (n,) N·m and thresholds (n,) N·m, if it
    exposes them (``ctl.status.residual`` / ``.residual_threshold``, or a monitor's
    ``residual`` and ``thresholds``); read with ``getattr`` so that a controller without a
    collision monitor gives (None, None)."""
    status = getattr(ctl, "status", None)
    if callable(status):
        status = status()
    r = _array_or_none(getattr(status, "residual", None))
    th = _array_or_none(getattr(status, "residual_threshold", None))
    for name in ("collision_monitor", "monitor", "collision"):
        mon = getattr(ctl, name, None)
        if mon is None:
            continue
        if r is None:
            r = _array_or_none(getattr(mon, "residual", None))
        if th is None:
            for key in ("residual_threshold", "thresholds", "threshold"):
                th = _array_or_none(getattr(mon, key, None))
                if th is not None:
                    break
    return r, th


class CycleRecorder:
    """The per-cycle samples of a run, preallocated: row ``k`` is control cycle ``k``.

    Shapes (C cycles): ``t`` (C,) s; ``q``, ``q_cmd`` (C, n) rad; ``hand`` (C, 3) m;
    ``arm_angle`` (C,) rad; ``skin_force`` (C, cuffs) N; ``contact_force`` (C,) N;
    ``clearance`` (C, obstacles) m; ``human`` (C, 3) m (NaN: no person); ``mode`` one
    string per cycle; ``qpos`` (C, nq); ``mocap`` (C, nmocap, 3) m; ``body_force``
    (C, partners) N; ``unplanned`` (C,) bool; ``residual`` (C, n) N·m (NaN: none);
    ``qd``, ``qd_cmd`` (C, n) rad/s; ``tau`` (C, n) N·m (NaN: none); ``contacts`` one
    row ``[cycle, cuff, point (3), force (3), pad]`` per skin contact (link frame, m, N).
    """

    @classmethod
    def of(cls, sim: Simulation, cycles: int) -> CycleRecorder:
        """A recorder of ``cycles`` cycles for the simulation ``sim`` (its robot's joints
        and cuffs, its world's obstacles, partners, qpos and mocap bodies)."""
        robot, world, m = sim.robot, sim.world, sim.model
        return cls(
            cycles,
            robot.dof,
            len(robot.description.cuffs),
            len(world.obstacle_geoms),
            m.nq,
            m.nmocap,
            len(world.partners),
        )

    def __init__(
        self,
        cycles: int,
        dof: int,
        cuffs: int,
        obstacles: int,
        nq: int,
        nmocap: int,
        partners: int = 0,
    ) -> None:
        self.count = 0
        self.t = np.zeros(cycles)
        self.q = np.zeros((cycles, dof))
        self.q_cmd = np.zeros((cycles, dof))
        self.hand = np.zeros((cycles, 3))
        self.arm_angle = np.zeros(cycles)
        self.skin_force = np.zeros((cycles, cuffs))
        self.contact_force = np.zeros(cycles)
        self.clearance = np.zeros((cycles, obstacles))
        self.human = np.full((cycles, 3), np.nan)
        self.mode: list[str] = []
        self.qpos = np.zeros((cycles, nq))
        self.mocap = np.zeros((cycles, nmocap, 3))
        self.body_force = np.zeros((cycles, partners))
        self.unplanned = np.zeros(cycles, bool)
        self.residual = np.full((cycles, dof), np.nan)
        self.has_residual = False
        self.threshold: FloatArray | None = None
        self.qd = np.zeros((cycles, dof))
        self.tau = np.full((cycles, dof), np.nan)
        self.qd_cmd = np.zeros((cycles, dof))
        self.contacts: list[list[float]] = []
        # add_cycle's destinations (rows of the arrays above, in record_row's order) and
        # what a missing part leaves in its row (the arrays' initial values)
        self._rows = (
            self.q, self.q_cmd, self.hand, self.skin_force, self.clearance, self.human,
            self.qpos, self.mocap.reshape(cycles, nmocap * 3), self.body_force,
            self.residual, self.qd, self.tau, self.qd_cmd,
        )  # fmt: skip
        self._columns = (self.t, self.arm_angle, self.contact_force)
        self._none = {
            "clearance": np.zeros(obstacles),
            "human": np.full(3, np.nan),
            "body_force": np.zeros(partners),
            "residual": np.full(dof, np.nan),
            "tau": np.full(dof, np.nan),
        }
        self._residual_shape = (dof,)
        jit.warm_up(RECORDER_KERNELS)
        from numba.core.errors import NumbaError  # numba is loaded by now (the warm-up)

        # numba's dispatcher, not an entry point: parts of a type the warm-up did not
        # compile for (a hardware robot's state) take the row-by-row copy (_copy_rows),
        # decided at the first cycle so that no compile lands inside the loop
        self._record_row: Callable[..., None] | None = jit.kernels(RECORDER_KERNELS).record_row
        self._kernel_errors = (NumbaError,)

    def add_cycle(self, sample: CycleSample, cuff_index: dict[str, int]) -> None:
        """Record one cycle of a :class:`Simulation` (arrays are copied into row k in one
        compiled call, :func:`~safetouch.sim.recorder_kernels.record_row`; the fields are
        read straight off the sample, no per-cycle dict).

        Raises:
            IndexError: the recorder is full (it holds as many cycles as it was made for).
        """
        k = self.count
        if k >= len(self.t):
            raise IndexError(f"the recorder is full ({len(self.t)} cycles)")
        none = self._none
        if sample.contacts:
            self.add_contacts(sample.contacts, cuff_index)
        residual, threshold = sample.residual, sample.threshold
        if residual is not None and residual.shape == self._residual_shape:
            self.has_residual = True
        else:
            residual = none["residual"]
        if (
            self.threshold is None
            and threshold is not None
            and threshold.shape == self._residual_shape
        ):
            self.threshold = threshold.copy()
        clearance, human, body_force, tau = (
            sample.clearance,
            sample.human,
            sample.body_force,
            sample.tau,
        )
        parts = (
            sample.q,
            sample.q_cmd,
            sample.hand,
            sample.skin_force,
            none["clearance"] if clearance is None else clearance,
            none["human"] if human is None else human,
            sample.qpos,
            sample.mocap.reshape(-1),
            none["body_force"] if body_force is None else body_force,
            residual,
            sample.qd,
            none["tau"] if tau is None else tau,
            sample.qd_cmd,
        )
        scalars = (sample.t, sample.arm_angle, sample.contact_force)
        record_row = self._record_row
        if record_row is not None and k == 0:  # parts of other types (a hardware robot's
            # state) would compile a signature inside the loop: row by row instead
            if not jit.has_code_for(record_row, k, self._rows, parts, self._columns, *scalars):
                record_row = self._record_row = None
        if record_row is not None:
            try:
                record_row(k, self._rows, parts, self._columns, *scalars)
            except self._kernel_errors:  # parts numba cannot compile for: row by row
                self._record_row = None
                self._copy_rows(k, parts, scalars)
        else:
            self._copy_rows(k, parts, scalars)
        self.unplanned[k] = sample.unplanned
        self.mode.append(sample.mode)
        self.count = k + 1

    def _copy_rows(
        self, k: int, parts: tuple[FloatArray, ...], scalars: tuple[float, float, float]
    ) -> None:
        """What :func:`~safetouch.sim.recorder_kernels.record_row` does, one numpy row
        assignment per part (for parts of types the kernel is not compiled for)."""
        for row, part in zip(self._rows, parts, strict=True):
            row[k] = part
        for column, x in zip(self._columns, scalars, strict=True):
            column[k] = x

    def add_contacts(self, contacts: Sequence[SkinContact], cuff_index: dict[str, int]) -> None:
        """Record the skin contacts of the cycle :meth:`add_cycle` records next."""
        k = float(self.count)
        for c in contacts:
            px, py, pz = c.point.tolist()
            nx, ny, nz = c.normal.tolist()
            f = c.force  # the force vector force·normal (SkinContact.force_vector), by element
            self.contacts.append([k, cuff_index[c.cuff], px, py, pz, f * nx, f * ny, f * nz, c.pad])

    def recording(
        self, sim: Simulation, wall: float, split: dict[str, float], snapshots: int = 4
    ) -> Recording:
        """The cycles recorded so far as the :class:`Recording` of ``sim``'s run.

        Args:
            sim: the simulation the cycles came from (robot, world, scenario, events).
            wall: wall time the cycles took (s); ``split`` the part of it per stage
                (:attr:`Simulation.wall`, s), "other" is added.
            snapshots: number of evenly spread storyboard frames to mark.
        """
        robot, world, scenario = sim.robot, sim.world, sim.scenario
        split = dict(split)
        split["other"] = max(wall - sum(split.values()), 0.0)
        T = self.count
        picks = tuple(round(x) for x in np.linspace(0, T - 1, snapshots)) if T else ()
        return Recording(
            scenario=scenario.name,
            dt=sim.cfg.cycle.dt,
            t=self.t[:T],
            q=self.q[:T],
            q_cmd=self.q_cmd[:T],
            hand=self.hand[:T],
            arm_angle=self.arm_angle[:T],
            skin_force=self.skin_force[:T],
            contact_force=self.contact_force[:T],
            clearance=self.clearance[:T],
            human=self.human[:T],
            mode=np.array(self.mode),
            lower=robot.lower.copy(),
            upper=robot.upper.copy(),
            joint_names=tuple(robot.joint_names),
            cuff_names=tuple(sim.cuff_index),
            obstacles=scenario.obstacles,
            target=None if scenario.target is None else np.asarray(scenario.target, float),
            events=tuple({"t": e.t, "kind": e.kind, "reason": e.reason} for e in sim.ctl.events),
            wall_time_s=wall,
            wall_split_s=split,
            snapshots=picks,
            mjcf=world.xml,
            qpos=self.qpos[:T],
            mocap=self.mocap[:T],
            contact_bodies=world.partners,
            body_contact_force=self.body_force[:T],
            unplanned_contact=self.unplanned[:T],
            residual=self.residual[:T] if self.has_residual else None,
            residual_threshold=self.threshold,
            qd=self.qd[:T],
            tau=self.tau[:T],
            qd_cmd=self.qd_cmd[:T],
            skin_contacts=np.array(self.contacts, float).reshape(-1, 9),
        )


class CycleSample(NamedTuple):
    """What one control cycle of a :class:`Simulation` produced (the recorder's row).

    ``t`` s at the cycle's start; ``q``, ``q_cmd`` (n,) rad; ``hand`` (3,) m;
    ``arm_angle`` rad; ``skin_force`` (cuffs,) N; ``contact_force`` N (peak normal force
    on the robot); ``clearance`` (obstacles,) m or None; ``human`` (3,) m or None;
    ``mode``; ``qpos`` (nq,); ``mocap`` (nmocap, 3) m; ``body_force`` (partners,) N;
    ``unplanned``; ``residual``, ``threshold`` (n,) N·m or None; ``qd``, ``qd_cmd`` (n,)
    rad/s; ``tau`` (n,) N·m or None; ``contacts`` the cycle's skin contacts. Arrays may be views
    into MuJoCo's data: copy what you keep.
    """

    t: float
    q: FloatArray
    q_cmd: FloatArray
    hand: FloatArray
    arm_angle: float
    skin_force: FloatArray
    contact_force: float
    clearance: FloatArray | None
    human: FloatArray | None
    mode: str
    qpos: FloatArray
    mocap: FloatArray
    body_force: FloatArray | None
    unplanned: bool
    residual: FloatArray | None
    threshold: FloatArray | None
    qd: FloatArray
    tau: FloatArray | None
    qd_cmd: FloatArray
    contacts: Sequence[SkinContact]
