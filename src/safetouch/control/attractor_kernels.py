"""Compiled (numba) attractor dynamics of the hand's goal motion.

The same equations as :mod:`safetouch.control.attractor` (which documents them), written
as scalar arithmetic on 3-vectors: the numpy form spent ~1 µs per operation on arrays of
three, ~30 µs per ``hand_step``; one kernel call does the whole step (heading, speed,
acceleration limit, barrier, orientation) in about a microsecond. numba caches the
machine code on disk, so the compile happens once per checkout.

Conventions shared by the kernels:

* obstacles come packed as a float array (k, 7): a (3), b (3), radius — the axis
  segment a–b of a capsule; a sphere is a capsule with a == b (its closest point is a);
* the attractor settings come as an :class:`AttractorParams` named tuple
  (``attractor.attractor_params`` builds it from an ``AttractorConfig``, once per config);
* the operations keep numpy's order, and Python's ``min``/``max`` (which numba
  reproduces, NaN handling included) stay where the numpy version had them, so a NaN
  propagates (or not) exactly as it did there;
* a division by zero raises ``ZeroDivisionError`` where the numpy version divided
  Python floats and gives inf/NaN (:func:`div`) where it divided arrays: these kernels
  are compiled with ``error_model="python"`` (overriding :data:`safetouch.jit.JIT_OPTIONS`)
  so that they keep the oracle's semantics, which the tests pin.

Not tracked by numba's cache: :func:`~safetouch.control.limits_kernels.braking_speed_one`
and the rotation helpers of :mod:`safetouch.model.lie_kernels` are compiled into these
kernels, and a change to them does not invalidate their cache (numba only watches this
file); touch this file, or clear ``__pycache__``, after changing them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from safetouch.control.limits_kernels import braking_speed_one
from safetouch.errors import ObstacleError, PoseInputError
from safetouch.jit import kernel, warm_up_hook
from safetouch.model.lie import FloatArray
from safetouch.model.lie_kernels import div, exp_so3_into, log_so3

MIN_KICK = 0.05  # rad: repellor strength floor that breaks exact alignment


#: The project's JIT settings, with Python's error model (see the module docstring).
_jit = kernel(error_model="python")


class AttractorParams(NamedTuple):
    """The attractor settings as the kernels take them (built from ``AttractorConfig``)."""

    lambda_target: float  # 1/s, heading relaxation to the target
    beta1: float  # 1/s, obstacle repulsion strength at contact
    beta2: float  # m, decay distance of the repulsion strength
    tan_half: float  # tan(Δθ/2), Δθ the angular width of the obstacle sensor
    speed_max: float  # m/s
    speed_gain: float  # 1/s, desired speed per metre to the target
    lambda_speed: float  # 1/s, speed relaxation
    accel_max: float  # m/s²
    margin: float  # m, obstacle_margin + tracking_allowance
    barrier_gain: float  # 1, share of the gap one step may close
    rotation_gain: float  # 1/s
    rotation_speed_max: float  # rad/s
    arrive_tolerance: float  # m
    hand_radius: float  # m, the robot's size R in the range σ


@_jit
def _perpendicular(v0: float, v1: float, v2: float) -> tuple[float, float, float]:
    """A deterministic unit vector ⟂ v: v × e_k, k = argmin |vᵢ| (numpy's argmin)."""
    a0, a1, a2 = abs(v0), abs(v1), abs(v2)
    # np.argmin: the first minimum, and the first NaN if there is one.
    k = 0
    if not math.isnan(a0):
        if math.isnan(a1):
            k = 1
        else:
            m = a0
            if a1 < m:
                k = 1
                m = a1
            if math.isnan(a2) or a2 < m:
                k = 2
    e0, e1, e2 = 1.0 if k == 0 else 0.0, 1.0 if k == 1 else 0.0, 1.0 if k == 2 else 0.0
    p0, p1, p2 = v1 * e2 - v2 * e1, v2 * e0 - v0 * e2, v0 * e1 - v1 * e0
    n = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    return div(p0, n), div(p1, n), div(p2, n)


@_jit
def _towards(
    a0: float, a1: float, a2: float, b0: float, b1: float, b2: float, eps: float
) -> tuple[float, float, float, float]:
    """|b − a| and the unit vector from a to b (zeros where |b − a| ≤ eps; NaN stays
    NaN)."""
    d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
    dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if dist <= eps:
        return dist, 0.0, 0.0, 0.0
    return dist, d0 / dist, d1 / dist, d2 / dist


@_jit
def _closest(
    obstacles: FloatArray, i: int, x0: float, x1: float, x2: float
) -> tuple[float, float, float, float]:
    """Closest point of obstacle i's core (segment a–b) to x, and its radius."""
    a0, a1, a2 = obstacles[i, 0], obstacles[i, 1], obstacles[i, 2]
    ab0, ab1, ab2 = obstacles[i, 3] - a0, obstacles[i, 4] - a1, obstacles[i, 5] - a2
    radius = obstacles[i, 6]
    L2 = ab0 * ab0 + ab1 * ab1 + ab2 * ab2
    if L2 == 0.0:  # a sphere (or a degenerate capsule): its centre
        return a0, a1, a2, radius
    t = min(1.0, max(0.0, ((x0 - a0) * ab0 + (x1 - a1) * ab1 + (x2 - a2) * ab2) / L2))
    return a0 + t * ab0, a1 + t * ab1, a2 + t * ab2, radius


@_jit
def _heading_rate(
    x0: float,
    x1: float,
    x2: float,
    h0: float,
    h1: float,
    h2: float,
    t0: float,
    t1: float,
    t2: float,
    obstacles: FloatArray,
    p: AttractorParams,
) -> tuple[float, float, float]:
    """ḣ of the heading dynamics (see ``attractor.heading_rate``)."""
    r0, r1, r2 = 0.0, 0.0, 0.0
    dist, u0, u1, u2 = _towards(x0, x1, x2, t0, t1, t2, 1e-12)
    if dist > 1e-12:
        uh = u0 * h0 + u1 * h1 + u2 * h2
        if uh < -1.0 + 1e-9:  # exactly away from the target: pick a side
            g0, g1, g2 = _perpendicular(h0, h1, h2)
        else:
            g0, g1, g2 = u0 - uh * h0, u1 - uh * h1, u2 - uh * h2
        lt = p.lambda_target
        r0, r1, r2 = lt * g0, lt * g1, lt * g2
    tan_half = p.tan_half
    beta1 = p.beta1
    beta2 = p.beta2
    hand_r = p.hand_radius
    for i in range(obstacles.shape[0]):
        c0, c1, c2, radius = _closest(obstacles, i, x0, x1, x2)
        dc, ui0, ui1, ui2 = _towards(x0, x1, x2, c0, c1, c2, 0.0)
        if dc < 1e-12:
            continue
        d = max(dc - radius, 0.0)
        lam = beta1 * math.exp(-d / beta2)
        sigma = math.atan(tan_half + hand_r / (hand_r + d))
        cos_b = ui0 * h0 + ui1 * h1 + ui2 * h2
        w0, w1, w2 = -(ui0 - cos_b * h0), -(ui1 - cos_b * h1), -(ui2 - cos_b * h2)
        n_away = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        beta = math.atan2(n_away, cos_b)
        if n_away < 1e-9:
            w0, w1, w2 = _perpendicular(h0, h1, h2)
            n_away = 1.0
        mag = lam * max(beta, MIN_KICK) * math.exp(-(beta * beta) / (2.0 * sigma * sigma))
        r0 += mag * w0 / n_away
        r1 += mag * w1 / n_away
        r2 += mag * w2 / n_away
    return r0, r1, r2


@_jit
def _barrier(
    x0: float,
    x1: float,
    x2: float,
    v0: float,
    v1: float,
    v2: float,
    obstacles: FloatArray,
    margin: float,
    gain: float,
    dt: float,
    accel: float,
) -> tuple[float, float, float]:
    """The velocity closest to v outside every margin (see ``attractor.barrier``)."""
    braking = math.isfinite(accel)
    for _ in range(2):  # a second pass settles neighbouring constraints
        for i in range(obstacles.shape[0]):
            c0, c1, c2, radius = _closest(obstacles, i, x0, x1, x2)
            dc, n0, n1, n2 = _towards(c0, c1, c2, x0, x1, x2, 1e-12)
            if not dc > 1e-12:
                n0, n1, n2 = 0.0, 0.0, 1.0
            gap = dc - radius - margin
            floor = -gain * gap / dt
            if gap > 0.0 and braking:
                floor = max(floor, -braking_speed_one(gap, accel, dt))
            vn = v0 * n0 + v1 * n1 + v2 * n2
            if vn < floor:
                push = floor - vn
                v0, v1, v2 = v0 + push * n0, v1 + push * n1, v2 + push * n2
    return v0, v1, v2


@_jit
def _check_obstacles(obstacles: FloatArray) -> None:
    if obstacles.shape[1] != 7:
        raise ObstacleError("obstacles must be packed as a (k, 7) array: a, b, radius")


@_jit
def _check3(v: FloatArray) -> None:
    if v.shape[0] != 3:
        raise PoseInputError("expected a (3,) vector")


@_jit
def _put3(out: FloatArray, x: float, y: float, z: float) -> None:
    out[0] = x
    out[1] = y
    out[2] = z


@_jit
def closest_point_into(obstacles: FloatArray, i: int, x: FloatArray, out: FloatArray) -> float:
    """out (3,) ← closest point of obstacle i's core to x (3,); returns its radius."""
    _check_obstacles(obstacles)
    _check3(x)
    c0, c1, c2, radius = _closest(obstacles, i, x[0], x[1], x[2])
    _put3(out, c0, c1, c2)
    return radius


@_jit
def heading_rate_into(
    x: FloatArray,
    h: FloatArray,
    target: FloatArray,
    obstacles: FloatArray,
    params: AttractorParams,
    out: FloatArray,
) -> None:
    """out (3,) ← ḣ at position x, heading h towards target (all (3,))."""
    _check3(x)
    _check3(h)
    _check3(target)
    _check_obstacles(obstacles)
    r0, r1, r2 = _heading_rate(
        x[0], x[1], x[2], h[0], h[1], h[2], target[0], target[1], target[2], obstacles, params
    )
    _put3(out, r0, r1, r2)


@_jit
def barrier_into(
    x: FloatArray,
    v: FloatArray,
    obstacles: FloatArray,
    margin: float,
    gain: float,
    dt: float,
    accel: float,
    out: FloatArray,
) -> None:
    """out (3,) ← the barrier's velocity at x for the wanted velocity v (both (3,))."""
    _check3(x)
    _check3(v)
    _check_obstacles(obstacles)
    o0, o1, o2 = _barrier(x[0], x[1], x[2], v[0], v[1], v[2], obstacles, margin, gain, dt, accel)
    _put3(out, o0, o1, o2)


@_jit
def hand_step_into(
    x: FloatArray,
    R: FloatArray,
    heading: FloatArray,
    speed: float,
    velocity: FloatArray,
    target_position: FloatArray,
    target_rotation: FloatArray,
    obstacles: FloatArray,
    p: AttractorParams,
    dt: float,
    x_new: FloatArray,
    R_new: FloatArray,
    h_new: FloatArray,
    v_new: FloatArray,
) -> float:
    """One step of ``attractor.hand_step``: x_new, R_new, h_new, v_new ← the new state's
    position (3,), rotation (3, 3), heading (3,) and executed velocity (3,); returns the
    new speed."""
    _check3(x)
    _check3(heading)
    _check3(velocity)
    _check3(target_position)
    _check_obstacles(obstacles)
    if R.shape[0] != 3 or R.shape[1] != 3 or target_rotation.shape[0] != 3:
        raise PoseInputError("rotations must be (3, 3)")
    if target_rotation.shape[1] != 3:
        raise PoseInputError("rotations must be (3, 3)")
    x0, x1, x2 = x[0], x[1], x[2]
    t0, t1, t2 = target_position[0], target_position[1], target_position[2]
    d0, d1, d2 = t0 - x0, t1 - x1, t2 - x2
    dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    # Heading: one Euler step of ḣ, back onto the unit sphere.
    h0, h1, h2 = heading[0], heading[1], heading[2]
    r0, r1, r2 = _heading_rate(x0, x1, x2, h0, h1, h2, t0, t1, t2, obstacles, p)
    h0, h1, h2 = h0 + dt * r0, h1 + dt * r1, h2 + dt * r2
    nh = math.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
    h0, h1, h2 = div(h0, nh), div(h1, nh), div(h2, nh)
    # Speed: relaxes to min(s_max, k·d), its change limited to accel_max·dt.
    accel_max = p.accel_max
    s_des = min(p.speed_max, p.speed_gain * dist)
    ds = dt * p.lambda_speed * (s_des - speed)
    s = speed + max(-accel_max * dt, min(accel_max * dt, ds))
    if dist <= p.arrive_tolerance:
        # Arrived: the last step lands on the target exactly, unless a barrier objects.
        v0, v1, v2 = div(d0, dt), div(d1, dt), div(d2, dt)
        s = 0.0
    else:
        v0, v1, v2 = s * h0, s * h1, s * h2
        # The executed velocity changes by at most accel_max·dt per step (turns too).
        p0, p1, p2 = velocity[0], velocity[1], velocity[2]
        e0, e1, e2 = v0 - p0, v1 - p1, v2 - p2
        n_dv = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if n_dv > accel_max * dt:
            f = accel_max * dt / n_dv
            v0, v1, v2 = p0 + e0 * f, p1 + e1 * f, p2 + e2 * f
    v0, v1, v2 = _barrier(
        x0, x1, x2, v0, v1, v2, obstacles, p.margin, p.barrier_gain, dt, accel_max
    )
    # Orientation: ω = k log(Rᵀ R_tar), body frame, saturated; k = s/d while travelling.
    gain = p.rotation_gain
    k = gain if dist < 1e-3 else min(gain, s / dist)
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = (
                R[0, i] * target_rotation[0, j]
                + R[1, i] * target_rotation[1, j]
                + R[2, i] * target_rotation[2, j]
            )
    l0, l1, l2 = log_so3(M)
    w0, w1, w2 = k * l0, k * l1, k * l2
    wn = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    w_max = p.rotation_speed_max
    if wn > w_max:
        f = w_max / wn
        w0, w1, w2 = w0 * f, w1 * f, w2 * f
    exp_so3_into(M, w0 * dt, w1 * dt, w2 * dt)
    for i in range(3):
        for j in range(3):
            R_new[i, j] = R[i, 0] * M[0, j] + R[i, 1] * M[1, j] + R[i, 2] * M[2, j]
    x_new[0] = x0 + v0 * dt
    x_new[1] = x1 + v1 * dt
    x_new[2] = x2 + v2 * dt
    h_new[0] = h0
    h_new[1] = h1
    h_new[2] = h2
    v_new[0] = v0
    v_new[1] = v1
    v_new[2] = v2
    return max(s, 0.0)


class GuidingParams(NamedTuple):
    """The guiding settings as :func:`guide_step_into` takes them (built by
    ``HandGuiding`` from ``GuidingConfig`` and the attractor's barrier settings)."""

    mass: float  # kg, virtual mass M
    damping: float  # N·s/m, virtual damping D
    deadband: float  # N, F₀
    force_max: float  # N, F_max
    speed_max: float  # m/s, v_max
    margin: float  # m, obstacle_margin + tracking_allowance (the barrier's)
    barrier_gain: float  # 1
    dt: float  # s


@_jit
def guide_step_into(
    force_vectors: FloatArray,
    pushes: np.ndarray,
    guiding: bool,
    guide_v: FloatArray,
    x: FloatArray,
    obstacles: FloatArray,
    p: GuidingParams,
    guide_new: FloatArray,
    v_new: FloatArray,
    x_new: FloatArray,
) -> tuple[bool, float]:
    """One cycle of hand guiding (see ``behaviours.guiding.HandGuiding.update``).

    F = Σ ``force_vectors[pushes]`` (N, base frame); felt: some push and |F| > F₀.
    While ``guiding`` or felt: ``guide_new`` (3,) ← one admittance step of ``guide_v``
    under F, ``v_new`` (3,) ← the barrier's velocity at the hand position ``x`` (no
    braking term), ``x_new`` (3,) ← x + Δt · v_new (the guided hand's next position).
    Returns (felt, |guide_new|) (0 when not stepped).
    """
    f0, f1, f2 = 0.0, 0.0, 0.0
    for c in range(pushes.shape[0]):
        r = pushes[c]
        f0 += force_vectors[r, 0]
        f1 += force_vectors[r, 1]
        f2 += force_vectors[r, 2]
    n = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    felt = pushes.shape[0] > 0 and n > p.deadband
    if not (guiding or felt):
        return felt, 0.0
    # deadband and saturation: |F_eff| = min(|F| − F₀, F_max) along F
    if n <= p.deadband:
        e0, e1, e2 = 0.0, 0.0, 0.0
    else:
        ratio = min(n - p.deadband, p.force_max) / n
        e0, e1, e2 = f0 * ratio, f1 * ratio, f2 * ratio
    # forward Euler of M v̇ + D v = F_eff, then |v| ≤ v_max
    a = p.dt / p.mass
    w0 = guide_v[0] + a * (e0 - p.damping * guide_v[0])
    w1 = guide_v[1] + a * (e1 - p.damping * guide_v[1])
    w2 = guide_v[2] + a * (e2 - p.damping * guide_v[2])
    nw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if nw > p.speed_max:
        k = p.speed_max / nw
        w0, w1, w2 = w0 * k, w1 * k, w2 * k
        nw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    _put3(guide_new, w0, w1, w2)
    b0, b1, b2 = _barrier(
        x[0], x[1], x[2], w0, w1, w2, obstacles, p.margin, p.barrier_gain, p.dt, math.inf
    )
    _put3(v_new, b0, b1, b2)
    _put3(x_new, x[0] + b0 * p.dt, x[1] + b1 * p.dt, x[2] + b2 * p.dt)
    return felt, nw


@_jit
def scale_step_into(
    x_prev: FloatArray,
    R_prev: FloatArray,
    x: FloatArray,
    R: FloatArray,
    k_s: float,
    x_new: FloatArray,
    R_new: FloatArray,
) -> None:
    """A share k_s of the hand step from (x_prev, R_prev) to (x, R) (see
    ``joint_tracking.time_scale``): x_new (3,) ← x_prev + k_s (x − x_prev), R_new (3, 3)
    ← R_prev exp(k_s log(R_prevᵀ R))."""
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = R_prev[0, i] * R[0, j] + R_prev[1, i] * R[1, j] + R_prev[2, i] * R[2, j]
    l0, l1, l2 = log_so3(M)
    exp_so3_into(M, k_s * l0, k_s * l1, k_s * l2)
    for i in range(3):
        for j in range(3):
            R_new[i, j] = R_prev[i, 0] * M[0, j] + R_prev[i, 1] * M[1, j] + R_prev[i, 2] * M[2, j]
        x_new[i] = x_prev[i] + k_s * (x[i] - x_prev[i])


@_jit
def scale_intent_into(
    x_prev: FloatArray,
    R_prev: FloatArray,
    x: FloatArray,
    R: FloatArray,
    velocity: FloatArray,
    hand_v: FloatArray,
    guide_v: FloatArray,
    k_s: float,
    x_new: FloatArray,
    R_new: FloatArray,
    velocity_new: FloatArray,
    hand_v_new: FloatArray,
    guide_v_new: FloatArray,
    T: FloatArray,
) -> None:
    """The time scaling of one cycle's intent in one call (``joint_tracking.time_scale``):
    :func:`scale_step_into`, the scaled pose T (4, 4) ← [R_new x_new; 0 0 0 1], and the
    behaviours' velocities (3,) — ``velocity_new`` ← k · ``velocity``, ``hand_v_new`` ←
    k_s · ``hand_v``, ``guide_v_new`` ← k · ``guide_v``, k = min(k_s, 1)."""
    scale_step_into(x_prev, R_prev, x, R, k_s, x_new, R_new)
    k = min(k_s, 1.0)
    for i in range(3):
        for j in range(3):
            T[i, j] = R_new[i, j]
        T[i, 3] = x_new[i]
        T[3, i] = 0.0
        velocity_new[i] = velocity[i] * k
        hand_v_new[i] = hand_v[i] * k_s
        guide_v_new[i] = guide_v[i] * k
    T[3, 3] = 1.0


@_jit
def pose_into(R: FloatArray, x: FloatArray, T: FloatArray) -> None:
    """T (4, 4) ← [R x; 0 0 0 1] for a rotation R (3, 3) and a position x (3,), each of
    any layout (``state.intent_pose``)."""
    for i in range(3):
        for j in range(3):
            T[i, j] = R[i, j]
        T[i, 3] = x[i]
        T[3, i] = 0.0
    T[3, 3] = 1.0


ANY_LAYOUT_POSE = (np.eye(4)[:3, :3], np.zeros(6)[::2])
"""A rotation and a position of numba's any-layout array types (``pose_into`` is
compiled for them: it takes the hand states' arrays, whatever their strides)."""


@warm_up_hook
def warm_up() -> None:
    """Compile (or load) the kernels now, outside any control loop."""
    z = np.zeros(3)
    o = np.array([1.0, 0.0, 0.0])
    obs = np.array([[0.5, 0.5, 0.5, 0.5, 0.5, 0.6, 0.1]])
    p = AttractorParams(*([0.5] * len(AttractorParams._fields)))
    out = np.empty(3)
    closest_point_into(obs, 0, z, out)
    heading_rate_into(z, o, o, obs, p, out)
    barrier_into(z, o, obs, 0.01, 0.5, 1e-3, 1.0, out)
    hand_step_into(
        z, np.eye(3), o, 0.0, z, o, np.eye(3), obs, p, 1e-3, z.copy(), np.eye(3), z.copy(), out
    )
    g = GuidingParams(*([0.5] * len(GuidingParams._fields)))
    guide_step_into(
        np.ones((1, 3)), np.zeros(1, dtype=np.int64), True, z, z, obs, g, out, z.copy(), z.copy()
    )
    scale_step_into(z, np.eye(3), o, np.eye(3), 0.5, out, np.eye(3))
    v = (z.copy(), z.copy(), z.copy())
    scale_intent_into(z, np.eye(3), o, np.eye(3), z, z, z, 0.5, out, np.eye(3), *v, np.eye(4))
    pose_into(*ANY_LAYOUT_POSE, np.empty((4, 4)))
