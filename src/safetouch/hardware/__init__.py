"""Real robots behind the :class:`~safetouch.control.robot_interface.RobotInterface`.

``hardware.franka``: a Franka Emika Panda (or FR3) through ``pylibfranka`` (extra
``franka``), imported lazily — ``import safetouch.hardware`` needs no vendor library.
``hardware.ideal``: an ideal arm answering at 1 kHz by the wall clock (``drive``'s loop
without a robot or simulator). ``hardware.timing``: how such a loop keeps time.
"""

from __future__ import annotations

__all__: list[str] = []
