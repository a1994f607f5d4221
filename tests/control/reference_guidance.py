"""The oracle of hand guiding's admittance (the Python form before it was compiled into
``attractor_kernels.guide_step_into``): forearm contacts move the hand along the force.

    M v̇ + D v = F_eff,   F_eff = sat(deadband(F)),   |v| ≤ v_max

``deadband`` removes |F| ≤ F₀ and shifts the rest down by F₀ (no jump at the edge);
``sat`` caps |F_eff| at F_max. The steady hand speed is F_eff/D along the force, so the
hand moves in the direction it is pushed; the orientation is held.
"""

from __future__ import annotations

import numpy as np

from safetouch.control.config import GuidingConfig
from safetouch.model.lie import FloatArray, norm3


def effective_force(force: FloatArray, cfg: GuidingConfig) -> FloatArray:
    """Deadband and saturation of a force (3,) (N)."""
    n = norm3(force)
    if n <= cfg.deadband:
        return np.zeros(3)
    mag = min(n - cfg.deadband, cfg.force_max)
    return force * (mag / n)


def admittance_step(
    velocity: FloatArray, force: FloatArray, cfg: GuidingConfig, dt: float
) -> FloatArray:
    """One forward-Euler step of the admittance: (3,) velocity (m/s) → new velocity."""
    f = effective_force(force, cfg)
    v = velocity + dt / cfg.mass * (f - cfg.damping * velocity)
    n = norm3(v)
    if n > cfg.speed_max:
        v *= cfg.speed_max / n
    return v
