"""URDF and MJCF exports generated from one :class:`RobotDescription`.

Both formats use the same link frames as the kinematics (base-aligned at the joint's
support point in the reference configuration), so joint placements in pinocchio or
MuJoCo equal :meth:`Robot.joint_frames` exactly. Capsules become MJCF capsules and, in
URDF (which has no capsule), a cylinder plus two spheres; cuffs are named cylinders
(``cuff_<name>``) in both. Inertias come from the capsule shapes with the link's mass
spread by volume.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from safetouch.model.description import CapsuleSpec, LinkSpec, RobotDescription
from safetouch.model.lie import FloatArray


def _f(x: float) -> str:
    return f"{x:.12g}"


def _v(a: FloatArray | list[float] | tuple[float, ...]) -> str:
    return " ".join(_f(float(x)) for x in a)


def _rotation_z_to(d: FloatArray) -> FloatArray:
    """A rotation taking +z to the unit vector d."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ d)
    if c > 1.0 - 1e-12:
        return np.eye(3)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    axis = np.cross(z, d)
    s = float(np.linalg.norm(axis))
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _rpy(R: FloatArray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(y) Ry(p) Rx(r))."""
    pitch = math.asin(-max(-1.0, min(1.0, float(R[2, 0]))))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
        yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    else:
        roll = math.atan2(-float(R[1, 2]), float(R[1, 1]))
        yaw = 0.0
    return roll, pitch, yaw


def capsule_inertia(cap: CapsuleSpec, mass: float) -> tuple[FloatArray, FloatArray]:
    """Centre of mass (3,) and inertia (3, 3) about it of a solid capsule, link frame."""
    r, h = cap.radius, cap.length
    v_cyl = math.pi * r * r * h
    v_sph = 4.0 / 3.0 * math.pi * r**3
    m_cyl = mass * v_cyl / (v_cyl + v_sph)
    m_sph = mass - m_cyl
    i_ax = m_cyl * r * r / 2 + m_sph * 2 * r * r / 5
    i_perp = m_cyl * (r * r / 4 + h * h / 12) + m_sph * (2 * r * r / 5 + h * h / 4 + 3 * h * r / 8)
    d = (cap.b - cap.a) / h if h > 0 else np.array([0.0, 0.0, 1.0])
    R = _rotation_z_to(d)
    inertia = R @ np.diag([i_perp, i_perp, i_ax]) @ R.T
    return (cap.a + cap.b) / 2.0, inertia


def link_inertia(link: LinkSpec) -> tuple[FloatArray, FloatArray]:
    """Centre of mass (3,) and inertia (3, 3) about it of a link (mass spread by volume)."""
    if not link.capsules:
        return np.zeros(3), np.eye(3) * 1e-6 * max(link.mass, 1e-3)
    vols = np.array(
        [math.pi * c.radius**2 * c.length + 4 / 3 * math.pi * c.radius**3 for c in link.capsules]
    )
    masses = link.mass * vols / vols.sum()
    parts = [capsule_inertia(c, m) for c, m in zip(link.capsules, masses, strict=True)]
    com = sum(m * p[0] for m, p in zip(masses, parts, strict=True)) / link.mass
    inertia = np.zeros((3, 3))
    for m, (c, ic) in zip(masses, parts, strict=True):
        d = c - com
        inertia += ic + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return np.asarray(com), inertia


def _urdf_geoms(
    link: LinkSpec, cuffs: list[tuple[str, FloatArray, FloatArray, float, float]]
) -> str:
    out = []
    for k, c in enumerate(link.capsules):
        d = (c.b - c.a) / c.length if c.length > 0 else np.array([0.0, 0.0, 1.0])
        rpy = _rpy(_rotation_z_to(d))
        mid = (c.a + c.b) / 2
        shapes = [
            (
                f"{link.name}_capsule{k}",
                mid,
                rpy,
                f'<cylinder radius="{_f(c.radius)}" length="{_f(c.length)}"/>',
            ),
            (
                f"{link.name}_capsule{k}_a",
                c.a,
                (0.0, 0.0, 0.0),
                f'<sphere radius="{_f(c.radius)}"/>',
            ),
            (
                f"{link.name}_capsule{k}_b",
                c.b,
                (0.0, 0.0, 0.0),
                f'<sphere radius="{_f(c.radius)}"/>',
            ),
        ]
        if c.length <= 0:
            shapes = shapes[1:2]
        for name, pos, ang, geom in shapes:
            for tag in ("visual", "collision"):
                out.append(
                    f'    <{tag} name="{name}">\n'
                    f'      <origin xyz="{_v(pos)}" rpy="{_v(ang)}"/>\n'
                    f"      <geometry>{geom}</geometry>\n"
                    f"    </{tag}>"
                )
    for name, mid, d, radius, length in cuffs:
        rpy = _rpy(_rotation_z_to(d))
        out.append(
            f'    <visual name="{name}">\n'
            f'      <origin xyz="{_v(mid)}" rpy="{_v(rpy)}"/>\n'
            f'      <geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>\n'
            f'      <material name="skin"/>\n'
            f"    </visual>"
        )
    return "\n".join(out)


def _cuffs_by_link(
    desc: RobotDescription,
) -> dict[str, list[tuple[str, FloatArray, FloatArray, float, float]]]:
    by: dict[str, list[tuple[str, FloatArray, FloatArray, float, float]]] = {}
    for c in desc.cuffs:
        mid = c.origin + c.axis * (c.length / 2)
        by.setdefault(c.link, []).append((f"cuff_{c.name}", mid, c.axis, c.radius, c.length))
    return by


def to_urdf(desc: RobotDescription) -> str:
    """URDF text of the robot: revolute joints with limits, inertias, capsule geometry."""
    cuffs = _cuffs_by_link(desc)
    parts = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by safetouch from {desc.source}; do not edit. -->",
        f"<robot name={quoteattr(desc.name)}>",
        '  <material name="skin"><color rgba="0.95 0.55 0.2 1"/></material>',
        f'  <link name="{desc.base.name}">',
        _urdf_geoms(desc.base, cuffs.get(desc.base.name, [])),
        "  </link>",
    ]
    parent = desc.base
    for joint, link in zip(desc.joints, desc.links, strict=True):
        com, inertia = link_inertia(link)
        offset = link.T_base_link_ref[:3, 3] - parent.T_base_link_ref[:3, 3]
        parts += [
            f'  <link name="{link.name}">',
            "    <inertial>",
            f'      <origin xyz="{_v(com)}" rpy="0 0 0"/>',
            f'      <mass value="{_f(link.mass)}"/>',
            f'      <inertia ixx="{_f(inertia[0, 0])}" ixy="{_f(inertia[0, 1])}" '
            f'ixz="{_f(inertia[0, 2])}" iyy="{_f(inertia[1, 1])}" iyz="{_f(inertia[1, 2])}" '
            f'izz="{_f(inertia[2, 2])}"/>',
            "    </inertial>",
            _urdf_geoms(link, cuffs.get(link.name, [])),
            "  </link>",
            f'  <joint name="{joint.name}" type="revolute">',
            f'    <parent link="{parent.name}"/>',
            f'    <child link="{link.name}"/>',
            f'    <origin xyz="{_v(offset)}" rpy="0 0 0"/>',
            f'    <axis xyz="{_v(joint.axis)}"/>',
            f'    <limit lower="{_f(joint.lower)}" upper="{_f(joint.upper)}" '
            f'velocity="{_f(joint.velocity)}" effort="200"/>',
            "  </joint>",
        ]
        parent = link
    T = desc.T_base_tool_ref
    rel = T[:3, 3] - parent.T_base_link_ref[:3, 3]
    parts += [
        f'  <link name="{desc.tool_name}"/>',
        f'  <joint name="{desc.tool_name}_fixed" type="fixed">',
        f'    <parent link="{parent.name}"/>',
        f'    <child link="{desc.tool_name}"/>',
        f'    <origin xyz="{_v(rel)}" rpy="{_v(_rpy(T[:3, :3]))}"/>',
        "  </joint>",
        "</robot>",
        "",
    ]
    return "\n".join(p for p in parts if p)


def _quat(R: FloatArray) -> FloatArray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    q = np.array([w, x, y, z])
    return q / np.linalg.norm(q)


def _mjcf_geoms(
    link: LinkSpec, cuffs: list[tuple[str, FloatArray, FloatArray, float, float]], indent: str
) -> list[str]:
    out = []
    for k, c in enumerate(link.capsules):
        name = f"{link.name}_capsule{k}"
        if c.length > 0:
            out.append(
                f'{indent}<geom name="{name}" class="collision" type="capsule" '
                f'fromto="{_v(c.a)} {_v(c.b)}" size="{_f(c.radius)}"/>'
            )
        else:
            out.append(
                f'{indent}<geom name="{name}" class="collision" type="sphere" '
                f'pos="{_v(c.a)}" size="{_f(c.radius)}"/>'
            )
    for name, mid, d, radius, length in cuffs:
        a = mid - d * length / 2
        b = mid + d * length / 2
        out.append(
            f'{indent}<geom name="{name}" class="skin" type="cylinder" '
            f'fromto="{_v(a)} {_v(b)}" size="{_f(radius)}"/>'
        )
    return out


def to_mjcf(desc: RobotDescription, *, kp: float = 400.0, kv: float = 40.0) -> str:
    """MJCF text of the robot with position servos and a ``home`` keyframe.

    Geoms use two default classes: ``collision`` (the link capsules, contype 1 /
    conaffinity 2, so the arm does not collide with itself but with anything of
    conaffinity 1) and ``skin`` (the cuff cylinders, same collision bits, orange).
    Each joint gets a position actuator with gain ``kp`` (N·m/rad) and damping ``kv``
    (N·m·s/rad), its control range the joint's limits.
    """
    cuffs = _cuffs_by_link(desc)
    lines = [
        f"<!-- Generated by safetouch from {desc.source}; do not edit. -->",
        f'<mujoco model="{desc.name}">',
        '  <compiler angle="radian" autolimits="true"/>',
        '  <option timestep="0.001" integrator="implicitfast"/>',
        "  <default>",
        '    <joint damping="2" armature="0.05"/>',
        '    <geom contype="1" conaffinity="2" condim="3" friction="0.8 0.02 0.001"/>',
        '    <default class="collision"><geom rgba="0.6 0.62 0.66 1" group="0"/></default>',
        '    <default class="skin"><geom rgba="0.95 0.55 0.2 1" group="1"/></default>',
        "  </default>",
        "  <worldbody>",
        f'    <body name="{desc.base.name}">',
    ]
    lines += _mjcf_geoms(desc.base, cuffs.get(desc.base.name, []), "      ")
    indent = "      "
    parent = desc.base
    for joint, link in zip(desc.joints, desc.links, strict=True):
        com, inertia = link_inertia(link)
        offset = link.T_base_link_ref[:3, 3] - parent.T_base_link_ref[:3, 3]
        lines.append(f'{indent}<body name="{link.name}" pos="{_v(offset)}">')
        indent += "  "
        full = [
            inertia[0, 0],
            inertia[1, 1],
            inertia[2, 2],
            inertia[0, 1],
            inertia[0, 2],
            inertia[1, 2],
        ]
        lines.append(
            f'{indent}<inertial pos="{_v(com)}" mass="{_f(link.mass)}" fullinertia="{_v(full)}"/>'
        )
        lines.append(
            f'{indent}<joint name="{joint.name}" type="hinge" axis="{_v(joint.axis)}" '
            f'range="{_f(joint.lower)} {_f(joint.upper)}"/>'
        )
        lines += _mjcf_geoms(link, cuffs.get(link.name, []), indent)
        parent = link
    T = desc.T_base_tool_ref
    rel = T[:3, 3] - parent.T_base_link_ref[:3, 3]
    lines.append(
        f'{indent}<site name="{desc.tool_name}" pos="{_v(rel)}" '
        f'quat="{_v(_quat(T[:3, :3]))}" size="0.01"/>'
    )
    for _ in desc.joints:
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ["    </body>", "  </worldbody>", "  <actuator>"]
    for j in desc.joints:
        lines.append(
            f'    <position name="{j.name}" joint="{j.name}" kp="{_f(kp)}" kv="{_f(kv)}" '
            f'ctrlrange="{_f(j.lower)} {_f(j.upper)}"/>'
        )
    lines.append("  </actuator>")
    home = _home_pose(desc)
    lines += [
        "  <keyframe>",
        f'    <key name="home" qpos="{_v(home)}" ctrl="{_v(home)}"/>',
        "  </keyframe>",
        "</mujoco>",
        "",
    ]
    return "\n".join(lines)


def _home_pose(desc: RobotDescription) -> FloatArray:
    """A bent, in-limit pose: elbow and the shoulder and wrist pitches at 40 % of range;
    a joint whose range excludes 0 (the Panda's elbow and wrist) at mid-range."""
    lo = np.array([j.lower for j in desc.joints])
    hi = np.array([j.upper for j in desc.joints])
    q = np.clip(np.zeros(desc.dof), lo, hi)
    p = desc.n_prefix
    for k in (p + 1, p + 3, p + 5):
        q[k] = 0.4 * hi[k] if lo[k] < 0.0 < hi[k] else 0.5 * (lo[k] + hi[k])
    return q
