"""What one control cycle knows: the measured inputs, checked and in the base frame.

:func:`invalid_input` refuses a cycle's inputs (NaN/inf, wrong shapes) before anything
uses them; :func:`sense` then expresses the contacts in the base frame from the measured
configuration and sorts them by their cuff's declared ``role`` (``robots/*.toml``,
``docs/robot-format.md``), so which cuff moves the elbow and which guides the hand is
data, not code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

import safetouch.jit
from safetouch.control.attractor import HandState
from safetouch.control.types import JointState, SkinInput
from safetouch.errors import SkinError
from safetouch.model import kinematics as kin
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot
from safetouch.skin.cuff import BaseContact, SkinContact

_KERNELS = "safetouch.control.power_force_limit_kernels"  # point_speed


@dataclass(eq=False)
class Cycle:
    """The inputs of one cycle, as every unit of the cycle sees them.

    Attributes:
        t: cycle time (s).
        q, qd: (n,) measured joint state (rad, rad/s), finite.
        skin: the skin input (stamp, contacts, faults).
        frames: (n, 4, 4) measured link frames T_base_link.
        contacts: every contact in the base frame.
        point_speeds: speed of the robot's surface at each contact (m/s).
        touching: role → the contacts of that role's cuffs at or above
            ``safety.release_force`` (roles: ``"elbow"``, ``"hand"``, ``"none"``).
        hand_prev, alpha_prev: the hand state and arm angle before this cycle's
            behaviours (what time scaling shrinks the step back towards).
        hand_driven: a hand behaviour has driven the hand this cycle; the ones after it
            (lower priority) leave the hand alone.
        tau: (n,) measured joint torques of the period that just ended (N·m, finite),
            or None without torque sensing.
        mass_matrix: (n, n) C-ordered M(q) of the controller's model at the measured q
            (kg·m²), computed once per cycle by the collision monitor's observer and
            shared with the speed limiter; None where no observer ran.
    """

    t: float
    q: FloatArray
    qd: FloatArray
    skin: SkinInput
    frames: FloatArray
    contacts: list[BaseContact]
    point_speeds: list[float]
    touching: dict[str, list[BaseContact]]
    hand_prev: HandState
    alpha_prev: float
    hand_driven: bool = field(default=False)
    tau: FloatArray | None = None
    mass_matrix: FloatArray | None = None


_SUM = np.add.reduce
"""A sum of finite numbers is finite; one NaN or ±inf is not (the cheapest finiteness
test of a small array: one ufunc call, no temporary)."""


def invalid_input(state: JointState, skin: SkinInput, t: float, dof: int) -> str | None:
    """Why this cycle's inputs cannot be used (a protective-stop reason), or None."""
    q = np.asarray(state.q, dtype=float)
    qd = np.asarray(state.qd, dtype=float)
    if q.shape != (dof,) or qd.shape != (dof,):
        return f"measured state has shapes {q.shape}, {qd.shape}, not ({dof},)"
    if not (math.isfinite(_SUM(q)) and math.isfinite(_SUM(qd))):
        return "measured joint state contains NaN or inf"
    if state.tau is not None:
        tau = np.asarray(state.tau, dtype=float)
        if tau.shape != (dof,):
            return f"measured joint torques have shape {tau.shape}, not ({dof},)"
        if not math.isfinite(_SUM(tau)):
            return "measured joint torques contain NaN or inf"
    if not math.isfinite(t) or not math.isfinite(skin.stamp):
        return "time or skin stamp is not finite"
    for c in skin.contacts:
        point, normal = np.asarray(c.point, float), np.asarray(c.normal, float)
        if not (
            math.isfinite(_SUM(point)) and math.isfinite(_SUM(normal)) and math.isfinite(c.force)
        ):
            return f"contact on {c.cuff} contains NaN or inf"
    return None


class Sensing:
    """Turns a checked cycle's inputs into a :class:`Cycle` (contacts in the base frame).

    Args:
        robot: the robot model; its cuffs' ``role`` sorts the contacts.
        release_force: contacts below this (N) touch nothing (``safety.release_force``).
    """

    def __init__(self, robot: Robot, release_force: float) -> None:
        self.robot = robot
        self.release_force = release_force
        self._link_index = {name: i for i, name in enumerate(robot.link_names)}
        self.roles: Mapping[str, str] = {c.name: c.role for c in robot.description.cuffs}
        self._axes = np.array(robot.chain.axes, dtype=float)  # writable: one kernel type
        safetouch.jit.warm_up(_KERNELS)
        self._k = safetouch.jit.kernels(_KERNELS)
        # Its arguments always have these types (the frames of ``fk_and_frames``, a
        # ``BaseContact``'s computed point, the checked q̇): the compiled entry point.
        n = robot.dof
        self._point_speed = safetouch.jit.entry_point(
            self._k.point_speed, np.zeros((n, 4, 4)), self._axes, 0, np.zeros(3), np.zeros(n)
        )

    def cycle(
        self, state: JointState, skin: SkinInput, t: float, hand: HandState, alpha: float
    ) -> Cycle:
        """The cycle's view of the inputs (already passed by :func:`invalid_input`).

        ``q`` and ``qd`` become C-contiguous float64 (the one layout the cycle's kernels
        are compiled for; a copy only if they were not)."""
        q = np.ascontiguousarray(state.q, dtype=float)
        qd = np.ascontiguousarray(state.qd, dtype=float)
        _, F = kin.fk_and_frames(self.robot.chain, q)
        contacts, speeds = self._base_contacts(skin.contacts, F, qd)
        touching: dict[str, list[BaseContact]] = {}
        for b in contacts:
            if b.contact.force >= self.release_force:
                role = self.roles.get(b.contact.cuff, "none")
                touching.setdefault(role, []).append(b)
        tau = None if state.tau is None else np.ascontiguousarray(state.tau, dtype=float)
        return Cycle(t, q, qd, skin, F, contacts, speeds, touching, hand, alpha, tau=tau)

    def _base_contacts(
        self, contacts: Sequence[SkinContact], F: FloatArray, qd: FloatArray
    ) -> tuple[list[BaseContact], list[float]]:
        """Contacts in the base frame and their surface-point speeds (m/s)."""
        out: list[BaseContact] = []
        speeds: list[float] = []
        if not contacts:
            return out, speeds
        speed = self._point_speed
        for c in contacts:
            i = self._link_index.get(c.link)
            if i is None:
                raise SkinError(
                    f"SkinContact.link = {c.link!r}: no such link on {self.robot.name} "
                    f"(cuff {c.cuff!r})"
                )
            b = c.in_base(F[i])
            # Velocity of the surface point: Σⱼ≤ᵢ (vⱼ + ωⱼ × p) q̇ⱼ = v_s + ω_s × p for the
            # link's spatial twist (v_s, ω_s) = Σⱼ≤ᵢ ξ'ⱼ q̇ⱼ (compiled, from the frames).
            out.append(b)
            speeds.append(float(speed(F, self._axes, i, b.point, qd)))
        return out, speeds
