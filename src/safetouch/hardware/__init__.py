"""Real robots behind the :class:`~safetouch.control.robot_interface.RobotInterface`.

``hardware.franka``: a Franka Emika Panda (or FR3) through ``pylibfranka`` (extra
``franka``), imported lazily — ``import safetouch.hardware`` needs no vendor library.
"""

from __future__ import annotations

__all__: list[str] = []
