"""The :class:`Robot` façade: a validated description plus its kinematics and exports."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import cached_property
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from safetouch import jit
from safetouch.errors import (
    JointInputError,
    ModelInputError,
    NoFeasibleArmAngleError,
    NoSolutionError,
    NotClosedFormError,
    PoseInputError,
    UnknownRobotError,
)
from safetouch.model import kinematics as kin
from safetouch.model import srs as _srs
from safetouch.model.description import RobotDescription, load_description
from safetouch.model.geometry import Capsule, Sphere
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


KERNEL_MODULES = (
    "safetouch.model.kinematics_kernels",
    "safetouch.model.circle_kernels",
    "safetouch.model.ik_kernels",
    "safetouch.model.arc_kernels",
)
"""The compiled kernel modules a :class:`Robot` uses (:meth:`Robot.warm_up`)."""
_F64 = np.float64
_NONE: FloatArray = np.zeros(0)
"""An empty float64 array: "no prefix" / "no near" for the kernels."""
_POSE_ERRORS = (_srs.NON_FINITE, _srs.NOT_ROTATION, _srs.BAD_LAST_ROW, _srs.BAD_PREFIX)


class _Kernels(NamedTuple):
    """The kernel modules, this robot's :class:`~safetouch.model.srs.ArmParams` and the
    machine-code entries of the per-pose kernels (see :func:`_entry`)."""

    circle: ModuleType
    ik: ModuleType
    arc: ModuleType
    params: _srs.ArmParams
    ik_one: Callable[..., tuple[int, float, float]]
    feasible_one: Callable[..., tuple[int, float, float, FloatArray]]


def _entry(dispatcher: Any, *example: object) -> Any:
    """The compiled entry point of a numba ``dispatcher`` for the argument types of
    ``example`` (:func:`safetouch.jit.entry_point`).

    The boundary of every public method hands the kernels exactly these types (C-ordered,
    writeable float64 arrays, Python floats, ints and bools), so the entry point of that
    one signature is called directly.
    """
    return jit.entry_point(dispatcher, *example)


def _angle(x: float, what: str) -> float:
    try:
        a = float(x)
    except (TypeError, ValueError) as e:
        raise PoseInputError(f"{what} must be a number (rad), got {x!r}") from e
    if not math.isfinite(a):
        raise PoseInputError(f"{what} must be finite, got {x!r}")
    return a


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
        raise ModelInputError(f"frame must be 'space' or 'body', got {frame!r}")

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

    # ------------------------------------------------------------------ IK (issue 3)

    @cached_property
    def srs(self) -> _srs.SRSArm:
        """Constants of the closed-form SRS inverse kinematics (:mod:`safetouch.model.srs`).

        Raises:
            NotClosedFormError: the arm is not SRS (``arm.joints`` in its robot file): the
                closed form (IK, redundancy circle, feasible arcs, branches) does not apply;
                the controller drives such an arm by :mod:`safetouch.control.nullspace`.
        """
        if not self.description.closed_form:
            raise NotClosedFormError(
                f"robot {self.name}: its arm is not SRS (no spherical shoulder and wrist), so "
                "the closed-form IK, redundancy circle and feasible arm angles do not apply"
            )
        return _srs.SRSArm.from_description(self.description, self.chain.X[: self.n_prefix])

    @cached_property
    def _k(self) -> _Kernels:
        """The compiled kernels (warmed up on first use) and this arm's parameters."""
        self.warm_up()
        ik = jit.kernels("safetouch.model.ik_kernels")
        arc = jit.kernels("safetouch.model.arc_kernels")
        P = _srs.arm_params(self.srs)
        n, p = self.dof, self.n_prefix
        T = np.array(self.description.T_base_tool_ref, dtype=_F64)
        return _Kernels(
            circle=jit.kernels("safetouch.model.circle_kernels"),
            ik=ik,
            arc=arc,
            params=P,
            ik_one=_entry(ik.ik_one, T, 0.0, np.zeros(p), 0, _NONE, P, True, np.empty((8, n))),
            feasible_one=_entry(
                arc.feasible_one,
                T,
                np.zeros(p),
                0,
                P,
                -1,
                arc.NO_SPHERES,
                arc.NO_CAPSULES,
                0.0,
                True,
                True,
            ),
        )

    def warm_up(self) -> None:
        """Compile (or load from numba's disk cache) every kernel the robot uses, once per
        process. The first IK or arc call does this anyway; call it from a constructor
        so that the compile never lands inside a real-time loop."""
        jit.warm_up(*KERNEL_MODULES)

    @property
    def n_prefix(self) -> int:
        """Number of prefix joints before the SRS arm."""
        return self.description.n_prefix

    def _pose(self, pose: ArrayLike) -> FloatArray:
        return _srs.as_f64(pose, (4, 4), "pose", PoseInputError)

    def _prefix(self, prefix: ArrayLike | None) -> FloatArray:
        """``prefix`` at the boundary ((p,) float64), or the empty array for None."""
        if prefix is None:
            return _NONE
        return _srs.as_f64(prefix, (self.n_prefix,), "prefix", PoseInputError)

    def choose_prefix(self, pose: ArrayLike) -> FloatArray:
        """Prefix angles by the paper's rule, "turn the shoulder towards the object".

        The trunk (first prefix joint) turns so that the shoulder centre points at the
        target's wrist centre as seen along the trunk axis; further prefix joints stay at
        0; clipped to the limits. (p,) rad.

        Raises:
            PoseInputError: malformed pose.
        """
        k = self._k
        st, val, pre = k.circle.trunk_rule_one(self._pose(pose), k.params)
        _srs.raise_for_status(st, val, 0.0)
        out: FloatArray = pre
        return out

    def ik(
        self,
        pose: ArrayLike,
        arm_angle: float,
        prefix: ArrayLike | None = None,
        near: ArrayLike | None = None,
        within_limits: bool = True,
    ) -> FloatArray:
        """Closed-form inverse kinematics at a given arm angle (paper eqs. 3–5).

        One compiled kernel (:func:`safetouch.model.ik_kernels.ik_one`) for every input
        form: nested lists, read-only or Fortran-ordered arrays are converted once to a
        C-ordered float64 array, so the answers are identical.

        Args:
            pose: (4, 4) tool pose T_base_tool (m).
            arm_angle: α (rad), convention of ``docs/arm-angle.md``.
            prefix: (p,) prefix (trunk) angles (rad). None: ``near``'s prefix if given,
                else the trunk rule of :meth:`choose_prefix`.
            near: (n,) current configuration: return only the branch closest to it.
            within_limits: drop branches outside the joint limits (default).

        Returns:
            (k, n) configurations (k ≤ 8, branch-index order), or (n,) with ``near``.
            Each satisfies ``fk(q) = pose`` to ~1e-12 and has its elbow at ``arm_angle``.

        Raises:
            PoseInputError: malformed pose, arm angle or prefix.
            JointInputError: malformed ``near``.
            UnreachableError: out of reach (``.distance`` m).
            SingularPoseError: wrist on the shoulder or straight elbow (``.measure`` m).
            NoSolutionError: ``near`` given and no branch within the limits.
        """
        k = self._k
        T = self._pose(pose)
        alpha = arm_angle if type(arm_angle) is float else _angle(arm_angle, "arm_angle")
        if alpha - alpha != 0.0:
            raise PoseInputError(f"arm_angle must be finite, got {arm_angle!r}")
        pre = self._prefix(prefix)
        wl = within_limits if type(within_limits) is bool else bool(within_limits)
        n = self.dof
        if near is None:
            out = np.empty((8, n))
            cnt, v, v2 = k.ik_one(
                T, alpha, pre, 1 if prefix is None else 0, _NONE, k.params, wl, out
            )
            if cnt == 8:
                return out
            if cnt >= 0:
                return out[:cnt]
        else:
            nr = _srs.as_f64(near, (n,), "near", JointInputError)
            out = np.empty((1, n))
            cnt, v, v2 = k.ik_one(T, alpha, pre, 2 if prefix is None else 0, nr, k.params, wl, out)
            if cnt == 1:
                return out[0]
            if cnt == _srs.NO_BRANCH:
                raise NoSolutionError(
                    f"no IK branch at arm angle {alpha:.6g} rad is within the joint limits"
                )
        _srs.raise_for_status(cnt, v, v2)
        raise AssertionError(f"unknown IK status {cnt}")  # pragma: no cover

    def ik_batch(
        self, poses: ArrayLike, arm_angles: ArrayLike, prefix: ArrayLike | None = None
    ) -> _srs.BatchSolution:
        """Closed-form IK of N poses at once, all 8 branches (compiled, threaded for
        large batches: :func:`safetouch.model.ik_kernels.ik_many`).

        Args:
            poses: (N, 4, 4) tool poses.
            arm_angles: (N,) or scalar arm angles (rad).
            prefix: (p,) or (N, p) prefix angles; None: the trunk rule per pose.

        Returns:
            :class:`~safetouch.model.srs.BatchSolution` with ``q`` (N, 8, n),
            ``reachable`` (N,) and ``within_limits`` (N, 8). Unreachable or singular
            poses get zeros (never NaN) and ``reachable = False``.

        Raises:
            PoseInputError: a malformed pose (named by index), arm angle or prefix.
        """
        k = self._k
        T = _srs.as_f64(poses, None, "poses", PoseInputError)
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise PoseInputError(f"poses must have shape (N, 4, 4), got {T.shape}")
        N = T.shape[0]
        try:
            a = np.asarray(arm_angles, dtype=_F64)  # 0-d stays 0-d (ascontiguousarray: 1-d)
        except (TypeError, ValueError) as e:
            raise PoseInputError(f"arm_angles must be numeric: {e}") from e
        if a.shape not in ((), (N,)):
            raise PoseInputError(f"arm_angles must be a number or have shape ({N},), got {a.shape}")
        if not np.isfinite(a).all():
            raise PoseInputError("arm_angles has a non-finite value")
        a = np.array(np.broadcast_to(a, (N,)), dtype=_F64)
        p = self.n_prefix
        if prefix is None:
            P = np.empty((N, p))
        else:
            P = _srs.as_f64(prefix, None, "prefix", PoseInputError)
            if P.shape == (p,):
                P = np.broadcast_to(P, (N, p))
            if P.shape != (N, p):
                raise PoseInputError(f"prefix must have shape ({p},) or ({N}, {p}), got {P.shape}")
            P = np.array(P, dtype=_F64, order="C")  # a copy: the kernel writes the trunk rule
        q = np.empty((N, 8, p + 7))
        reachable = np.empty(N, dtype=bool)
        within = np.empty((N, 8), dtype=bool)
        batch = k.ik.PoseBatch(T, a, P, q, reachable, within)
        st, i, v = k.ik.ik_many_threaded(batch, prefix is None, k.params)
        _srs.raise_for_status(st, v, 0.0, f"poses[{i}]: ")
        return _srs.BatchSolution(q=q, reachable=reachable, within_limits=within)

    def arm_angle(self, q: ArrayLike) -> float | FloatArray:
        """Arm angle α (rad, in (−π, π]) of configurations q (n,) or (..., n)."""
        qq = self._q(q)
        out = _srs.arm_angle_of_points(kin.arm_points(self.chain, qq))
        return float(out) if qq.ndim == 1 else out

    def branch_of(self, q: ArrayLike) -> int | np.ndarray:
        """Branch index 0–7: 4·[shoulder σ < 0] + 2·[elbow < 0] + [wrist σ < 0]."""
        qq = self._q(q)
        a = qq[..., self.n_prefix :]
        phi = self.srs.phi
        s = np.sin(a[..., 1] - phi[0]) < 0
        e = a[..., 3] < 0
        w = np.sin(a[..., 5] - phi[1]) < 0
        out = 4 * s.astype(int) + 2 * e.astype(int) + w.astype(int)
        return int(out) if qq.ndim == 1 else out

    def redundancy_circle(self, pose: ArrayLike, prefix: ArrayLike | None = None) -> _srs.Circle:
        """The redundancy circle (eqs. 3–4) of one pose: a one-pose :class:`Circle`
        (computed by :func:`safetouch.model.circle_kernels.setup`; out of reach it has
        ``reach > 0`` and r = 0).

        Raises:
            PoseInputError: malformed pose or prefix.
        """
        k = self._k
        T = self._pose(pose)
        st, val, _pre, g = k.circle.circle_one(
            T, self._prefix(prefix), 1 if prefix is None else 0, k.params
        )
        if st in _POSE_ERRORS:
            _srs.raise_for_status(st, val, 0.0)
        s, u = np.array([g.s]), np.array([g.u])
        return _srs.Circle(
            s=s,
            w=np.array([g.w]),
            d=np.array([g.d]),
            u=u,
            n0=np.array([g.n0]),
            b0=np.array([g.b0]),
            centre=s + g.h * u,
            h=np.array([g.h]),
            r=np.array([g.r]),
            cos_elbow=np.array([g.cos_elbow]),
            reach=np.array([g.reach]),
            R_P=np.array([g.R_P]),
            R_T=T[None, :3, :3].copy(),
            T=T[None].copy(),
        )

    def feasible_arm_angles(
        self,
        pose: ArrayLike,
        prefix: ArrayLike | None = None,
        branch: int | None = None,
        obstacles: Sequence[Sphere | Capsule] = (),
        margin: float = 0.0,
        joint_limits: bool = True,
        wrist_rule: bool = True,
        require: bool = False,
    ) -> FloatArray:
        """Arm-angle intervals where every constraint holds (paper §2.3.3 and beyond):
        :func:`safetouch.model.arc_kernels.feasible_one` (exact joint-limit roots, the
        exact wrist rule, sphere sectors in closed form, capsule arcs).

        Args:
            pose: (4, 4) tool pose T_base_tool.
            prefix: (p,) prefix angles; None: the trunk rule.
            branch: branch index 0–7; None: α where at least one branch satisfies all.
            obstacles: :class:`Sphere` / :class:`Capsule` obstacles (base frame).
            margin: clearance (m) between the upper-arm/forearm segments (shoulder–elbow,
                elbow–wrist centre lines) and every obstacle's surface.
            joint_limits: the exact position limits of the 7 arm joints (Shimizu).
            wrist_rule: the wrist rule, eqs. (6)–(13) (exact form).
            require: raise instead of returning an empty set.

        Returns:
            (k, 2) sorted, disjoint ``[start, end]`` intervals in [−π, π] (rad); an arc
            across ±π is split in two (helpers in :mod:`safetouch.model.arm_angles`).

        Raises:
            PoseInputError: malformed pose or prefix.
            ModelInputError: bad branch, margin or obstacle.
            UnreachableError, SingularPoseError: as :meth:`ik`.
            NoFeasibleArmAngleError: ``require`` and nothing is feasible.
        """
        if branch is not None and not (isinstance(branch, (int, np.integer)) and 0 <= branch < 8):
            raise ModelInputError(f"branch must be 0–7 or None, got {branch!r}")
        try:
            m = float(margin)
        except (TypeError, ValueError) as e:
            raise ModelInputError(f"margin must be a number (m), got {margin!r}") from e
        if not math.isfinite(m) or m < 0.0:
            raise ModelInputError(f"margin must be finite and >= 0 (m), got {margin!r}")
        k = self._k
        T = self._pose(pose)
        pre = self._prefix(prefix)
        spheres, capsules = k.arc.obstacle_tables(obstacles, m)
        st, v, v2, out = k.feasible_one(
            T,
            pre,
            1 if prefix is None else 0,
            k.params,
            -1 if branch is None else int(branch),
            spheres,
            capsules,
            m,
            bool(joint_limits),
            bool(wrist_rule),
        )
        _srs.raise_for_status(st, v, v2)
        if require and len(out) == 0:
            raise NoFeasibleArmAngleError(
                "no arm angle satisfies the constraints "
                f"(branch={branch}, {len(obstacles)} obstacle(s), margin={margin} m)"
            )
        result: FloatArray = out
        return result
