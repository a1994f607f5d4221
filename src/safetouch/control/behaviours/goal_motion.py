"""Goal motion: the hand follows the attractor dynamics to its target (or holds).

One step of :func:`~safetouch.control.attractor.hand_step` (heading and speed dynamics,
obstacle repellors, barrier, orientation) per cycle, unless a behaviour before it drove
the hand this cycle (guiding pauses the goal motion). Without a target the hand holds.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from safetouch.control import attractor
from safetouch.control.config import ControllerConfig
from safetouch.control.cycle import Cycle
from safetouch.control.state import ControllerState
from safetouch.jit import entry_point, kernels
from safetouch.model.lie import FloatArray

if TYPE_CHECKING:
    from safetouch.control.attractor_kernels import AttractorParams


class GoalMotion:
    """Attractor dynamics of the hand towards ``s.target``."""

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self.dt = config.cycle.dt
        self._target: FloatArray | None = None
        self._goal: tuple[FloatArray, FloatArray] = (np.zeros(3), np.eye(3))

    @cached_property
    def _params(self) -> AttractorParams:
        """The attractor settings as the kernel takes them."""
        return attractor.attractor_params(self.config.attractor)

    @cached_property
    def _step(self) -> Callable[..., float]:
        """:func:`attractor.hand_step`'s kernel through its entry point (built by
        :meth:`prime` in ``HapticController.reset``, after it compiled it): the hand state's
        arrays are the kernel's own outputs or fresh C-ordered float64 copies, and the
        target is copied contiguous each cycle, so numba's dispatch only repeats checks."""
        z, R = np.zeros(3), np.eye(3)
        return entry_point(
            kernels(attractor.KERNELS).hand_step_into,
            z, R, np.array([1.0, 0.0, 0.0]), 0.0, z, z, R, np.empty((0, 7)),
            attractor.attractor_params(self.config.attractor), self.dt,
            np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3),
        )  # fmt: skip

    def prime(self) -> None:
        """Build the kernel's entry point now (``HapticController.reset``), not in the
        first cycle: numba's typing of its arguments took ~1 ms there."""
        _ = self._step

    def update(self, cycle: Cycle, s: ControllerState) -> None:
        """One step of :func:`attractor.hand_step` towards the target, if the hand is
        free this cycle."""
        if cycle.hand_driven:
            return
        if s.target is None:
            s.hand_v = np.zeros(3)
            return
        h, T = s.hand, s.target
        if T is not self._target:  # its position and rotation, contiguous, once per target
            self._target = T
            self._goal = (np.ascontiguousarray(T[:3, 3]), np.ascontiguousarray(T[:3, :3]))
        x, R, heading, v = np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3)
        speed = self._step(
            h.position, h.rotation, h.heading, float(h.speed), h.velocity, *self._goal,
            s.packed_obstacles, self._params, self.dt, x, R, heading, v,
        )  # fmt: skip
        s.hand, s.hand_v = attractor.HandState(x, R, heading, speed, v), v
        cycle.hand_driven = True
