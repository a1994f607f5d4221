"""Collision detection from the joints: the generalized-momentum observer (issue 11).

A contact anywhere on the arm — skin or not — shows as an external joint torque
τ_ext = J_cᵀ f. The momentum observer (De Luca & Mattone 2005; Haddadin, De Luca &
Albu-Schäffer, T-RO 2017) estimates it from the joint positions, velocities and motor
torques only, without joint accelerations:

    p = M(q) q̇
    r(t) = K_O [ p(t) − p(0) − ∫₀ᵗ (τ + C(q, q̇)ᵀ q̇ − g(q) + r) ds ]

Because Ṁ = C + Cᵀ, ṗ = τ + Cᵀq̇ − g + τ_ext, hence ṙ = K_O (τ_ext − r): each residual
r_i is a first-order low-pass of the external torque on joint i (63 % after 1/K_O).
With the model's M, C, g from :class:`~safetouch.model.dynamics.RigidBodyDynamics`.

The collision handling phases built on it here:

- **detection** — any |r_i| > th_i with per-joint thresholds :class:`CollisionThresholds`,
  calibrated from free motion by :func:`calibrate_thresholds`;
- **isolation** — :func:`isolate`: the last joint whose residual is above threshold. A
  contact on link i cannot torque the joints after i, so the contact link is *at least*
  that one: a lower bound only (a force whose line passes near a joint's axis leaves that
  residual near zero, hiding a more distal contact);
- **identification** — :func:`estimate_contact_force`: f̂ = (J_cᵀ)⁺ r at an assumed point
  of the isolated link (damped pseudo-inverse).

Units: N·m, N·m·s, N, s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from safetouch.errors import DynamicsError
from safetouch.jit import kernels, warm_up
from safetouch.model.dynamics import RigidBodyDynamics
from safetouch.model.lie import FloatArray

_KERNELS = "safetouch.control.collision_kernels"


class ObserverParams(NamedTuple):
    """Constants of one observer: ``gain`` (n,) K_O per joint (1/s) and ``dt`` (s)."""

    gain: FloatArray
    dt: float


class ObserverState(NamedTuple):
    """The observer's memory, all (n,) arrays updated in place.

    Attributes:
        p0: generalized momentum at reset (N·m·s).
        integral: ∫(τ + Cᵀq̇ − g + r) dt up to the last sample (N·m·s).
        beta: β = g − Cᵀq̇ at the last sample (N·m).
        residual: r at the last sample (N·m).
    """

    p0: FloatArray
    integral: FloatArray
    beta: FloatArray
    residual: FloatArray


def _vector(value: ArrayLike, n: int, name: str) -> FloatArray:
    a = np.ascontiguousarray(value, dtype=float)
    if a.shape != (n,):
        raise DynamicsError(f"{name}: shape {a.shape}, expected ({n},)")
    if not np.all(np.isfinite(a)):
        raise DynamicsError(f"{name}: contains NaN or inf")
    return a


class MomentumObserver:
    """Generalized-momentum residual r (n,) N·m, an estimate of the external joint torque.

    Args:
        dynamics: the controller's model of the arm (may differ from the real robot).
        gain: K_O (1/s), one value or one per joint; the residual's bandwidth.
        dt: sample period Δt (s); K_O Δt must be < 1 for the discrete filter to be stable
            (and ≲ 0.2 to behave like the continuous one).

    Raises:
        DynamicsError: a non-positive gain or period, or K_O Δt ≥ 1.
    """

    integrates: bool = True
    """The residual comes from integrating the momentum (:meth:`update`'s equations); a
    subclass whose :meth:`update` supplies r otherwise (a robot's own external-torque
    estimate) sets False, and the collision monitor then calls :meth:`update` and takes
    ``state.residual`` as it is."""

    def __init__(
        self, dynamics: RigidBodyDynamics, gain: float | Sequence[float] = 100.0, dt: float = 1e-3
    ) -> None:
        n = dynamics.dof
        k = np.broadcast_to(np.asarray(gain, dtype=float), (n,)).copy()
        if not (math.isfinite(dt) and dt > 0.0):
            raise DynamicsError(f"dt = {dt}: must be a positive period (s)")
        if not np.all(np.isfinite(k)) or np.any(k <= 0.0):
            raise DynamicsError(f"gain = {gain}: K_O must be positive (1/s)")
        if float(k.max()) * dt >= 1.0:
            raise DynamicsError(
                f"gain * dt = {float(k.max()) * dt:g}: must be < 1 (K_O = {float(k.max()):g}/s, "
                f"dt = {dt:g} s)"
            )
        self.dynamics = dynamics
        self.params = ObserverParams(k, float(dt))
        self.state = ObserverState(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))
        self._M: FloatArray | None = None
        warm_up(_KERNELS)
        self._k = kernels(_KERNELS)
        self._step = self._k.observer_step

    @property
    def residual(self) -> FloatArray:
        """r at the last sample, (n,) N·m (the observer's own array; copy to keep)."""
        return self.state.residual

    def reset(self, q: ArrayLike, qd: ArrayLike) -> None:
        """Start observing at the state (q, q̇): p(0) = M(q) q̇, integral and r zero."""
        n = self.dynamics.dof
        q_ = _vector(q, n, "q")
        qd_ = _vector(qd, n, "qd")
        M, C, g = self.dynamics.observer_terms(q_, qd_)
        s = self.state
        self._k.momentum_beta_into(M, C, g, qd_, s.p0, s.beta)
        s.integral[:] = 0.0
        s.residual[:] = 0.0

    def update(self, q: FloatArray, qd: FloatArray, tau: FloatArray) -> FloatArray:
        """Advance one sample; returns r_k (the observer's own (n,) array, N·m).

        ``q`` (rad), ``qd`` (rad/s) are the joint state now, sample k; ``tau`` (N·m) is
        the joint torque applied over the period that just ended (motor torque plus any
        modelled friction; MuJoCo's ``qfrc_actuator + qfrc_passive`` after ``mj_step``).
        All (n,) C-contiguous float64 arrays, not validated (hot path; another layout
        would make numba compile a new specialisation; the collision monitor runs the same
        step fused with its own checks, ``collision_kernels.observe_and_check``).
        Rectangle rule:

            I_k = I_{k−1} + Δt (τ_{k−1} − β_{k−1} + r_{k−1}),   β = g(q) − C(q, q̇)ᵀ q̇
            r_k = K_O (M(q_k) q̇_k − p(0) − I_k)

        so that r_k = (1 − K_O Δt) r_{k−1} + K_O Δt τ_ext (up to the integration error of
        the plant), stable for K_O Δt < 1.
        """
        M, C, g = self.dynamics.observer_terms(q, qd)
        s = self.state
        self._step(M, C, g, qd, tau, self.params, s.p0, s.integral, s.beta, s.residual)
        self._M = M
        return self.state.residual

    @property
    def mass_matrix(self) -> FloatArray | None:
        """M(q) (n, n) kg·m² of the last :meth:`update` (None before one): a view of the
        model's storage, valid until its next pinocchio call; symmetric, Fortran-ordered
        (its transpose is C-ordered)."""
        return self._M

    def contact_force(
        self, q: ArrayLike, link: int | str, point: ArrayLike | None = None, damping: float = 1e-2
    ) -> FloatArray:
        """f̂ (3,) N, base frame: the force at ``point`` on ``link`` explaining r.

        ``point`` is in the link frame (m), by default the link's centre of mass; the
        estimate is only as good as that guess of the contact point (see
        :func:`estimate_contact_force`).
        """
        i = self.dynamics.link_index(link)
        pt = self.dynamics.parameters.coms[i] if point is None else point
        J = self.dynamics.point_jacobian(q, i, pt)
        return estimate_contact_force(J, self.state.residual, damping)


@dataclass(frozen=True)
class CollisionThresholds:
    """Per-joint detection thresholds th_i (N·m), positive.

    Calibrate them with :func:`calibrate_thresholds` from a recording of collision-free
    motion (docs/safety.md explains how on a real robot).

    Raises:
        DynamicsError: a threshold that is not positive and finite.
    """

    torque: tuple[float, ...]

    def __post_init__(self) -> None:
        for i, t in enumerate(self.torque):
            if not (math.isfinite(t) and t > 0.0):
                raise DynamicsError(f"CollisionThresholds.torque[{i}] = {t}: must be > 0 (N·m)")

    def as_array(self) -> FloatArray:
        """The thresholds as an (n,) array (N·m)."""
        return np.array(self.torque, dtype=float)


def calibrate_thresholds(
    residual_history: ArrayLike, margin: float = 0.5, floor: float | Sequence[float] = 0.5
) -> CollisionThresholds:
    """Thresholds from collision-free motion: th_i = max_t |r_i(t)| (1 + margin) + floor.

    Args:
        residual_history: (T, n) residuals recorded while the arm moved freely (N·m),
            over motions as fast and as varied as the task's.
        margin: relative margin over the worst free-motion residual (≥ 0).
        floor: absolute margin (N·m, one value or per joint, > 0), so a joint that barely
            moved in the recording does not get a zero threshold.

    Raises:
        DynamicsError: an empty or non-finite history, a negative margin or a floor ≤ 0.
    """
    h = np.asarray(residual_history, dtype=float)
    if h.ndim != 2 or h.shape[0] == 0 or h.shape[1] == 0:
        raise DynamicsError(f"residual_history: shape {h.shape}, expected (T, n) with T, n ≥ 1")
    if not np.all(np.isfinite(h)):
        raise DynamicsError("residual_history: contains NaN or inf")
    if not (math.isfinite(margin) and margin >= 0.0):
        raise DynamicsError(f"margin = {margin}: must be ≥ 0")
    fl = np.broadcast_to(np.asarray(floor, dtype=float), (h.shape[1],))
    if not np.all(np.isfinite(fl)) or np.any(fl <= 0.0):
        raise DynamicsError(f"floor = {floor}: must be > 0 (N·m)")
    worst = np.abs(h).max(axis=0)
    return CollisionThresholds(tuple(float(x) for x in worst * (1.0 + margin) + fl))


def threshold_margins(residual_history: ArrayLike, thresholds: CollisionThresholds) -> FloatArray:
    """Per joint, th_i − max_t |r_i(t)| (N·m): how far a recording stayed below the
    thresholds (negative where it would have raised an alarm)."""
    h = np.asarray(residual_history, dtype=float)
    return np.asarray(thresholds.as_array() - np.abs(h).max(axis=0))


@dataclass(frozen=True)
class CollisionCheck:
    """Detection and isolation at one sample.

    Attributes:
        detected: some |r_i| > th_i.
        joints: indices of the joints above threshold, ascending.
        link: lower bound on the index of the contact link (the last joint above
            threshold; the contact may be on that link or any later one), ``None``
            when nothing is detected.
    """

    detected: bool
    joints: tuple[int, ...]
    link: int | None


def check_collision(residual: ArrayLike, thresholds: CollisionThresholds) -> CollisionCheck:
    """Detect (any |r_i| > th_i) and isolate (:func:`isolate`) at one sample.

    Raises:
        DynamicsError: residual and thresholds of different lengths.
    """
    r = np.asarray(residual, dtype=float)
    th = thresholds.as_array()
    if r.shape != th.shape:
        raise DynamicsError(f"residual: shape {r.shape}, thresholds have {th.shape}")
    above = tuple(int(i) for i in np.flatnonzero(np.abs(r) > th))
    return CollisionCheck(bool(above), above, above[-1] if above else None)


def isolate(residual: ArrayLike, thresholds: CollisionThresholds) -> int | None:
    """Lower bound on the contact link: the last joint i with |r_i| > th_i, or ``None``.

    A force on link j gives τ_ext = J_cᵀ f with zero entries after j, so the contact link
    is ≥ the returned index; it may be later (a force through a joint's axis leaves that
    residual near zero).
    """
    return check_collision(residual, thresholds).link


def estimate_contact_force(
    jacobian: ArrayLike, residual: ArrayLike, damping: float = 1e-2
) -> FloatArray:
    """Contact force f̂ = (J_cᵀ)⁺ r, damped: f̂ = (J_c J_cᵀ + λ² I)⁻¹ J_c r.

    Args:
        jacobian: (3, n) linear Jacobian J_c of the assumed contact point (m/rad).
        residual: (n,) observer residual r ≈ J_cᵀ f (N·m).
        damping: λ (m), keeps f̂ bounded near singular contact Jacobians (λ ≥ 0).

    Returns:
        (3,) force (N) in the Jacobian's frame. Components the contact point's Jacobian
        cannot feel (J_c rank-deficient: early links) are damped towards zero.

    Raises:
        DynamicsError: shapes that do not match, or a negative damping.
    """
    J = np.asarray(jacobian, dtype=float)
    r = np.asarray(residual, dtype=float)
    if J.ndim != 2 or J.shape[0] != 3 or r.shape != (J.shape[1],):
        raise DynamicsError(f"jacobian {J.shape} and residual {r.shape}: expected (3, n), (n,)")
    if not (math.isfinite(damping) and damping >= 0.0):
        raise DynamicsError(f"damping = {damping}: must be ≥ 0 (m)")
    A = J @ J.T + damping * damping * np.eye(3)
    return np.asarray(np.linalg.solve(A, J @ r))


@dataclass(frozen=True, eq=False)
class FreeMotionRun:
    """One collision-free recording of the arm, sampled at the control rate.

    Attributes:
        q: (T, n) measured joint positions (rad).
        qd: (T, n) measured joint velocities (rad/s).
        tau: (T, n) measured joint torques (N·m): row k is the torque applied over the
            period that ended at sample k (as ``JointState.tau``).
    """

    q: FloatArray
    qd: FloatArray
    tau: FloatArray


def replay_residuals(
    dynamics: RigidBodyDynamics, run: FreeMotionRun, gain: float, dt: float
) -> FloatArray:
    """The observer's residuals (T − 1, n) N·m over a recording (reset at sample 0)."""
    obs = MomentumObserver(dynamics, gain, dt)
    q = np.ascontiguousarray(run.q, dtype=float)
    qd = np.ascontiguousarray(run.qd, dtype=float)
    tau = np.ascontiguousarray(run.tau, dtype=float)
    if not (q.shape == qd.shape == tau.shape and q.ndim == 2 and q.shape[1] == dynamics.dof):
        raise DynamicsError(f"run: q {q.shape}, qd {qd.shape}, tau {tau.shape}: need (T, n)")
    obs.reset(q[0], qd[0])
    out = np.empty((len(q) - 1, dynamics.dof))
    for k in range(1, len(q)):
        out[k - 1] = obs.update(q[k], qd[k], tau[k])
    return out


def calibrate_from_runs(
    models: Sequence[RigidBodyDynamics],
    runs: Sequence[FreeMotionRun],
    gain: float,
    dt: float,
    margin: float = 0.3,
    floor: float | Sequence[float] = 0.5,
) -> tuple[CollisionThresholds, FloatArray]:
    """Per-joint thresholds from collision-free recordings of the robot.

    Replays the observer of every model in ``models`` (e.g. the controller's model
    with several seeds of its parameter error, or the one identified model of a real
    robot) over every run, and sets th_i = max |r_i| (1 + margin) + floor
    (:func:`calibrate_thresholds`). Runs should be as fast and as varied as the task's
    (docs/safety.md, "recalibrate on a real robot").

    Returns:
        The thresholds and the worst |r_i| per joint over all runs and models (N·m).

    Raises:
        DynamicsError: no models or no runs, or a run of the wrong shape.
    """
    if not models or not runs:
        raise DynamicsError("calibrate_from_runs: needs at least one model and one run")
    hist = np.concatenate(
        [
            np.abs(replay_residuals(m, r, gain, dt)).max(axis=0, keepdims=True)
            for m in models
            for r in runs
        ]
    )
    return calibrate_thresholds(hist, margin, floor), hist.max(axis=0)
