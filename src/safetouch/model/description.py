"""Robot description files (TOML) → frozen, validated dataclasses.

The format is documented in ``docs/robot-format.md``; the shipped robots live in
``safetouch/robots/*.toml``. Every geometric quantity in a file is given in the base
frame at the reference configuration (all joint angles zero), in metres and radians.
The loader converts link geometry and cuffs to link coordinates: the frame of the link
moved by joint i is the base frame translated to the joint's support point q_i, so
``T_base_link_i(0) = [[I, q_i], [0, 1]]``.

Loading validates everything and raises :class:`~safetouch.errors.RobotDescriptionError`
naming the file, the field and the problem.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from safetouch.errors import RobotDescriptionError
from safetouch.fields import FieldReader
from safetouch.model.arm_geometry import arm_joint_names, general_points, srs_points
from safetouch.model.lie import FloatArray, is_rotation

CUFF_ROLES = ("elbow", "hand", "none")  #: the ``role`` a cuff may declare


def _frozen(a: Any, shape: tuple[int, ...]) -> FloatArray:
    arr = np.array(a, dtype=float).reshape(shape)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class CapsuleSpec:
    """A capsule of link geometry, in link coordinates.

    Attributes:
        a, b: (3,) start and end of the axis segment (m).
        radius: radius (m).
    """

    a: FloatArray
    b: FloatArray
    radius: float

    @property
    def length(self) -> float:
        """Length of the axis segment (m), without the hemispherical caps."""
        return float(np.linalg.norm(self.b - self.a))


@dataclass(frozen=True, eq=False)
class LinkSpec:
    """A rigid link: its collision/visual capsules and mass.

    Attributes:
        name: link name (unique in the robot).
        mass: mass (kg); zero only for the fixed base.
        capsules: geometry in link coordinates.
        T_base_link_ref: (4, 4) link frame in the base frame at the reference configuration.
    """

    name: str
    mass: float
    capsules: tuple[CapsuleSpec, ...]
    T_base_link_ref: FloatArray


@dataclass(frozen=True, eq=False)
class JointSpec:
    """A revolute joint in product-of-exponentials form.

    Attributes:
        name: joint name.
        axis: (3,) unit axis ω in the base frame at the reference configuration.
        point: (3,) a point q on the axis, base frame, reference configuration (m).
        lower, upper: position limits (rad).
        velocity: velocity limit (rad/s).
        acceleration: acceleration limit (rad/s²).
        link: name of the link this joint moves (its child).
    """

    name: str
    axis: FloatArray
    point: FloatArray
    lower: float
    upper: float
    velocity: float
    acceleration: float
    link: str


@dataclass(frozen=True, eq=False)
class CuffSpec:
    """A cylindrical skin cuff on a link, in link coordinates.

    A point on the cuff is ``origin + s·axis + radius·(cos φ·zero + sin φ·(axis × zero))``
    for ``s ∈ [0, length]`` and ``φ ∈ [0, 2π)``; pads split φ into ``pads_around``
    equal sectors (starting at φ = 0) and s into ``pads_along`` equal rings.

    Attributes:
        name: cuff name.
        link: link the cuff is mounted on.
        origin: (3,) the cuff's start on its axis (m, link frame).
        axis: (3,) unit direction of the cuff axis (link frame).
        zero: (3,) unit direction of φ = 0, perpendicular to ``axis`` (link frame).
        length: axial length (m).
        radius: outer radius (m).
        pads_around: number of pads around the circumference.
        pads_along: number of pads along the axis.
        role: ``"elbow"`` (moves the elbow), ``"hand"`` (guides it) or ``"none"`` (senses).
    """

    name: str
    link: str
    origin: FloatArray
    axis: FloatArray
    zero: FloatArray
    length: float
    radius: float
    pads_around: int
    pads_along: int
    role: str = "none"

    @property
    def pad_count(self) -> int:
        """Total number of pads on the cuff."""
        return self.pads_around * self.pads_along


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """Everything a robot file says, validated.

    Attributes:
        name: robot name.
        description: free text.
        source: file the description was read from.
        base: the fixed base link (frame = base frame).
        joints: joints in chain order, prefix joints first, then the 7 SRS joints.
        links: the link moved by each joint, same order as ``joints``.
        prefix: names of the joints before the SRS arm (trunk, shoulder elevation...).
        arm: names of the 7 SRS joints (shoulder ×3, elbow, wrist ×3).
        tool_name: name of the tool frame.
        T_base_tool_ref: (4, 4) tool frame at the reference configuration, g_st(0).
        cuffs: skin cuffs.
        lengths: named segment lengths (m) the file documents, e.g. the paper's l_k.
        shoulder_ref, elbow_ref, wrist_ref: (3,) the three centres, base frame, at q = 0 (m).
        closed_form: the arm is SRS (``arm.srs``: closed-form IK on the redundancy
            circle); False for a general 7-joint arm (``arm.joints``: damped least
            squares and null-space motion, :mod:`safetouch.model.arm_geometry`).
    """

    name: str
    description: str
    source: str
    base: LinkSpec
    joints: tuple[JointSpec, ...]
    links: tuple[LinkSpec, ...]
    prefix: tuple[str, ...]
    arm: tuple[str, ...]
    tool_name: str
    T_base_tool_ref: FloatArray
    cuffs: tuple[CuffSpec, ...]
    lengths: dict[str, float] = field(default_factory=dict)
    shoulder_ref: FloatArray = field(default_factory=lambda: _frozen(np.zeros(3), (3,)))
    elbow_ref: FloatArray = field(default_factory=lambda: _frozen(np.zeros(3), (3,)))
    wrist_ref: FloatArray = field(default_factory=lambda: _frozen(np.zeros(3), (3,)))
    closed_form: bool = True

    @property
    def dof(self) -> int:
        """Number of joints (prefix + 7)."""
        return len(self.joints)

    @property
    def n_prefix(self) -> int:
        """Number of joints before the SRS arm."""
        return len(self.prefix)

    @property
    def upper_arm_length(self) -> float:
        """Shoulder centre to elbow (m)."""
        return float(np.linalg.norm(self.elbow_ref - self.shoulder_ref))

    @property
    def forearm_length(self) -> float:
        """Elbow to wrist centre (m)."""
        return float(np.linalg.norm(self.wrist_ref - self.elbow_ref))

    @property
    def hand_length(self) -> float:
        """Wrist centre to tool point (m)."""
        return float(np.linalg.norm(self.T_base_tool_ref[:3, 3] - self.wrist_ref))

    def link(self, name: str) -> LinkSpec:
        """The link called ``name`` (base included)."""
        for link in (self.base, *self.links):
            if link.name == name:
                return link
        raise KeyError(f"{self.name}: no link named {name!r}")


def _capsules(
    r: FieldReader, d: dict[str, Any], path: str, origin: FloatArray
) -> tuple[CapsuleSpec, ...]:
    raw = d.get("capsules", [])
    if not isinstance(raw, list):
        raise r.fail(f"{path}.capsules", "expected a list of {a, b, radius} tables")
    out = []
    for k, c in enumerate(raw):
        p = f"{path}.capsules[{k}]"
        if not isinstance(c, dict):
            raise r.fail(p, "expected a table {a, b, radius}")
        a = r.vector(c, "a", p)
        b = r.vector(c, "b", p)
        radius = r.number(c, "radius", p, positive=True)
        out.append(CapsuleSpec(_frozen(a - origin, (3,)), _frozen(b - origin, (3,)), radius))
    return tuple(out)


def _translation(p: FloatArray) -> FloatArray:
    T = np.eye(4)
    T[:3, 3] = p
    return _frozen(T, (4, 4))


def _cuff(r: FieldReader, d: dict[str, Any], path: str, links: dict[str, LinkSpec]) -> CuffSpec:
    name = r.string(d, "name", path)
    link_name = r.string(d, "link", path)
    if link_name not in links:
        raise r.fail(f"{path}.link", f"no link named {link_name!r} (links: {sorted(links)})")
    link = links[link_name]
    role = r.get(d, "role", path)
    if role not in CUFF_ROLES:
        raise r.fail(f"{path}.role", f"expected one of {list(CUFF_ROLES)}, got {role!r}")
    k = d.get("capsule", 0)
    if isinstance(k, bool) or not isinstance(k, int):
        raise r.fail(f"{path}.capsule", f"expected an integer index, got {k!r}")
    if not 0 <= k < len(link.capsules):
        raise r.fail(
            f"{path}.capsule",
            f"link {link_name!r} has {len(link.capsules)} capsule(s), no index {k}",
        )
    cap = link.capsules[k]
    if cap.length <= 0.0:
        raise r.fail(f"{path}.capsule", "the capsule has zero length: no axis for a cuff")
    axis = (cap.b - cap.a) / cap.length
    offset = r.number(d, "offset", path, lo=0.0)
    length = r.number(d, "length", path, positive=True)
    if offset + length > cap.length + 1e-9:
        raise r.fail(
            f"{path}.length",
            f"offset + length = {offset + length:.4g} m exceeds the capsule's {cap.length:.4g} m",
        )
    radius = r.number(d, "radius", path, positive=True)
    if radius < cap.radius:
        raise r.fail(
            f"{path}.radius", f"{radius} m is inside the link capsule (radius {cap.radius} m)"
        )
    if "zero_direction" in d:
        zero = r.unit(d, "zero_direction", path)
        if abs(float(zero @ axis)) > 1e-9:
            raise r.fail(f"{path}.zero_direction", "must be perpendicular to the cuff axis")
    else:
        # Deterministic default: the base axis least aligned with the cuff axis, made ⟂.
        e = np.eye(3)[int(np.argmin(np.abs(axis)))]
        zero = e - (e @ axis) * axis
        zero /= np.linalg.norm(zero)
    return CuffSpec(
        name=name,
        link=link_name,
        origin=_frozen(cap.a + offset * axis, (3,)),
        axis=_frozen(axis, (3,)),
        zero=_frozen(zero, (3,)),
        length=length,
        radius=radius,
        pads_around=r.integer(d, "pads_around", path),
        pads_along=r.integer(d, "pads_along", path),
        role=role,
    )


def parse_description(data: dict[str, Any], source: str = "<memory>") -> RobotDescription:
    """Validate parsed TOML data and build a :class:`RobotDescription`.

    Args:
        data: the dictionary ``tomllib`` returns for a robot file.
        source: file name used in error messages.

    Raises:
        RobotDescriptionError: naming the field and what is wrong.
    """
    r = FieldReader(source, RobotDescriptionError)
    name = r.string(data, "name", "")
    description = r.string(data, "description", "", default="")

    base_d = r.table(data, "base", "", required=True)
    base = LinkSpec(
        name=r.string(base_d, "name", "base"),
        mass=0.0,
        capsules=_capsules(r, base_d, "base", np.zeros(3)),
        T_base_link_ref=_frozen(np.eye(4), (4, 4)),
    )

    raw_joints = r.get(data, "joints", "")
    if not isinstance(raw_joints, list) or not raw_joints:
        raise r.fail("joints", "expected a non-empty array of [[joints]] tables")
    joints: list[JointSpec] = []
    links: list[LinkSpec] = []
    seen_links = {base.name}
    for i, jd in enumerate(raw_joints):
        p = f"joints[{i}]"
        if not isinstance(jd, dict):
            raise r.fail(p, "expected a table")
        jname = r.string(jd, "name", p)
        if any(j.name == jname for j in joints):
            raise r.fail(f"{p}.name", f"duplicate joint name {jname!r}")
        axis = r.unit(jd, "axis", p)
        point = r.vector(jd, "point", p)
        lower = r.number(jd, "lower", p)
        upper = r.number(jd, "upper", p)
        if not lower < upper:
            raise r.fail(f"{p}.upper", f"upper limit {upper} must exceed lower limit {lower}")
        if lower < -2 * math.pi or upper > 2 * math.pi:
            raise r.fail(f"{p}.lower", "limits must lie within [-2π, 2π] rad")
        ld = r.table(jd, "link", p, required=True)
        lname = r.string(ld, "name", f"{p}.link")
        if lname in seen_links:
            raise r.fail(f"{p}.link.name", f"duplicate link name {lname!r}")
        seen_links.add(lname)
        joints.append(
            JointSpec(
                name=jname,
                axis=_frozen(axis, (3,)),
                point=_frozen(point, (3,)),
                lower=lower,
                upper=upper,
                velocity=r.number(jd, "velocity", p, positive=True),
                acceleration=r.number(jd, "acceleration", p, positive=True),
                link=lname,
            )
        )
        links.append(
            LinkSpec(
                name=lname,
                mass=r.number(ld, "mass", f"{p}.link", positive=True),
                capsules=_capsules(r, ld, f"{p}.link", point),
                T_base_link_ref=_translation(point),
            )
        )

    arm_d = r.table(data, "arm", "", required=True)
    prefix = r.names(arm_d, "prefix", "arm", "joint names") if "prefix" in arm_d else []
    srs, closed_form = arm_joint_names(r, arm_d)
    order = [j.name for j in joints]
    for nm in (*prefix, *srs):
        if nm not in order:
            raise r.fail("arm", f"unknown joint {nm!r} (joints: {order})")
    if [*prefix, *srs] != order:
        raise r.fail(
            "arm",
            f"prefix + srs must list every joint in chain order {order}, got {[*prefix, *srs]}",
        )
    arm_joints = joints[len(prefix) :]
    shoulder, elbow, wrist = (srs_points if closed_form else general_points)(r, arm_joints)

    tool_d = r.table(data, "tool", "", required=True)
    tool_name = r.string(tool_d, "name", "tool")
    T_tool = np.eye(4)
    T_tool[:3, 3] = r.vector(tool_d, "position", "tool")
    if "rotation" in tool_d:
        rot = r.get(tool_d, "rotation", "tool")
        if not (isinstance(rot, list) and len(rot) == 3):
            raise r.fail("tool.rotation", "expected a 3×3 list of rows")
        rows = [
            r.vector({f"rotation[{k}]": row}, f"rotation[{k}]", "tool") for k, row in enumerate(rot)
        ]
        R = np.array(rows)
        if not is_rotation(R, tol=1e-9):
            raise r.fail("tool.rotation", "not a rotation matrix (orthonormal, det +1)")
        T_tool[:3, :3] = R
    if tool_name in seen_links:
        raise r.fail("tool.name", f"{tool_name!r} is already a link name")

    by_name = {lk.name: lk for lk in (base, *links)}
    elbow_links = [j.link for j in arm_joints[:5]]  # upper arm to forearm: they move with α
    raw_cuffs = data.get("cuffs", [])
    if not isinstance(raw_cuffs, list):
        raise r.fail("cuffs", "expected an array of [[cuffs]] tables")
    cuffs: list[CuffSpec] = []
    for k, cd in enumerate(raw_cuffs):
        if not isinstance(cd, dict):
            raise r.fail(f"cuffs[{k}]", "expected a table")
        c = _cuff(r, cd, f"cuffs[{k}]", by_name)
        if c.role == "elbow" and c.link not in elbow_links:
            raise r.fail(f"cuffs[{k}].role", f"an elbow cuff sits on one of {elbow_links}")
        if any(x.name == c.name for x in cuffs):
            raise r.fail(f"cuffs[{k}].name", f"duplicate cuff name {c.name!r}")
        cuffs.append(c)

    lengths_d = data.get("lengths", {})
    if not isinstance(lengths_d, dict):
        raise r.fail("lengths", "expected a table of named lengths")
    lengths = {k: r.number(lengths_d, k, "lengths") for k in lengths_d}
    known = {"name", "description", "base", "joints", "arm", "tool", "cuffs", "lengths"}
    extra = sorted(set(data) - known)
    if extra:
        raise r.fail(extra[0], f"unknown top-level field (expected one of {sorted(known)})")

    return RobotDescription(
        name=name,
        description=description,
        source=source,
        base=base,
        joints=tuple(joints),
        links=tuple(links),
        prefix=tuple(prefix),
        arm=tuple(srs),
        tool_name=tool_name,
        T_base_tool_ref=_frozen(T_tool, (4, 4)),
        cuffs=tuple(cuffs),
        lengths=lengths,
        shoulder_ref=_frozen(shoulder, (3,)),
        elbow_ref=_frozen(elbow, (3,)),
        wrist_ref=_frozen(wrist, (3,)),
        closed_form=closed_form,
    )


def load_description(path: str | Path) -> RobotDescription:
    """Read and validate a robot TOML file.

    Raises:
        RobotDescriptionError: the file is missing, not valid TOML, or inconsistent.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise RobotDescriptionError(str(path), "", f"cannot read file ({e.strerror})") from e
    except tomllib.TOMLDecodeError as e:
        raise RobotDescriptionError(path.name, "", f"invalid TOML: {e}") from e
    return parse_description(data, path.name)
