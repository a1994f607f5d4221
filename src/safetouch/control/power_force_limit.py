"""Power and force limiting after ISO/TS 15066 Annex A: speed caps per link.

A transient (free) impact of a robot point of effective mass m_R moving at relative
speed v on a body region of effective mass m_H and stiffness k transfers the energy
E = ½ μ v², μ = (1/m_H + 1/m_R)⁻¹, into the region's spring, E = F²/(2k). Keeping the
peak force F under the region's transient limit F_T gives the speed cap

    v_max = F_T / √(μ k)        (k in N/m, μ in kg, v in m/s)

The standard's rough robot mass is m_R = M/2 + m_L (half the moving mass plus payload,
:func:`crude_robot_mass`); here m_R is the exact effective mass at the link point along
its current velocity, m_u = (uᵀ J_v M⁻¹ J_vᵀ u)⁻¹, from
:meth:`~safetouch.model.dynamics.RigidBodyDynamics.effective_mass` (it varies with
posture and direction from a few kg to hundreds; see :func:`link_speed_caps`).

The body-region table :data:`BODY_REGIONS` (Annex A, tables A.2 and A.3) is transcribed
from the secondary sources collected in the project's references (§4a: the
safety.stimba.sk PFL page, the inmotion body-region table, forum-mensch-roboter.de);
the standard itself was not read. Second-source check: the spring constants of skull
(150 N/mm), face (75), neck (50), back/shoulders (35), chest (25) and abdomen (10)
agree with the inmotion ISO/TS 15066 body-region page
(inmotion-v2-preview.pages.dev/resources/cobot-safety/iso-ts-15066-body-region-force-limits/);
the forces and effective masses were not found in an independent second source in the
time available. Behrens et al., "A Statistical Model to Determine Biomechanical Limits
for Physically Safe Interactions With Collaborative Robots", Front. Robot. AI 8 (2022),
warn that most ISO/TS 15066 limits are preliminary. Its quasi-static forces are
:data:`safetouch.control.config.ISO_TS_15066_QUASI_STATIC_N`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from safetouch.errors import ConfigError
from safetouch.jit import entry_point, kernels, warm_up
from safetouch.model.dynamics import RigidBodyDynamics
from safetouch.model.lie import FloatArray

if TYPE_CHECKING:
    from safetouch.model.robot import Robot

_KERNELS = "safetouch.control.power_force_limit_kernels"

LIMITER_MIN_SPEED = 1e-6
"""Below this point speed (m/s) a point has no direction: it gets its worst-direction cap."""

LIMITER_MIN_INVERSE_MASS = 1e-12
"""uᵀ J M⁻¹ Jᵀ u below this (1/kg) is an immovable point (m_R = inf)."""


@dataclass(frozen=True)
class BodyRegion:
    """One ISO/TS 15066 body region.

    Attributes:
        name: region key (as in ``ISO_TS_15066_QUASI_STATIC_N``).
        force_quasi_static_n: permissible quasi-static (clamping) force (N).
        force_transient_n: permissible transient (impact) force F_T (N); 0 where the
            standard permits no transient contact (skull, face): the speed cap is 0.
        stiffness_n_per_m: effective spring constant k (N/m; the table gives N/mm).
        effective_mass_kg: effective mass of the body region m_H (kg).

    Raises:
        ConfigError: a force < 0, a stiffness or mass ≤ 0, or a non-finite value.
    """

    name: str
    force_quasi_static_n: float
    force_transient_n: float
    stiffness_n_per_m: float
    effective_mass_kg: float

    def __post_init__(self) -> None:
        # (field, may it be 0) — forces may (no transient contact permitted), k and m_H not
        for field, zero_ok in (
            ("force_quasi_static_n", True),
            ("force_transient_n", True),
            ("stiffness_n_per_m", False),
            ("effective_mass_kg", False),
        ):
            v = getattr(self, field)
            if not (math.isfinite(v) and (v >= 0.0 if zero_ok else v > 0.0)):
                need = "≥ 0 (N)" if zero_ok else "> 0"
                raise ConfigError(f"BodyRegion {self.name!r}: {field} = {v}: must be {need}")


_ANNEX_A = """
region      F_qs (N)  F_T (N)  k (N/mm)  m_H (kg)
skull          130        0       150       4.4
face            65        0        75       4.4
neck           150      300        50       1.2
back           210      420        35      40
chest          140      280        25      40
abdomen        110      220        10      40
pelvis         180      360        25      40
upper_arm      150      300        30       3
lower_arm      160      320        40       2
hand           140      280        75       0.6
thigh          220      440        50      75
lower_leg      130      260        60      75
"""
"""ISO/TS 15066 Annex A (tables A.2 and A.3) as the sources give it, one region a row:
permissible quasi-static force F_qs and transient force F_T (0: no transient contact
permitted), spring constant k and effective mass m_H."""


def _region(row: str) -> BodyRegion:
    """A :class:`BodyRegion` of a row of :data:`_ANNEX_A` (k from N/mm to N/m)."""
    name, f_qs, f_t, k_n_per_mm, m_h = row.split()
    return BodyRegion(name, float(f_qs), float(f_t), float(k_n_per_mm) * 1e3, float(m_h))


BODY_REGIONS: dict[str, BodyRegion] = {
    r.name: r for r in map(_region, _ANNEX_A.strip().splitlines()[1:])
}
"""ISO/TS 15066 Annex A body model (F quasi-static, F transient, k, m_H), by region."""

DEFAULT_REGION = "hand"
"""The region a link may meet when the configuration names none (hands/fingers)."""


def body_region(name: str) -> BodyRegion:
    """The region ``name`` of :data:`BODY_REGIONS`.

    Raises:
        ConfigError: an unknown region name.
    """
    if name not in BODY_REGIONS:
        raise ConfigError(f"body_region = {name!r}: unknown (one of {sorted(BODY_REGIONS)})")
    return BODY_REGIONS[name]


def reduced_mass(m_h: float, m_r: float) -> float:
    """μ = (1/m_H + 1/m_R)⁻¹ (kg); m_R = inf gives m_H (a robot point that cannot yield)."""
    if not (m_h > 0.0 and m_r > 0.0):
        raise ConfigError(f"reduced_mass: m_H = {m_h}, m_R = {m_r}: both must be > 0 (kg)")
    return 1.0 / (1.0 / m_h + 1.0 / m_r)


def max_speed(region: BodyRegion, robot_mass: float) -> float:
    """Permissible relative speed v_max = F_T / √(μ k) (m/s) for an impact of a robot
    point of effective mass ``robot_mass`` (kg, may be inf) on ``region``."""
    mu = reduced_mass(region.effective_mass_kg, robot_mass)
    return region.force_transient_n / math.sqrt(mu * region.stiffness_n_per_m)


def crude_robot_mass(moving_mass: float, payload: float = 0.0) -> float:
    """The standard's rough effective robot mass m_R = M/2 + m_L (kg)."""
    if not (moving_mass > 0.0 and payload >= 0.0):
        raise ConfigError(
            f"crude_robot_mass: M = {moving_mass}, m_L = {payload}: need M > 0, m_L ≥ 0 (kg)"
        )
    return moving_mass / 2.0 + payload


@dataclass(frozen=True)
class LinkContactPoint:
    """A point of the arm that may hit a person, and the region it may hit.

    Attributes:
        link: link index or name (``Robot.link_names``).
        point: (3,) position in the link frame (m).
        region: the body region it may meet (:data:`BODY_REGIONS` key).
    """

    link: int | str
    point: tuple[float, float, float]
    region: str = DEFAULT_REGION

    def __post_init__(self) -> None:
        body_region(self.region)
        if len(self.point) != 3 or not all(math.isfinite(x) for x in self.point):
            raise ConfigError(f"LinkContactPoint.point = {self.point}: need 3 finite values (m)")


@dataclass(frozen=True, eq=False)
class SpeedCaps:
    """Per contact point: its speed now, its effective mass and its cap.

    Attributes:
        speed: (k,) |J_v q̇| (m/s).
        effective_mass: (k,) m_R along the motion (kg; the largest over directions where
            the point is at rest; may be inf).
        v_max: (k,) speed cap (m/s).
        scale: largest factor s ≤ 1 with s·speed ≤ v_max everywhere (scale q̇ by it).
    """

    speed: FloatArray
    effective_mass: FloatArray
    v_max: FloatArray
    scale: float


def link_speed_caps(
    dynamics: RigidBodyDynamics,
    q: ArrayLike,
    qd: ArrayLike,
    points: Sequence[LinkContactPoint],
    min_speed: float = LIMITER_MIN_SPEED,
) -> SpeedCaps:
    """Each contact point's ISO/TS 15066 speed cap from its effective mass along its motion.

    For a point on link i with linear Jacobian J_v: v = J_v q̇, u = v/|v|,
    m_R = (uᵀ J_v M⁻¹ J_vᵀ u)⁻¹ and v_max = F_T/√(μ k), μ = (1/m_H + 1/m_R)⁻¹ with the
    point's body region (:func:`max_speed`). A point slower than ``min_speed`` (m/s) has no
    direction; it gets the cap of its worst direction (largest effective mass), the most
    conservative one. ``scale`` is the uniform velocity scaling that
    keeps every point under its cap (1 if all are).
    """
    n = len(points)
    speed = np.zeros(n)
    mass = np.zeros(n)
    cap = np.zeros(n)
    qd_ = np.asarray(qd, dtype=float)
    for k, c in enumerate(points):
        region = body_region(c.region)
        J = dynamics.point_jacobian(q, c.link, c.point)
        v = J @ qd_
        s = float(np.linalg.norm(v))
        speed[k] = s
        if s > min_speed:
            mass[k] = dynamics.effective_mass(q, c.link, c.point, v)
        else:
            mass[k] = dynamics.max_effective_mass(q, c.link, c.point)
        cap[k] = max_speed(region, float(mass[k]))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(speed > cap, cap / np.where(speed > 0, speed, 1.0), 1.0)
    scale = float(ratios.min()) if n else 1.0
    return SpeedCaps(speed, mass, cap, min(1.0, scale))


def default_contact_points(robot: Robot, region: str = DEFAULT_REGION) -> list[LinkContactPoint]:
    """One point per link that may hit a person: each link's distal end (the next joint's
    origin) and, on the last link, the tool point; all meeting ``region``.

    The points are in the link frames of :meth:`Robot.joint_frames` at the zero
    configuration (m).
    """
    F = robot.joint_frames(np.zeros(robot.dof))
    T_tool = robot.fk(np.zeros(robot.dof))
    pts: list[LinkContactPoint] = []
    for i in range(robot.dof):
        far = F[i + 1][:3, 3] if i + 1 < robot.dof else T_tool[:3, 3]
        local = F[i][:3, :3].T @ (far - F[i][:3, 3])
        p = (float(local[0]), float(local[1]), float(local[2]))
        pts.append(LinkContactPoint(i, p, region))
    return pts


class LimiterParams(NamedTuple):
    """Constants of one limiter, per contact point k (and the chain's joint axes).

    Attributes:
        axes: (n, 3) joint axes in their link frames (``Chain.axes``).
        links: (k,) int64 link index of each point.
        points: (k, 3) each point in its link frame (m).
        force: (k,) transient force limit F_T of its body region (N).
        stiffness: (k,) the region's spring constant (N/m).
        human_mass: (k,) the region's effective mass m_H (kg).
    """

    axes: FloatArray
    links: np.ndarray
    points: FloatArray
    force: FloatArray
    stiffness: FloatArray
    human_mass: FloatArray


class LinkSpeedLimiter:
    """Per-cycle ISO/TS 15066 speed limiting of a joint-velocity command.

    Each call of :meth:`update` refreshes ⌈k/period⌉ of the k contact points, round
    robin, at the measured posture and motion: the point's linear Jacobian J_k (column
    j ≤ link: v_j + ω_j × p from the measured link frames) and its cap
    v_max,k = F_T/√(μ k), μ = (1/m_H + 1/m_R)⁻¹, with the effective mass along its
    motion m_R = (uᵀ J_k M⁻¹ J_kᵀ u)⁻¹, u = J_k q̇/|J_k q̇| (as :func:`link_speed_caps`;
    a point slower than 1 µm/s gets its worst direction, the smallest eigenvalue of
    J_k M⁻¹ J_kᵀ), so every cap is at most ``period`` cycles old and no cycle pays for all
    points. M(q) is the momentum observer's of the same cycle (computed once per cycle,
    issue 11) or else one pinocchio ``crba``; J M⁻¹ Jᵀ through its Cholesky factor,
    all in one compiled kernel (:mod:`~safetouch.control.power_force_limit_kernels`).
    :meth:`scale` only evaluates |J_k q̇| (one kernel call).

    Args:
        dynamics: the controller's model of the arm.
        points: the contact points and their body regions.
        period: cycles over which every point is refreshed once (≥ 1).
    """

    def __init__(
        self, dynamics: RigidBodyDynamics, points: Sequence[LinkContactPoint], period: int = 10
    ) -> None:
        if period < 1:
            raise ConfigError(f"period = {period}: must be ≥ 1 cycle")
        self.dynamics = dynamics
        self.points = tuple(points)
        self.period = int(period)
        self._next = 0
        self._started = False
        k, n = len(self.points), dynamics.dof
        self._per_call = -(-k // self.period) if k else 0
        regions = [body_region(c.region) for c in self.points]
        self.params = LimiterParams(
            axes=np.array(dynamics.robot.chain.axes, dtype=float),
            links=np.array([dynamics.link_index(c.link) for c in self.points], dtype=np.int64),
            points=np.array([c.point for c in self.points], dtype=float).reshape(k, 3),
            force=np.array([r.force_transient_n for r in regions], dtype=float),
            stiffness=np.array([r.stiffness_n_per_m for r in regions], dtype=float),
            human_mass=np.array([r.effective_mass_kg for r in regions], dtype=float),
        )
        self.jacobians = np.zeros((k, 3, n))
        self.caps = np.full(k, np.inf)
        warm_up(_KERNELS)
        self._k = kernels(_KERNELS)
        self._refresh: Callable[..., float] = self._k.refresh_caps
        self._speed_scale: Callable[..., float] = self._k.speed_scale
        if k:
            # Every update passes these types (C-ordered float64, Python ints): the compiled
            # entry points skip numba's dispatch (~10 µs for the NamedTuple). Built here on
            # scratch outputs (no point refreshed: count 0), not in the first cycle, where
            # numba's typing of the arguments took ~1 ms.
            frames, M, qd = np.tile(np.eye(4), (n, 1, 1)), np.eye(n), np.zeros(n)
            jac, caps = self.jacobians.copy(), self.caps.copy()
            self._refresh = entry_point(
                self._k.refresh_caps, frames, M, qd, 0, 0, self.params, jac, caps, qd
            )
            self._speed_scale = entry_point(self._k.speed_scale, jac, caps, qd)

    def update(
        self,
        q: FloatArray,
        qd: FloatArray,
        frames: FloatArray,
        mass_matrix: FloatArray | None = None,
    ) -> None:
        """Refresh the next points' Jacobians and caps (every point on the first call).

        ``q``, ``qd`` (n,) and ``frames`` (n, 4, 4), the link frames at ``q``
        (``Cycle.frames``): C-contiguous float64, not validated (hot path).
        ``mass_matrix``: M(q) (n, n) C-ordered if the cycle has it already
        (``Cycle.mass_matrix``, from the momentum observer); else one ``crba`` here."""
        self.update_and_scale(q, qd, frames, mass_matrix, None)

    def update_and_scale(
        self,
        q: FloatArray,
        qd: FloatArray,
        frames: FloatArray,
        mass_matrix: FloatArray | None,
        qd_des: FloatArray | None,
    ) -> float:
        """:meth:`update`, then :meth:`scale` of ``qd_des`` (n,) C-contiguous float64
        rad/s in the same kernel call (1 for ``qd_des`` None or no points)."""
        k = len(self.points)
        if not k:
            return 1.0
        M = self.mass_matrix(q, mass_matrix)
        start, count = self.advance()
        args = (frames, M, qd, start, count, self.params, self.jacobians, self.caps)
        scale = float(self._refresh(*args, qd if qd_des is None else qd_des))
        return 1.0 if qd_des is None else scale

    def mass_matrix(self, q: FloatArray, given: FloatArray | None) -> FloatArray:
        """M(q) (n, n) C-ordered for the kernels: ``given`` (``Cycle.mass_matrix``) if the
        cycle has it, else one ``crba`` at ``q`` (n,) C-ordered float64."""
        if given is not None:
            return given
        dyn = self.dynamics
        M: FloatArray = dyn._pin.crba(dyn.model, dyn.data, q)
        if not M.flags.c_contiguous:  # the one layout the kernel is compiled for
            M = np.ascontiguousarray(M)
        return M

    def advance(self) -> tuple[int, int]:
        """The first point and the number of points to refresh this cycle (every point
        on the first call, then ``period`` cycles for all), moving on to the next."""
        if not self._started:
            self._started = True
            return 0, len(self.points)
        start = self._next
        self._next = (self._next + self._per_call) % len(self.points)
        return start, self._per_call

    def scale(self, qd: FloatArray) -> float:
        """Largest s ≤ 1 with s·|J_k q̇| ≤ v_max,k for every point (1 if none binds).

        ``qd`` (n,) C-contiguous float64 rad/s."""
        if not len(self.points):
            return 1.0
        return float(self._speed_scale(self.jacobians, self.caps, qd))
