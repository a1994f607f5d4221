"""The :class:`Robot` façade: a validated description plus its kinematics and exports."""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from safetouch.errors import NoFeasibleArmAngleError, NoSolutionError, UnknownRobotError
from safetouch.model import arm_angles as _aa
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

    # ------------------------------------------------------------------ IK (issue 3)

    @cached_property
    def srs(self) -> _srs.SRSArm:
        """Constants of the closed-form SRS inverse kinematics (:mod:`safetouch.model.srs`)."""
        return _srs.SRSArm.from_description(self.description, self.chain.X[: self.n_prefix])

    @cached_property
    def _scalar(self) -> _srs.ScalarSolver:
        return _srs.ScalarSolver(self.srs)

    @cached_property
    def _jit(self) -> tuple[_srs.Kernels, FloatArray, int, int]:
        """The compiled kernels (:mod:`safetouch.model.srs_kernels`, imported on first use so
        that ``import safetouch`` does not load numba), this arm's packed constants, the
        number of joints n and of prefix joints p."""
        from safetouch.model import srs_kernels

        return srs_kernels, srs_kernels.pack(self.srs), self.dof, self.n_prefix

    def _fast_prefix(self, prefix: ArrayLike | None) -> FloatArray | None:
        """``prefix`` as a C-contiguous, writeable float64 (p,) array without copying, or
        None if it needs the general (validating) path. (numba compiles read-only and
        non-contiguous arrays as other types: those take the reference path instead.)"""
        if (
            type(prefix) is np.ndarray
            and prefix.dtype == _srs.F64
            and prefix.shape == (self.n_prefix,)
            and (fl := prefix.flags).c_contiguous
            and fl.writeable
        ):
            return prefix
        return None

    @property
    def n_prefix(self) -> int:
        """Number of prefix joints before the SRS arm."""
        return self.description.n_prefix

    def _prefix_for(self, T: list[list[float]], prefix: ArrayLike | None) -> list[float]:
        p = self.n_prefix
        if prefix is None:
            return self._scalar.trunk_rule(T) if p else []
        arr = np.asarray(prefix, dtype=float).reshape(-1)
        if arr.shape != (p,) or not np.isfinite(arr).all():
            raise _srs.PoseInputError(f"prefix must be {p} finite angles, got {prefix!r}")
        return [float(x) for x in arr]

    def choose_prefix(self, pose: ArrayLike) -> FloatArray:
        """Prefix angles by the paper's rule, "turn the shoulder towards the object".

        The trunk (first prefix joint) turns so that the shoulder centre points at the
        target's wrist centre as seen along the trunk axis; further prefix joints stay at
        0; clipped to the limits. (p,) rad.
        """
        T = _srs.check_pose(pose)
        return np.array(self._scalar.trunk_rule(T.tolist()) if self.n_prefix else [])

    def ik(
        self,
        pose: ArrayLike,
        arm_angle: float,
        prefix: ArrayLike | None = None,
        near: ArrayLike | None = None,
        within_limits: bool = True,
    ) -> FloatArray:
        """Closed-form inverse kinematics at a given arm angle (paper eqs. 3–5).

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
            PoseInputError: malformed pose or prefix.
            UnreachableError: out of reach (``.distance`` m).
            SingularPoseError: wrist on the shoulder or straight elbow.
            NoSolutionError: ``near`` given and no branch within the limits.
        """
        kern, C, n, p = self._jit
        # Fast path: float64 C-contiguous arrays and a float arm angle (the control loop).
        if (
            type(pose) is np.ndarray
            and pose.shape == (4, 4)
            and pose.dtype == _srs.F64
            and (fl := pose.flags).c_contiguous
            and fl.writeable
            and isinstance(arm_angle, float)
            and math.isfinite(arm_angle)
        ):
            if prefix is None:
                pre: FloatArray | None = _srs.NO_ARRAY
                mode = 1 if near is None else 2
            elif (
                type(prefix) is np.ndarray
                and prefix.shape == (p,)
                and prefix.dtype == _srs.F64
                and (fl := prefix.flags).c_contiguous
                and fl.writeable
            ):
                pre, mode = prefix, 0
            else:
                pre = None
            wl = within_limits if type(within_limits) is bool else bool(within_limits)
            if pre is None:
                pass
            elif near is None:
                out = np.empty((8, n))
                cnt = kern.ik_one(pose, arm_angle, pre, mode, _srs.NO_ARRAY, C, wl, out)
                if cnt == 8:
                    return out
                if cnt >= 0:
                    return out[:cnt]
            elif (
                type(near) is np.ndarray
                and near.shape == (n,)
                and near.dtype == _srs.F64
                and (fl := near.flags).c_contiguous
                and fl.writeable
            ):
                out = np.empty((1, n))
                cnt = kern.ik_one(pose, arm_angle, pre, mode, near, C, wl, out)
                if cnt == 1:
                    return out[0]
                if cnt == 0:
                    raise NoSolutionError(
                        f"no IK branch at arm angle {arm_angle:.6g} rad is within the joint limits"
                    )
        # General inputs, or an error to report: the reference path (same results).
        return self._ik_reference(pose, arm_angle, prefix, near, within_limits)

    def _ik_reference(
        self,
        pose: ArrayLike,
        arm_angle: float,
        prefix: ArrayLike | None = None,
        near: ArrayLike | None = None,
        within_limits: bool = True,
    ) -> FloatArray:
        """:meth:`ik` by the pure-Python :class:`~safetouch.model.srs.ScalarSolver`: any
        array-like input, and the exact exception for bad input or an unreachable pose."""
        Tl = _srs.pose_list(pose)
        alpha = float(arm_angle)
        if not math.isfinite(alpha):
            raise _srs.PoseInputError(f"arm_angle must be finite, got {arm_angle!r}")
        if near is None:
            pre = self._prefix_for(Tl, prefix)
            sols = self._scalar.solve(Tl, alpha, pre, within_limits=within_limits)
            return np.array(sols).reshape(len(sols), self.dof)
        if isinstance(near, np.ndarray) and near.shape == (self.dof,) and near.dtype == float:
            nl = near.tolist()
            if not math.isfinite(sum(nl)):
                nl = kin.check_q(near, self.dof, "near").tolist()
        else:
            nl = kin.check_q(near, self.dof, "near").tolist()
        pre = nl[: self.n_prefix] if prefix is None else self._prefix_for(Tl, prefix)
        sols = self._scalar.solve(Tl, alpha, pre, within_limits=within_limits, near=nl)
        if not sols:
            raise NoSolutionError(
                f"no IK branch at arm angle {alpha:.6g} rad is within the joint limits"
            )
        return np.array(sols[0])

    def ik_batch(
        self, poses: ArrayLike, arm_angles: ArrayLike, prefix: ArrayLike | None = None
    ) -> _srs.BatchSolution:
        """Closed-form IK of N poses at once, all 8 branches, vectorised.

        Args:
            poses: (N, 4, 4) tool poses.
            arm_angles: (N,) or scalar arm angles (rad).
            prefix: (p,) or (N, p) prefix angles; None: the trunk rule per pose.

        Returns:
            :class:`~safetouch.model.srs.BatchSolution` with ``q`` (N, 8, n),
            ``reachable`` (N,) and ``within_limits`` (N, 8). Unreachable or singular
            poses get zeros (never NaN) and ``reachable = False``.
        """
        fast = self._ik_batch_fast(poses, arm_angles, prefix)
        if fast is not None:
            return fast
        return self._ik_batch_reference(poses, arm_angles, prefix)

    def _ik_batch_fast(
        self, poses: ArrayLike, arm_angles: ArrayLike, prefix: ArrayLike | None
    ) -> _srs.BatchSolution | None:
        """:meth:`ik_batch` by the compiled kernel, or None if the input needs the
        reference path (to raise its exact error)."""
        if not isinstance(poses, np.ndarray) or poses.ndim != 3 or poses.shape[1:] != (4, 4):
            return None
        T = np.ascontiguousarray(poses, dtype=float)
        if not T.flags.writeable:  # numba types read-only arrays separately: copy
            T = T.copy()
        N = T.shape[0]
        a = np.asarray(arm_angles, dtype=float)
        if a.shape not in ((), (N,)):
            return None
        a = np.array(np.broadcast_to(a, (N,)), dtype=float)  # a writeable C copy
        if not np.isfinite(a).all():
            return None
        p = self.n_prefix
        if prefix is None:
            P = np.empty((N, p))
        else:
            P = np.asarray(prefix, dtype=float)
            if P.shape == (p,):
                P = np.broadcast_to(P, (N, p))
            if P.shape != (N, p):
                return None
            P = np.array(P, dtype=float, order="C")  # a copy: the kernel writes the trunk rule
        kern, C, _, _ = self._jit
        q = np.empty((N, 8, p + 7))
        reachable = np.empty(N, dtype=bool)
        within = np.empty((N, 8), dtype=bool)
        if kern.ik_many_threaded(T, a, P, prefix is None, C, q, reachable, within) < 0:
            return None
        return _srs.BatchSolution(q=q, reachable=reachable, within_limits=within)

    def _ik_batch_reference(
        self, poses: ArrayLike, arm_angles: ArrayLike, prefix: ArrayLike | None = None
    ) -> _srs.BatchSolution:
        """:meth:`ik_batch` by the numpy reference :func:`~safetouch.model.srs.solve_batch`."""
        T = _srs.check_pose(poses, batch=True)
        a = np.broadcast_to(np.asarray(arm_angles, dtype=float), (T.shape[0],))
        if not np.isfinite(a).all():
            raise _srs.PoseInputError("arm_angles has a non-finite value")
        if prefix is None:
            prefix = _srs.choose_prefix_batch(self.srs, T)
        return _srs.solve_batch(self.srs, T, a, prefix)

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
        """The redundancy circle (eqs. 3–4) of one pose: a one-pose :class:`Circle`."""
        T = _srs.check_pose(pose)
        pre = np.array(self._prefix_for(T.tolist(), prefix)).reshape(1, self.n_prefix)
        return _srs.circle(self.srs, T[None], pre)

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
        """Arm-angle intervals where every constraint holds (paper §2.3.3 and beyond).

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
            across ±π is split in two.

        Raises:
            UnreachableError, SingularPoseError: as :meth:`ik`.
            NoFeasibleArmAngleError: ``require`` and nothing is feasible.
        """
        if branch is not None and not 0 <= int(branch) < 8:
            raise ValueError(f"branch must be 0–7 or None, got {branch!r}")
        if not math.isfinite(float(margin)) or margin < 0.0:
            raise ValueError(f"margin must be finite and >= 0 (m), got {margin!r}")
        out = self._feasible_fast(
            pose, prefix, branch, obstacles, float(margin), joint_limits, wrist_rule
        )
        if out is None:
            out = self._feasible_reference(
                pose, prefix, branch, obstacles, float(margin), joint_limits, wrist_rule
            )
        if require and len(out) == 0:
            raise NoFeasibleArmAngleError(
                "no arm angle satisfies the constraints "
                f"(branch={branch}, {len(obstacles)} obstacle(s), margin={margin} m)"
            )
        return out

    def _feasible_fast(
        self,
        pose: ArrayLike,
        prefix: ArrayLike | None,
        branch: int | None,
        obstacles: Sequence[Sphere | Capsule],
        margin: float,
        joint_limits: bool,
        wrist_rule: bool,
    ) -> FloatArray | None:
        """:meth:`feasible_arm_angles` by the compiled kernel, or None if the input needs
        the reference path (general array-likes, or an error to raise)."""
        if not (
            type(pose) is np.ndarray
            and pose.dtype == _srs.F64
            and pose.shape == (4, 4)
            and (fl := pose.flags).c_contiguous
            and fl.writeable
        ):
            return None
        if prefix is None:
            pre: FloatArray | None = _srs.NO_ARRAY
        else:
            pre = self._fast_prefix(prefix)
            if pre is None:
                return None
        sph: list[list[float]] = []
        cap: list[list[float]] = []
        for ob in obstacles:
            if isinstance(ob, Sphere):
                c = ob.center
                sph.append([c[0], c[1], c[2], ob.radius + margin])
            elif isinstance(ob, Capsule):
                a, b = ob.a, ob.b
                cap.append([a[0], a[1], a[2], b[0], b[1], b[2], ob.radius])
            else:
                return None
        kern, C, _, _ = self._jit
        status, out = kern.feasible_one(
            pose,
            pre,
            0 if prefix is not None else 1,
            C,
            -1 if branch is None else int(branch),
            np.array(sph, dtype=float) if sph else _aa.NO_SPHERES,
            np.array(cap, dtype=float) if cap else _aa.NO_CAPSULES,
            margin,
            bool(joint_limits),
            bool(wrist_rule),
            _aa.CAPSULE_SAMPLES,
        )
        if status < 0:
            return None
        result: FloatArray = out
        return result

    def _feasible_reference(
        self,
        pose: ArrayLike,
        prefix: ArrayLike | None,
        branch: int | None,
        obstacles: Sequence[Sphere | Capsule],
        margin: float,
        joint_limits: bool,
        wrist_rule: bool,
    ) -> FloatArray:
        """:meth:`feasible_arm_angles` by the numpy reference :func:`arm_angles.feasible`."""
        T = _srs.check_pose(pose)
        pre = np.array(self._prefix_for(T.tolist(), prefix)).reshape(1, self.n_prefix)
        circ = _srs.circle(self.srs, T[None], pre)
        _srs.check_circle(circ)
        K, th4 = _srs.coefficients(self.srs, circ)
        out = _aa.feasible(
            self.srs,
            circ,
            K,
            th4,
            pre[0],
            branch=None if branch is None else int(branch),
            obstacles=obstacles,
            margin=float(margin),
            joint_limits=joint_limits,
            wrist_rule=wrist_rule,
        )
        return out
