"""What one control cycle knows: the measured inputs, checked and in the base frame.

:func:`invalid_input` says why a cycle's inputs (NaN/inf, wrong shapes) cannot be used;
:class:`Sensing` runs its tests (most inside its compiled call), expresses the contacts
in the base frame from the measured configuration and sorts them by their cuff's
declared ``role`` (``robots/*.toml``, ``docs/robot-format.md``), so which cuff moves the
elbow and which guides the hand is data, not code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

import safetouch.jit
from safetouch.control.attractor import HandState
from safetouch.control.types import JointState, SkinInput
from safetouch.errors import SkinError
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot
from safetouch.skin.cuff import SkinContact

_KERNELS = "safetouch.control.cycle_kernels"

IntArray = npt.NDArray[np.int64]


@dataclass(eq=False, slots=True)
class Cycle:
    """The inputs of one cycle, as every unit of the cycle sees them.

    The k skin contacts are arrays in the base frame, row c for ``contacts[c]``
    (computed in one compiled call, :mod:`~safetouch.control.cycle_kernels`). The
    frames and the contacts' arrays are :class:`Sensing`'s buffers, valid for this cycle:
    the next cycle overwrites them (copy what must outlive it).

    Attributes:
        t: cycle time (s).
        q, qd: (n,) measured joint state (rad, rad/s), finite.
        skin: the skin input (stamp, contacts, faults).
        frames: (n, 4, 4) measured link frames T_base_link.
        contacts: the skin's contacts (link frame), ``skin.contacts``.
        links: (k,) int64 link index of each contact.
        points: (k, 3) contact points in the base frame (m).
        normals: (k, 3) unit inward normals in the base frame.
        force_vectors: (k, 3) contact forces ``force · normal`` in the base frame (N).
        point_speeds: (k,) speed of the robot's surface at each contact (m/s).
        touching: role → indices (int64) of the contacts of that role's cuffs at or
            above ``safety.release_force`` (roles: ``"elbow"``, ``"hand"``, ``"none"``).
        skin_torque: (n,) Σ J_cᵀ f over the contacts: the joint torque the skin
            explains (N·m).
        skin_tangential: (n,) Σ F |J_c,j ⊥ n|: the largest torque a force of each
            contact's size across its normal (which the skin cannot read) would put on
            each joint (N·m).
        tracking_error: max_j |q_j − q_cmd,j| against the last command (rad).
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
    contacts: tuple[SkinContact, ...]
    links: IntArray
    points: FloatArray
    normals: FloatArray
    force_vectors: FloatArray
    point_speeds: FloatArray
    touching: dict[str, IntArray]
    skin_torque: FloatArray
    skin_tangential: FloatArray
    tracking_error: float
    hand_prev: HandState
    alpha_prev: float
    hand_driven: bool = field(default=False)
    tau: FloatArray | None = None
    mass_matrix: FloatArray | None = None

    _rows: dict[str, slice] = field(default_factory=dict, repr=False)
    """role → the rows of ``touching[role]`` as a slice, where they are consecutive."""

    def pushes(self, role: str) -> IntArray:
        """Indices of the contacts of ``role``'s cuffs at or above the release force."""
        return self.touching.get(role, _NONE)

    def push_arrays(self, role: str) -> tuple[FloatArray, FloatArray]:
        """The base-frame points and force vectors (each (m, 3) C-ordered, m and N) of
        :meth:`pushes` (views where the rows are consecutive; do not modify them)."""
        rows = self._rows.get(role)
        if rows is not None:
            return self.points[rows], self.force_vectors[rows]
        ix = self.touching.get(role)
        if ix is None:
            return _EMPTY3, _EMPTY3
        return self.points[ix], self.force_vectors[ix]


_TOUCHING_PATTERNS = 256
"""The most patterns of pressed roles :class:`Sensing` keeps (there are 4^k for k contacts)."""

_NONE = np.zeros(0, dtype=np.int64)  # writable, as every index array the kernels take
_EMPTY = np.zeros(0)
_EMPTY3 = np.zeros((0, 3))


def _finite(a: FloatArray) -> bool:
    """Whether every value of a 1-D array is finite: a sum of finite numbers is finite,
    one NaN or ±inf is not (the cheapest test of a handful of values: the sum of a
    Python list, no ufunc call)."""
    return math.isfinite(sum(a.tolist()))


def invalid_input(state: JointState, skin: SkinInput, t: float, dof: int) -> str | None:
    """Why this cycle's inputs cannot be used (a protective-stop reason), or None."""
    q = np.asarray(state.q, dtype=float)
    qd = np.asarray(state.qd, dtype=float)
    if q.shape != (dof,) or qd.shape != (dof,):
        return f"measured state has shapes {q.shape}, {qd.shape}, not ({dof},)"
    if not (_finite(q) and _finite(qd)):
        return "measured joint state contains NaN or inf"
    if state.tau is not None:
        tau = np.asarray(state.tau, dtype=float)
        if tau.shape != (dof,):
            return f"measured joint torques have shape {tau.shape}, not ({dof},)"
        if not _finite(tau):
            return "measured joint torques contain NaN or inf"
    if not math.isfinite(t) or not math.isfinite(skin.stamp):
        return "time or skin stamp is not finite"
    for c in skin.contacts:
        # one sum per contact: finite values sum to a finite number, a NaN or ±inf not
        values = np.asarray(c.point, float).ravel().tolist()
        values += np.asarray(c.normal, float).ravel().tolist()
        if not math.isfinite(sum(values, c.force)):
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
        self._dof = n = robot.dof
        c = robot.chain
        self._chain = (c.B_first, c.C_next_T, c.C_tool_T, c.C_link_T)
        self._tool = np.empty((4, 4))
        self._F = np.empty((robot.dof, 4, 4))  # the link frames, overwritten every cycle
        self._buffers: dict[int, _ContactBuffers] = {}  # k contacts → the cycle's arrays
        # the contacts' roles (None: below the release force) → touching, rows
        self._touching: dict[
            tuple[str | None, ...], tuple[dict[str, IntArray], dict[str, slice]]
        ] = {}
        self._zero = np.zeros(n)  # τ_skin of an untouched cycle (writable: one kernel type)
        safetouch.jit.warm_up(_KERNELS)
        k = safetouch.jit.kernels(_KERNELS)
        # Their arguments always have these types (the checked q, q̇ and the command as
        # C-ordered float64, the chain's read-only constants, fresh arrays): the compiled
        # entry points (``safetouch.jit.entry_point``) skip numba's dispatch.
        z, e = np.zeros(n), np.zeros((1, 3))
        self._frames = safetouch.jit.entry_point(
            k.frames_into, z, z, z, self._chain, np.empty((4, 4)), np.empty((n, 4, 4))
        )
        self._sense = safetouch.jit.entry_point(
            k.sense_into, (z, z, z, self._chain, np.empty((4, 4)), np.empty((n, 4, 4))),
            self._axes, np.zeros(1, dtype=np.int64), e, e.copy(), np.zeros(1), e.copy(),
            e.copy(), e.copy(), np.zeros(1), z.copy(), z.copy(),
        )  # fmt: skip

    def cycle(
        self,
        state: JointState,
        skin: SkinInput,
        t: float,
        hand: HandState,
        alpha: float,
        q_cmd: FloatArray,
    ) -> Cycle | None:
        """The cycle's view of the inputs, or None where :func:`invalid_input` refuses
        them (it gives the reason); ``q_cmd`` (n,) C-ordered float64 is the last command
        (for the tracking error).

        ``q`` and ``qd`` become C-contiguous float64 (the one layout the cycle's kernels
        are compiled for; a copy only if they were not). Their shapes, the torques, the
        time and the stamp are checked here; in one compiled call
        (:func:`~safetouch.control.cycle_kernels.sense_into`): the finiteness of q, q̇
        and the contacts (``invalid_input``'s sums), the link frames T_i of ``q``, the
        tracking error, and the k contacts in the base frame, p = R_i p_link + o_i and
        n = R_i n_link (``SkinContact.in_base``'s arithmetic, bit for bit), their force
        vectors, the speed of the arm's surface under each — Σⱼ≤ᵢ (vⱼ + ωⱼ × p) q̇ⱼ, the
        link's spatial twist at the point — and the skin's joint torque Σ J_cᵀ f.

        Raises:
            SkinError: a contact on a link the robot does not have (inputs otherwise
                valid).
        """
        q = np.ascontiguousarray(state.q, dtype=float)
        qd = np.ascontiguousarray(state.qd, dtype=float)
        n = self._dof
        if (
            q.shape != (n,)
            or qd.shape != (n,)
            or not (math.isfinite(t) and math.isfinite(skin.stamp))
        ):
            return None
        tau = None
        if state.tau is not None:
            tau = np.ascontiguousarray(state.tau, dtype=float)
            if tau.shape != (n,) or not _finite(tau):
                return None
        F = self._F
        contacts = skin.contacts
        k = len(contacts)
        if not k:
            err = float(self._frames(q, qd, q_cmd, self._chain, self._tool, F))
            if err != err and invalid_input(state, skin, t, n) is not None:  # NaN
                return None
            e, z = _EMPTY3, self._zero
            return Cycle(
                t, q, qd, skin, F, contacts, _NONE, e, e, e, _EMPTY, {}, z, z, err, hand,
                alpha, tau=tau,
            )  # fmt: skip
        bufs = self._buffers.get(k)
        if bufs is None:
            bufs = self._buffers[k] = _ContactBuffers.of(k, n)
        index, roles, release = self._link_index, self.roles, self.release_force
        links, forces = bufs.links, bufs.forces
        point_rows, normal_rows = bufs.point_rows, bufs.normal_rows
        pressed: list[str | None] = []
        # one pass over the contacts (an element or row at a time: cheaper for a few
        # contacts than building arrays from lists of arrays)
        try:
            for m, c in enumerate(contacts):
                i = index.get(c.link)
                if i is None:
                    raise SkinError(
                        f"SkinContact.link = {c.link!r}: no such link on {self.robot.name} "
                        f"(cuff {c.cuff!r})"
                    )
                links[m] = i
                f = c.force
                forces[m] = f
                point_rows[m][...] = c.point  # (into a row view: cheaper than [m] = )
                normal_rows[m][...] = c.normal
                pressed.append(roles.get(c.cuff, "none") if f >= release else None)
        except (SkinError, ValueError, TypeError):
            if invalid_input(state, skin, t, n) is not None:  # a NaN comes first
                return None
            raise
        key = tuple(pressed)
        touch = self._touching.get(key)
        if touch is None:
            if len(self._touching) >= _TOUCHING_PATTERNS:  # many contacts, many patterns:
                self._touching.clear()  # a bounded cache, not one that grows all session
            touch = self._touching[key] = _touching_of(key)
        err = self._sense(
            (q, qd, q_cmd, self._chain, self._tool, F), self._axes, links, bufs.points_link,
            bufs.normals_link, forces, bufs.points, bufs.normals, bufs.vectors, bufs.speeds,
            bufs.tau_skin, bufs.tangential,
        )  # fmt: skip
        if err != err and invalid_input(state, skin, t, n) is not None:  # NaN
            return None
        cycle = Cycle(
            t, q, qd, skin, F, contacts, links, bufs.points, bufs.normals, bufs.vectors,
            bufs.speeds, touch[0], bufs.tau_skin, bufs.tangential, float(err), hand, alpha,
            tau=tau,
        )  # fmt: skip
        cycle._rows = touch[1]
        return cycle


@dataclass(frozen=True, slots=True)
class _ContactBuffers:
    """The arrays of a cycle with k contacts (``Sensing``'s, overwritten every cycle)."""

    links: IntArray
    forces: FloatArray
    points_link: FloatArray
    normals_link: FloatArray
    points: FloatArray
    normals: FloatArray
    vectors: FloatArray
    speeds: FloatArray
    tau_skin: FloatArray
    tangential: FloatArray
    point_rows: tuple[FloatArray, ...]  # the rows of points_link, as views
    normal_rows: tuple[FloatArray, ...]  # the rows of normals_link, as views

    @classmethod
    def of(cls, k: int, n: int) -> _ContactBuffers:
        e = np.empty
        points_link, normals_link = e((k, 3)), e((k, 3))
        return cls(
            e(k, dtype=np.int64), e(k), points_link, normals_link, e((k, 3)), e((k, 3)),
            e((k, 3)), e(k), e(n), e(n), tuple(points_link), tuple(normals_link),
        )  # fmt: skip


def _touching_of(
    pressed: tuple[str | None, ...],
) -> tuple[dict[str, IntArray], dict[str, slice]]:
    """``Cycle.touching`` and ``Cycle._rows`` of contacts pressed on cuffs of the roles
    ``pressed`` (None: below the release force), in contact order."""
    found: dict[str, list[int]] = {}
    for m, role in enumerate(pressed):
        if role is not None:
            found.setdefault(role, []).append(m)
    touching = {r: np.array(ix, dtype=np.int64) for r, ix in found.items()}
    # a role's contacts are usually consecutive (one cuff's, or the only one): rows
    # of the contact arrays as a view then, not a copy
    rows = {r: slice(ix[0], ix[-1] + 1) for r, ix in found.items() if ix[-1] - ix[0] < len(ix)}
    return touching, rows
