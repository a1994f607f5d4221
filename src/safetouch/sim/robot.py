"""The simulated robot: MuJoCo joints driven to the controller's commands.

:class:`MujocoRobot` is a :class:`~safetouch.control.RobotInterface`. Each physics step it
applies a computed-torque PD law towards the command, interpolated within the control
period, ``τ = M(q)[q̈_ff + ω²(q_ref − q) + 2ζω(q̇_ref − q̇)]`` with ``q_ref = q_cmd +
q̇_cmd·(t − t_cmd)`` and q̈_ff the commanded velocity's change per period, saturated at the
motors' effort limit; gravity is compensated by the bodies' ``gravcomp``. ω = 120 rad/s
makes a stiff, position-controlled arm like CORA's geared modules. Contacts (a person,
an obstacle) push the arm against that impedance.
"""

from __future__ import annotations

import mujoco
import numpy as np

from safetouch.control.types import JointCommand, JointState
from safetouch.sim.world import EFFORT, World


class MujocoRobot:
    """The robot in a MuJoCo world, tracking joint commands.

    Args:
        world: the compiled world.
        data: its ``MjData``.
        omega: servo bandwidth ω (rad/s).
        zeta: damping ratio ζ.
    """

    def __init__(
        self, world: World, data: mujoco.MjData, omega: float = 120.0, zeta: float = 1.0
    ) -> None:
        self.world = world
        self.data = data
        self.kp = omega * omega
        self.kd = 2.0 * zeta * omega
        self._cmd: JointCommand | None = None
        self._acc = np.zeros(len(world.robot_dof))
        self._dof = _as_index(world.robot_dof)
        self._qpos = _as_index(world.robot_qpos)
        self._act = _as_index(world.robot_act)
        self._acc_full = np.zeros(world.model.nv)
        self._tau_full = np.zeros(world.model.nv)

    def read_state(self) -> JointState:
        """Measured joint positions and velocities now."""
        d = self.data
        return JointState(float(d.time), d.qpos[self._qpos].copy(), d.qvel[self._dof].copy())

    def send(self, command: JointCommand) -> None:
        """Track ``command`` from now on (its velocity change is fed forward)."""
        if self._cmd is not None and command.t > self._cmd.t:
            self._acc = (command.qd - self._cmd.qd) / (command.t - self._cmd.t)
        self._cmd = command

    def apply(self) -> None:
        """Set the motor torques for the next physics step (call before ``mj_step``)."""
        d, m = self.data, self.world.model
        if self._cmd is None:
            d.ctrl[self._act] = 0.0
            return
        c = self._cmd
        q = d.qpos[self._qpos]
        qd = d.qvel[self._dof]
        q_ref = c.q + c.qd * (d.time - c.t)
        # M[dof, dof] @ acc is (M @ a)[dof] for a = acc on the robot's dofs, 0 elsewhere.
        self._acc_full[self._dof] = self._acc + self.kp * (q_ref - q) + self.kd * (c.qd - qd)
        mujoco.mj_mulM(m, d, self._tau_full, self._acc_full)
        d.ctrl[self._act] = np.clip(self._tau_full[self._dof], -EFFORT, EFFORT)


def _as_index(ids: np.ndarray) -> slice | np.ndarray:
    """A contiguous run of addresses as a slice (views, no gather), else the array."""
    ids = np.asarray(ids, dtype=int)
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return ids
