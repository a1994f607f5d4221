"""Hand guiding: the ``"hand"`` cuffs' forces move the hand by admittance.

While a person pushes a hand cuff harder than ``guiding.deadband``, the hand follows the
summed force F by admittance, kept out of the obstacles' margins by the attractor's
barrier, orientation held; goal motion pauses:

    M v̇ + D v = F_eff,   F_eff = sat(deadband(F)),   |v| ≤ v_max

``deadband`` removes |F| ≤ F₀ and shifts the rest down by F₀ (no jump at the edge);
``sat`` caps |F_eff| at F_max. The steady hand speed is F_eff/D along the force, so the
hand moves in the direction it is pushed. One forward-Euler step per cycle, compiled
with the barrier (:func:`~safetouch.control.attractor_kernels.guide_step_into`).
``guiding.release_time`` after the last push, once the hand has come to rest, guiding
ends: the hand holds the pose it was left in, or resumes its task
(``guiding.resume_task``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from safetouch.control import attractor
from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Cycle
from safetouch.control.state import ControllerState
from safetouch.jit import entry_point, kernels, warm_up


class HandGuiding:
    """Admittance guiding of the hand from the contacts of ``role = "hand"`` cuffs."""

    role = "hand"

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self.dt = config.cycle.dt
        g, a = config.guiding, config.attractor
        warm_up(attractor.KERNELS)
        k = kernels(attractor.KERNELS)
        self.params = k.GuidingParams(
            g.mass, g.damping, g.deadband, g.force_max, g.speed_max,
            a.obstacle_margin + a.tracking_allowance, a.barrier_gain, self.dt,
        )  # fmt: skip
        # The cycle's arrays always have these types (C-ordered float64, int64 indices,
        # the packed obstacles): the compiled entry point skips numba's dispatch.
        z = np.zeros(3)
        self._step: Callable[..., tuple[bool, float]] = entry_point(
            k.guide_step_into, np.zeros((0, 3)), np.zeros(0, dtype=np.int64), False, z, z,
            np.empty((0, 7)), self.params, z.copy(), z.copy(), z.copy(),
        )  # fmt: skip

    def update(self, cycle: Cycle, s: ControllerState) -> None:
        """Drive the hand while guided (claims it: ``cycle.hand_driven``)."""
        pushes = cycle.pushes(self.role)
        if not (s.guiding or len(pushes)):
            return  # not guided and no push: the kernel would do nothing
        cfg = self.config
        guide_v, v, x = np.empty(3), np.empty(3), np.empty(3)
        felt, speed = self._step(
            cycle.force_vectors, pushes, s.guiding, s.guide_v,
            s.hand.position, s.packed_obstacles, self.params, guide_v, v, x,
        )  # fmt: skip
        if felt:
            s.last_guide_t = cycle.t
            s.guiding = True
        if not s.guiding:
            return
        cycle.hand_driven = True
        s.guide_v = guide_v
        h = s.hand
        s.hand = attractor.HandState(x, h.rotation, h.heading, 0.0, v)  # x = position + v dt
        s.hand_v = v
        released = cycle.t - s.last_guide_t >= cfg.guiding.release_time
        if released and speed < 1e-3:
            s.guiding = False
            s.guide_v = np.zeros(3)
            if not cfg.guiding.resume_task:
                s.target = None  # hold the pose the person left it in
            goal = s.hand.position if s.target is None else s.target[:3, 3]
            s.hand = attractor.initial_hand_state(s.hand.position, s.hand.rotation, goal)
