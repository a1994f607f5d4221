"""The simulation's ground truth of touch: which bodies press on the robot, and how hard.

:class:`ContactScan` reads MuJoCo's contacts after each physics step. Over one control
cycle it keeps the largest normal force of any robot contact, each partner body's largest
total force on the robot (the contact forces of that partner summed as vectors in the
world frame, ``f = Σ (f_n n + f_t1 t1 + f_t2 t2)``), and whether any contact was
*unplanned*: anything but the person's deliberate press on a skin cuff (partner 0, the
person, touching a cuff geom while the scenario's press lasts). The robot's base resting
on the table is no contact. ``safetouch run`` records these per cycle; the live sim node
publishes them as ``/sim/contact_force/<body>``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from safetouch.sim.scenario import Scenario
from safetouch.sim.world import World

PRESS_RELEASE_S = 0.1
"""How long (s) after its scripted release the person's hand still counts as the
deliberate press (it takes that long to leave the cuff)."""


def press_window(scenario: Scenario) -> tuple[float, float]:
    """(start, end) s in which the person's contact with a cuff is the deliberate press;
    (inf, -inf) when the scenario scripts none."""
    h = scenario.human
    if h is None or not h.scripted_press:
        return (math.inf, -math.inf)
    return (h.press_start, h.press_window()[1] + PRESS_RELEASE_S)


class ContactScan:
    """Per-cycle contact forces on the robot, from MuJoCo's contacts (see the module).

    Args:
        world: the world (its robot, cuff and base geoms and the partner of each geom).
        press: (start, end) s of the person's deliberate press; (inf, -inf) for none.
    """

    def __init__(self, world: World, press: tuple[float, float]) -> None:
        m = world.model
        self.model = m
        self.partners = tuple(world.partners)
        self.is_robot = [False] * m.ngeom
        """geom id → whether the geom is part of the robot."""
        for g in world.robot_geoms.tolist():
            self.is_robot[g] = True
        self._partner = world.geom_partner.tolist()  # geom id → index into partners, -1
        self._is_cuff = [g in world.cuff_geoms for g in range(m.ngeom)]
        self._is_base = [g in world.base_geoms for g in range(m.ngeom)]
        self._table = self.partners.index("table")
        self.press = press
        self._f6 = np.zeros(6)
        self.peak = 0.0
        """Largest normal force (N) of any robot contact this cycle."""
        self.body_peak = [0.0] * len(self.partners)
        """Per partner, its largest total force (N) on the robot this cycle."""
        self.unplanned = False
        """Whether a contact other than the deliberate press happened this cycle."""

    def begin(self) -> None:
        """Start a control cycle (forget the previous cycle's peaks)."""
        self.peak = 0.0
        self.body_peak = [0.0] * len(self.partners)
        self.unplanned = False

    def step(self, d: mujoco.MjData) -> None:
        """Add the contacts of the physics step just taken."""
        if not d.ncon:
            return  # nothing touches (the common case): no contact to scan
        m, f6 = self.model, self._f6
        is_robot, partner, is_cuff, is_base = (
            self.is_robot,
            self._partner,
            self._is_cuff,
            self._is_base,
        )
        totals: dict[int, list[float]] = {}
        deliberate: bool | None = None  # in the press window (read once it matters)
        con = d.contact  # one wrapper per step (each attribute read builds one)
        frame = None
        peak = self.peak
        # a few contacts per step: a Python scan beats array calls on (ncon, 2)
        for i, (g1, g2) in enumerate(con.geom.tolist()):
            if not (is_robot[g1] or is_robot[g2]):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            fn, ft1, ft2 = f6.tolist()[:3]
            peak = max(peak, fn)
            rg, og = (g1, g2) if is_robot[g1] else (g2, g1)
            p = partner[og]
            if p < 0 or (p == self._table and is_base[rg]):
                continue  # the base is bolted to the table
            if p == 0 and is_cuff[rg]:
                if deliberate is None:
                    deliberate = self.press[0] <= float(d.time) <= self.press[1]
                if not deliberate:
                    self.unplanned = True
            else:
                self.unplanned = True
            if frame is None:
                frame = con.frame
            n0, n1, n2, s0, s1, s2, u0, u1, u2 = frame[i].tolist()  # normal, tangents
            acc = totals.get(p)
            if acc is None:
                acc = totals[p] = [0.0, 0.0, 0.0]
            acc[0] += fn * n0 + ft1 * s0 + ft2 * u0
            acc[1] += fn * n1 + ft1 * s1 + ft2 * u1
            acc[2] += fn * n2 + ft1 * s2 + ft2 * u2
        self.peak = peak
        peaks = self.body_peak
        for p, (fx, fy, fz) in totals.items():
            peaks[p] = max(peaks[p], math.sqrt(fx * fx + fy * fy + fz * fz))


__all__ = ["PRESS_RELEASE_S", "ContactScan", "press_window"]
