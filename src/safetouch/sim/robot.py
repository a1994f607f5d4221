"""The simulated robot: MuJoCo joints driven to the controller's commands.

:class:`MujocoRobot` is a :class:`~safetouch.control.RobotInterface`. Each physics step it
applies a computed-torque PD law towards the command, interpolated within the control
period, ``τ = M(q)[q̈_ff + ω²(q_ref − q) + 2ζω(q̇_ref − q̇)]`` with ``q_ref = q_cmd +
q̇_cmd·(t − t_cmd)`` and q̈_ff the commanded velocity's change per period, saturated at the
motors' effort limit; gravity is compensated by the bodies' ``gravcomp``. ω = 120 rad/s
makes a stiff, position-controlled arm like CORA's geared modules. Contacts (a person,
an obstacle) push the arm against that impedance.

**Joint torques.** :meth:`MujocoRobot.read_state` reports ``tau`` as a joint-torque
sensor would: what the motors applied over the control period that just ended — the
actuator torque (``qfrc_actuator``) plus the gravity compensation (``qfrc_gravcomp``) of
the robot's dofs, averaged over that period's physics steps — plus seeded Gaussian
sensor noise (``torque_noise``, N·m). The joints' viscous damping (the MJCF's
``damping``) and a small seeded Coulomb friction (``frictionloss``, set on the robot's
dofs at construction) act in the physics but are *not* in ``tau``: they are the
unmodelled joint friction the collision thresholds must absorb.
"""

from __future__ import annotations

import mujoco
import numpy as np

from safetouch import jit
from safetouch.control.types import JointCommand, JointState
from safetouch.errors import ConfigError
from safetouch.sim.world import EFFORT, World

_KERNELS = "safetouch.sim.servo_kernels"

NOISE_BLOCK = 512
"""Reads of the torque sensor whose noise :class:`MujocoRobot` draws at once."""


class MujocoRobot:
    """The robot in a MuJoCo world, tracking joint commands.

    Args:
        world: the compiled world.
        data: its ``MjData``.
        omega: servo bandwidth ω (rad/s).
        zeta: damping ratio ζ.
        seed: seed of the torque-sensor noise and of the joint friction.
        torque_noise: standard deviation of the torque-sensor noise (N·m), ≥ 0.
        frictionloss: mean Coulomb friction of a robot joint (N·m), ≥ 0; each joint gets
            it × U(0.5, 1.5) (written into ``world.model.dof_frictionloss``).
    """

    def __init__(
        self,
        world: World,
        data: mujoco.MjData,
        omega: float = 120.0,
        zeta: float = 1.0,
        seed: int = 0,
        torque_noise: float = 0.05,
        frictionloss: float = 0.1,
    ) -> None:
        if not (torque_noise >= 0.0 and frictionloss >= 0.0):
            raise ConfigError(
                f"torque_noise = {torque_noise}, frictionloss = {frictionloss}: must be ≥ 0 (N·m)"
            )
        self.world = world
        self.data = data
        # Python floats: the servo kernel's entry point takes exactly those (an int omega)
        self.kp = float(omega) * float(omega)
        self.kd = 2.0 * float(zeta) * float(omega)
        self._cmd: JointCommand | None = None
        self._acc = np.zeros(len(world.robot_dof))
        self._dof = _as_index(world.robot_dof)
        self._qpos = _as_index(world.robot_qpos)
        self._act = _as_index(world.robot_act)
        self._acc_full = np.zeros(world.model.nv)
        self._tau_full = np.zeros(world.model.nv)
        self._rng = np.random.default_rng(seed)
        self._torque_noise = float(torque_noise)
        n = len(world.robot_dof)
        world.model.dof_frictionloss[world.robot_dof] = frictionloss * self._rng.uniform(
            0.5, 1.5, size=n
        )
        # Torque of the physics steps since the last read_state (see _accumulate): the
        # sum (n,) N·m, and [time of the last step added (s), steps added]
        self._tau_sum = np.zeros(n)
        self._tau_clock = np.array([-np.inf, 0.0])
        self._tau_last = np.zeros(n)
        # MjData's arrays, fetched once (each attribute read builds a numpy wrapper), the
        # addresses as int64 arrays, the command's own copies and the scratch of apply
        self._d_qpos, self._d_qvel, self._d_ctrl = data.qpos, data.qvel, data.ctrl
        self._d_qfrc = (data.qfrc_actuator, data.qfrc_gravcomp)
        self._dof_adr = np.ascontiguousarray(world.robot_dof, dtype=np.int64)
        self._qpos_adr = np.ascontiguousarray(world.robot_qpos, dtype=np.int64)
        self._act_adr = np.ascontiguousarray(world.robot_act, dtype=np.int64)
        self._cmd_q = np.zeros(n)
        self._cmd_qd = np.zeros(n)
        self._cmd_t = 0.0
        jit.warm_up(_KERNELS)
        k = jit.kernels(_KERNELS)
        # their arguments always have the example's types (the arrays above, MjData's
        # float64 vectors, Python floats): the compiled entry points skip numba's dispatch
        servo_error, saturate, mean_torque, accumulate = k.example()
        self._servo_error = jit.entry_point(k.servo_error, *servo_error)
        self._saturate = jit.entry_point(k.saturate, *saturate)
        self._mean_torque = jit.entry_point(k.mean_torque, *mean_torque)
        self._accumulate_into = jit.entry_point(k.accumulate, *accumulate)
        # the torque sum (servo_kernels.Torques) and the arguments after the times: the
        # same arrays every step
        self._torques = (*self._d_qfrc, self._dof_adr, self._tau_sum, self._tau_clock)
        self._servo_args = (
            self._cmd_q, self._cmd_qd, self._acc, self.kp, self.kd, self._d_qpos,
            self._d_qvel, self._qpos_adr, self._torques, self._acc_full,
        )  # fmt: skip
        self._saturate_args = (self._tau_full, self._dof_adr, EFFORT, self._act_adr, self._d_ctrl)
        self._mul_m_args = (world.model, data, self._tau_full, self._acc_full)
        self._mean_args = (self._torques, self._tau_last)
        # the sensor noise of NOISE_BLOCK reads drawn at once: the same numbers as one
        # draw per read (the generator fills a block in order; nothing else draws from it)
        self._noise = np.zeros((0, n))
        self._noise_next = 0

    @property
    def torque_noise(self) -> float:
        """Standard deviation of the torque-sensor noise (N·m), fixed at construction."""
        return self._torque_noise

    def _accumulate(self) -> None:
        """Add the torque of the physics step that ended at ``data.time`` (once;
        :func:`~safetouch.sim.servo_kernels.accumulate`).

        After ``mj_step`` (and after the initial ``mj_forward``), ``qfrc_actuator`` and
        ``qfrc_gravcomp`` are the values computed at the start of that step: the torque
        that acted over it.
        """
        self._accumulate_into(float(self.data.time), self._torques)

    def read_state(self) -> JointState:
        """Measured joint positions, velocities now and the torques of the last period.

        ``tau`` (N·m): the mean motor + gravity-compensation torque over the physics
        steps since the previous call, plus sensor noise (the last value again if no
        step was taken since).
        """
        t = float(self.data.time)
        self._mean_torque(t, *self._mean_args)
        i = self._noise_next
        if i == len(self._noise):
            n = len(self._tau_last)
            self._noise = self._rng.normal(0.0, self._torque_noise, size=(NOISE_BLOCK, n))
            i = 0
        self._noise_next = i + 1
        tau = self._tau_last + self._noise[i]
        return JointState(t, self._d_qpos[self._qpos].copy(), self._d_qvel[self._dof].copy(), tau)

    def send(self, command: JointCommand) -> None:
        """Track ``command`` from now on (its velocity change is fed forward).

        Raises:
            ConfigError: the command's q or q̇ is not one value per robot joint.
        """
        q, qd, shape = command.q, command.qd, self._cmd_q.shape
        if getattr(q, "shape", None) != shape or getattr(qd, "shape", None) != shape:
            raise ConfigError(
                f"joint command of shapes {np.shape(q)}, {np.shape(qd)}: the robot has "
                f"{shape[0]} joints"
            )
        if self._cmd is not None and command.t > self._cmd_t:
            np.subtract(qd, self._cmd_qd, out=self._acc)
            np.divide(self._acc, command.t - self._cmd_t, out=self._acc)
        self._cmd_q[:] = q
        self._cmd_qd[:] = qd
        self._cmd_t = float(command.t)
        self._cmd = command

    def apply(self) -> None:
        """Set the motor torques for the next physics step (call before ``mj_step``):
        :func:`~safetouch.sim.servo_kernels.servo_error`, ``mj_mulM``,
        :func:`~safetouch.sim.servo_kernels.saturate`."""
        d = self.data
        c = self._cmd
        if c is None:
            self._accumulate()
            self._d_ctrl[self._act] = 0.0
            return
        # a = q̈_ff + ω²(q_cmd + q̇_cmd·(t − t_cmd) − q) + 2ζω(q̇_cmd − q̇) on the robot's dofs
        self._servo_error(float(d.time), self._cmd_t, *self._servo_args)
        # M[dof, dof] @ a is (M @ a)[dof] for a = acc on the robot's dofs, 0 elsewhere.
        mujoco.mj_mulM(*self._mul_m_args)
        # τ = clip(M a, −τ_max, τ_max) into the motors' ctrl
        self._saturate(*self._saturate_args)


def _as_index(ids: np.ndarray) -> slice | np.ndarray:
    """A contiguous run of addresses as a slice (views, no gather), else the array."""
    ids = np.asarray(ids, dtype=int)
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return ids
