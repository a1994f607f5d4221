"""The oracle of ``cdr.joint_state``: a ``sensor_msgs/msg/JointState`` built from rosbags'
own message classes, for rosbags' serialiser (``messages.serialize``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from safetouch.ros import messages as M


def joint_state(
    t: float,
    names: Sequence[str],
    position: npt.ArrayLike | None = None,
    velocity: npt.ArrayLike | None = None,
    effort: npt.ArrayLike | None = None,
    frame_id: str = "",
) -> M.Message:
    """The JointState at ``t`` (s) of the joints ``names``: positions (rad), velocities
    (rad/s), efforts (N·m); a missing array empty."""
    arrays = [np.array([] if a is None else a, np.float64) for a in (position, velocity, effort)]
    cls = M.typestore().types["sensor_msgs/msg/JointState"]
    return cls(M.header(t, frame_id), list(names), *arrays)
