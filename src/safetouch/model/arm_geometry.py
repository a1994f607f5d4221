"""The arm's geometry at the reference configuration: shoulder, elbow and wrist points.

A robot file names its seven arm joints either as ``arm.srs`` — an SRS arm (spherical
shoulder, one elbow joint, spherical wrist), checked here so that the closed-form IK
applies — or as ``arm.joints`` — any seven revolute joints (the Franka Panda, whose wrist
axes are offset), which the controller moves by damped least squares and null-space
motion instead (:mod:`safetouch.control.nullspace`). For both the loader derives the
three points the arm's behaviours use: the shoulder centre, the elbow and the wrist
centre (base frame, reference configuration, m).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from safetouch.model.lie import FloatArray

if TYPE_CHECKING:  # pragma: no cover - types only
    from safetouch.fields import FieldReader
    from safetouch.model.description import JointSpec

INTERSECT_TOL = 1e-9
"""How far apart (m) two axes may pass and still count as intersecting."""


def line_intersection(
    p1: FloatArray, d1: FloatArray, p2: FloatArray, d2: FloatArray
) -> tuple[FloatArray, float]:
    """Closest-point midpoint of two lines and their distance (lines not parallel)."""
    c1, c2 = closest_points(p1, d1, p2, d2)
    return (c1 + c2) / 2.0, float(np.linalg.norm(c1 - c2))


def closest_points(
    p1: FloatArray, d1: FloatArray, p2: FloatArray, d2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The mutually closest points of two lines p + t·d (not parallel), on line 1 and 2."""
    n = np.cross(d1, d2)
    nn = float(n @ n)
    w = p2 - p1
    t1 = float(np.cross(w, d2) @ n) / nn
    t2 = float(np.cross(w, d1) @ n) / nn
    return p1 + t1 * d1, p2 + t2 * d2


def spherical_centre(r: FieldReader, joints: Sequence[JointSpec], what: str) -> FloatArray:
    """Common point of three revolute axes (a spherical joint), or a clear error."""
    pts = []
    for i in range(2):
        a, b = joints[i], joints[i + 1]
        if np.linalg.norm(np.cross(a.axis, b.axis)) < 1e-6:
            raise r.fail(
                f"arm.srs ({a.name}, {b.name})",
                f"consecutive {what} axes are parallel; a spherical {what} needs "
                "three axes that meet in one point",
            )
    for i, j in ((0, 1), (1, 2), (0, 2)):
        a, b = joints[i], joints[j]
        if np.linalg.norm(np.cross(a.axis, b.axis)) < 1e-6:
            # Parallel (e.g. roll-pitch-roll at zero): they meet only if collinear.
            off = np.cross(b.point - a.point, a.axis)
            if np.linalg.norm(off) > INTERSECT_TOL:
                raise r.fail(
                    f"arm.srs ({a.name}, {b.name})",
                    f"the {what} axes do not intersect (parallel, "
                    f"{np.linalg.norm(off):.3g} m apart)",
                )
            continue
        c, dist = line_intersection(a.point, a.axis, b.point, b.axis)
        if dist > INTERSECT_TOL:
            raise r.fail(
                f"arm.srs ({a.name}, {b.name})",
                f"the {what} axes do not intersect (closest distance {dist:.3g} m)",
            )
        pts.append(c)
    centre = np.mean(pts, axis=0)
    if max(np.linalg.norm(p - centre) for p in pts) > 1e-7:
        raise r.fail("arm.srs", f"the three {what} axes do not meet in one point")
    return centre


def srs_points(
    r: FieldReader, arm: Sequence[JointSpec]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Shoulder, elbow and wrist centre of an SRS arm, after checking its geometry."""
    shoulder = spherical_centre(r, arm[0:3], "shoulder")
    wrist = spherical_centre(r, arm[4:7], "wrist")
    elbow_j = arm[3]
    sw = wrist - shoulder
    if np.linalg.norm(sw) < 1e-6:
        raise r.fail("arm.srs", "shoulder and wrist centres coincide")
    u = sw / np.linalg.norm(sw)
    if abs(float(elbow_j.axis @ u)) > 1e-9:
        raise r.fail(
            f"arm.srs ({elbow_j.name})",
            "the elbow axis must be perpendicular to the shoulder–wrist line "
            "in the reference configuration",
        )
    elbow, dist = line_intersection(shoulder, u, elbow_j.point, elbow_j.axis)
    if dist > INTERSECT_TOL:
        raise r.fail(
            f"arm.srs ({elbow_j.name})",
            f"the elbow axis misses the shoulder–wrist line by {dist:.3g} m",
        )
    t_el = float((elbow - shoulder) @ u) / float(np.linalg.norm(sw))
    if not 0.0 < t_el < 1.0:
        raise r.fail(f"arm.srs ({elbow_j.name})", "the elbow must lie between shoulder and wrist")
    return shoulder, elbow, wrist


def _axis_meet(r: FieldReader, a: JointSpec, b: JointSpec) -> FloatArray:
    """The point on a's axis closest to b's axis (a's support point if they are parallel)."""
    if np.linalg.norm(np.cross(a.axis, b.axis)) < 1e-6:
        return np.array(a.point, dtype=float)
    return closest_points(a.point, a.axis, b.point, b.axis)[0]


def general_points(
    r: FieldReader, arm: Sequence[JointSpec]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Shoulder, elbow and wrist points of a 7-joint arm without the SRS geometry.

    The shoulder is the point of axis 1 closest to axis 2, the elbow joint 4's support
    point, the wrist the point of axis 5 closest to axis 6 (so it rides on the link
    joint 4 moves, as the kinematics' arm points do). For the Panda these are the
    shoulder centre (0, 0, 0.333), the elbow joint (0.0825, 0, 0.649) and the wrist
    (0, 0, 1.033) m.
    """
    shoulder = _axis_meet(r, arm[0], arm[1])
    elbow = np.array(arm[3].point, dtype=float)
    wrist = _axis_meet(r, arm[4], arm[5])
    if min(np.linalg.norm(elbow - shoulder), np.linalg.norm(wrist - elbow)) < 1e-6:
        raise r.fail("arm.joints", "shoulder, elbow and wrist points must be distinct")
    return shoulder, elbow, wrist


def arm_joint_names(r: FieldReader, arm_d: dict[str, Any]) -> tuple[list[str], bool]:
    """The seven arm joints of ``[arm]`` and whether they form an SRS arm (``arm.srs``)
    rather than a general one (``arm.joints``); exactly one of the two is given."""
    if ("srs" in arm_d) == ("joints" in arm_d):
        raise r.fail("arm", "give exactly one of srs (an SRS arm) or joints (any 7-joint arm)")
    key = "srs" if "srs" in arm_d else "joints"
    names = r.names(arm_d, key, "arm", "joint names")
    if len(names) != 7:
        what = "an SRS arm" if key == "srs" else "the arm"
        raise r.fail(f"arm.{key}", f"{what} has 7 joints, got {len(names)}")
    return names, key == "srs"
