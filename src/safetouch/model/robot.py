"""The :class:`Robot` façade: a validated description plus its kinematics and exports."""

from __future__ import annotations

from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from safetouch.errors import UnknownRobotError
from safetouch.model import kinematics as kin
from safetouch.model.description import RobotDescription, load_description
from safetouch.model.lie import FloatArray


def available_robots() -> list[str]:
    """Names of the robots shipped with safetouch (``safetouch/robots/*.toml``)."""
    root = resources.files("safetouch") / "robots"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_robot(name_or_path: str | Path) -> Robot:
    """Load a shipped robot by name (``"cora"``, ``"iiwa14"``) or a TOML file by path.

    Raises:
        UnknownRobotError: neither a shipped name nor an existing file.
        RobotDescriptionError: the file is malformed or inconsistent.
    """
    key = str(name_or_path)
    if key in available_robots() and not Path(key).exists():
        with resources.as_file(resources.files("safetouch") / "robots" / f"{key}.toml") as p:
            return Robot(load_description(p))
    path = Path(key)
    if path.is_file():
        return Robot(load_description(path))
    raise UnknownRobotError(
        f"unknown robot {key!r}: not one of {available_robots()} and no such file"
    )


class Robot:
    """A robot arm: joints, limits, kinematics and exports.

    Joint vectors ``q`` are in chain order (prefix joints, then the 7 SRS joints), in
    radians, of shape ``(n,)`` or ``(..., n)``; results keep the leading shape.

    Example:
        >>> robot = load_robot("cora")
        >>> T_base_tool = robot.fk(np.zeros(robot.dof))
        >>> T_base_tool[:3, 3]
        array([0.  , 1.02, 0.55])
    """

    def __init__(self, description: RobotDescription) -> None:
        self.description = description
        self.chain = kin.Chain.from_description(description)
        d = description
        self.lower: FloatArray = np.array([j.lower for j in d.joints])
        self.upper: FloatArray = np.array([j.upper for j in d.joints])
        self.velocity_limit: FloatArray = np.array([j.velocity for j in d.joints])
        self.acceleration_limit: FloatArray = np.array([j.acceleration for j in d.joints])
        for a in (self.lower, self.upper, self.velocity_limit, self.acceleration_limit):
            a.flags.writeable = False

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, dof={self.dof}, prefix={list(self.description.prefix)})"

    @property
    def name(self) -> str:
        """Robot name from its file."""
        return self.description.name

    @property
    def dof(self) -> int:
        """Number of joints n (prefix + 7)."""
        return self.description.dof

    @property
    def joint_names(self) -> list[str]:
        """Joint names in chain order."""
        return [j.name for j in self.description.joints]

    @property
    def link_names(self) -> list[str]:
        """Names of the links moved by each joint, in chain order."""
        return [lk.name for lk in self.description.links]

    def _q(self, q: ArrayLike) -> FloatArray:
        return kin.check_q(q, self.dof)

    def fk(self, q: ArrayLike) -> FloatArray:
        """Tool pose ``T_base_tool`` by the product of exponentials (paper eq. 1).

        Args:
            q: (n,) or (..., n) joint angles (rad).

        Returns:
            (4, 4) or (..., 4, 4) homogeneous transform, tool → base coordinates (m).
        """
        return kin.fk(self.chain, self._q(q))

    def joint_frames(self, q: ArrayLike) -> FloatArray:
        """Frames ``T_base_link_i`` of the link moved by each joint.

        Returns:
            (n, 4, 4) or (..., n, 4, 4); frame i sits at joint i's support point.
        """
        return kin.joint_frames(self.chain, self._q(q))

    def jacobian(self, q: ArrayLike, frame: Literal["space", "body"] = "space") -> FloatArray:
        """Geometric Jacobian of the tool, rows (v, ω).

        Args:
            q: (n,) or (..., n) joint angles (rad).
            frame: ``"space"`` — base-frame twist, v is the velocity of the body point
                at the base origin (Murray's J^s, pinocchio's WORLD); ``"body"`` —
                tool-frame twist, v is the tool origin's velocity (J^b, LOCAL).

        Returns:
            (6, n) or (..., 6, n).
        """
        qq = self._q(q)
        if frame == "space":
            return kin.jacobian_space(self.chain, qq)
        if frame == "body":
            return kin.jacobian_body(self.chain, qq)
        raise ValueError(f"frame must be 'space' or 'body', got {frame!r}")

    def arm_points(self, q: ArrayLike) -> FloatArray:
        """Shoulder centre, elbow and wrist centre, base frame (m): (..., 3, 3)."""
        return kin.arm_points(self.chain, self._q(q))

    def shoulder_centre(self, q: ArrayLike) -> FloatArray:
        """Centre of the spherical shoulder (m): (..., 3)."""
        return self.arm_points(q)[..., 0, :]

    def elbow(self, q: ArrayLike) -> FloatArray:
        """Elbow point, on the elbow axis (m): (..., 3)."""
        return self.arm_points(q)[..., 1, :]

    def wrist_centre(self, q: ArrayLike) -> FloatArray:
        """Centre of the spherical wrist (m): (..., 3)."""
        return self.arm_points(q)[..., 2, :]

    def within_limits(self, q: ArrayLike, tol: float = 0.0) -> bool | np.ndarray:
        """Whether q lies inside the position limits (widened by ``tol`` rad)."""
        qq = self._q(q)
        ok = np.all((qq >= self.lower - tol) & (qq <= self.upper + tol), axis=-1)
        return bool(ok) if np.ndim(ok) == 0 else ok

    def random_configuration(self, rng: np.random.Generator, size: int | None = None) -> FloatArray:
        """Uniform random joint angles inside the limits: (n,) or (size, n)."""
        shape = (self.dof,) if size is None else (size, self.dof)
        return rng.uniform(self.lower, self.upper, size=shape)

    @cached_property
    def _urdf(self) -> str:
        from safetouch.model.export import to_urdf

        return to_urdf(self.description)

    @cached_property
    def _mjcf(self) -> str:
        from safetouch.model.export import to_mjcf

        return to_mjcf(self.description)

    def urdf(self) -> str:
        """URDF of the robot (capsules as cylinder + spheres, cuffs as named cylinders)."""
        return self._urdf

    def mjcf(self) -> str:
        """MJCF of the robot (capsules, cuffs as named cylinder geoms, position servos)."""
        return self._mjcf
