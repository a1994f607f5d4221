"""The scripted person: a hand that goes to a spot on a cuff, presses and lets go.

The hand is a mocap wrist with the hand hanging on three spring-damper slides (the
person's arm, :func:`safetouch.sim.world.build_world`); a force motor on the slide
pointing at the robot pushes with the scripted force, so MuJoCo's contact force on the
cuff follows the profile (up to the damping of the slide). Pushed back behind its rest
position the hand meets the arm's spring (``stiffness``), never a rigid stop. The spot is
where the cuff's inward normal points closest to the push direction; with ``follow`` the
person keeps their hand on that spot of the moving cuff. A ``moving`` hand instead
travels through space at a fixed speed (the impact scenario), a ``pinch`` hand holds its
fingertip still at ``start``; both give way on their springs.

A deliberate press is a touch, not an impact: from ``press_start`` the fingertip reaches
in from its rest 5 cm off the spot on a velocity servo, v = min(0.4, v_p + 15 g) m/s at a
gap g, so it arrives at ``press_speed`` v_p (default 0.2 m/s, ISO/TS 15066's quasi-static
regime ≤ 0.25 m/s); only once it touches does the force build up, following the script
but rising no faster than its ramp, ``force`` / ``ramp``. (Before, the full scripted
force drove the 0.3–0.8 kg hand across the gap: it arrived at 0.3–1.3 m/s and its
arrival spike read as a collision to the skin's rise-rate check and to the joints.)
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from safetouch.errors import ScenarioError
from safetouch.model.lie import FloatArray
from safetouch.model.robot import Robot
from safetouch.sim.scenario import HumanSpec
from safetouch.sim.world import HUMAN_RADIUS, World

_STANDOFF = 0.05  # m between fingertip and cuff when the hand is at rest on its spot
_REACH_SPEED = 0.4  # m/s, the fastest a pressing fingertip reaches in
_REACH_GAIN = 15.0  # 1/s, how the reach slows down with the gap: v = v_p + gain · gap
_REACH_SERVO = 30.0  # N·s/m, the velocity servo of the reaching hand (beside its damping)


Vec3 = tuple[float, float, float]


def _quat_z_to(d: FloatArray | Vec3) -> FloatArray:
    """Quaternion (w, x, y, z) rotating +z onto the unit vector d (scalar arithmetic:
    this runs every physics step)."""
    dx, dy, c = float(d[0]), float(d[1]), float(d[2])
    if c < -1.0 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    # q ∝ (1 + z·d, z × d) with z × d = (−d_y, d_x, 0)
    w = 1.0 + c
    s = 1.0 / math.sqrt(w * w + dx * dx + dy * dy)
    return np.array([w * s, -dy * s, dx * s, 0.0])


class HumanScript:
    """Moves the human hand of a world according to a :class:`HumanSpec`."""

    def __init__(
        self, spec: HumanSpec, robot: Robot, world: World, source: str = "<scenario>"
    ) -> None:
        """Script ``spec`` in ``world``; ``source`` (the scenario file) names errors.

        Raises:
            ScenarioError: ``spec.cuff`` is not a cuff of ``robot`` (and the hand is not
                ``moving`` or ``pinch``).
        """
        cuffs = {c.name: c for c in robot.description.cuffs}
        if spec.cuff not in cuffs and spec.scripted_press:
            raise ScenarioError(
                source, "human.cuff", f"no cuff named {spec.cuff!r} (cuffs: {sorted(cuffs)})"
            )
        self.spec = spec
        self.world = world
        self.cuff = cuffs.get(spec.cuff)
        self._body = world.model.body(self.cuff.link).id if self.cuff else -1
        d = np.asarray(spec.direction, float)
        self.direction = d / np.linalg.norm(d)
        self._start = np.asarray(spec.start, float) if not spec.scripted_press else np.zeros(3)
        self._quat = _quat_z_to(self.direction)
        self._colliding: bool | None = None  # the hand geom's collision flags, once set
        self._touched = False  # a pressing fingertip has arrived on the cuff
        self._push = 0.0  # N, the press force of the last step once touched
        self._dt = float(world.model.opt.timestep)
        # _spot's inputs as Python floats: push direction (base), cuff axis and the point
        # on the axis at ``along`` (link frame)
        c = self.cuff
        self._direction_list = self.direction.tolist()
        self._axis_list = c.axis.tolist() if c is not None else [0.0, 0.0, 1.0]
        self._spot_axis_list = (
            (c.origin + spec.along * c.length * c.axis).tolist() if c is not None else [0.0] * 3
        )

    def force_at(self, t: float) -> float:
        """The press force the script asks for at time t (N)."""
        s = self.spec
        t0, r, h = s.press_start, max(s.ramp, 1e-9), s.hold
        if t < t0 or t > t0 + r + h + r:
            return 0.0
        if t < t0 + r:
            return s.force * (t - t0) / r
        if t <= t0 + r + h:
            return s.force
        return s.force * (t0 + 2 * r + h - t) / r

    def _spot(self, data: mujoco.MjData) -> tuple[Vec3, Vec3]:
        """Spot on the cuff surface and the inward normal there, world frame (m; unit)."""
        assert self.cuff is not None
        # scalar arithmetic: this runs every physics step, on 3-vectors
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = data.xmat[self._body].tolist()
        dx, dy, dz = self._direction_list
        ax, ay, az = self._axis_list
        # d_link = Rᵀ d, its part perpendicular to the cuff axis, normalised
        lx = r00 * dx + r10 * dy + r20 * dz
        ly = r01 * dx + r11 * dy + r21 * dz
        lz = r02 * dx + r12 * dy + r22 * dz
        along = lx * ax + ly * ay + lz * az
        lx, ly, lz = lx - along * ax, ly - along * ay, lz - along * az
        k = 1.0 / math.sqrt(lx * lx + ly * ly + lz * lz)
        ix, iy, iz = lx * k, ly * k, lz * k
        # the spot on the surface, link frame, then both in the world frame
        cx, cy, cz = self._spot_axis_list
        r = self.cuff.radius
        px, py, pz = cx - r * ix, cy - r * iy, cz - r * iz
        ox, oy, oz = data.xpos[self._body].tolist()
        spot = (
            r00 * px + r01 * py + r02 * pz + ox,
            r10 * px + r11 * py + r12 * pz + oy,
            r20 * px + r21 * py + r22 * pz + oz,
        )
        inward = (
            r00 * ix + r01 * iy + r02 * iz,
            r10 * ix + r11 * iy + r12 * iz,
            r20 * ix + r21 * iy + r22 * iz,
        )
        return spot, inward

    def apply(self, data: mujoco.MjData) -> None:
        """Place the hand and set the push force for the next physics step."""
        s, w = self.spec, self.world
        t = float(data.time)
        if not s.scripted_press:
            travel = s.speed * min(max(t - s.press_start, 0.0), s.hold) if s.moving else 0.0
            data.mocap_pos[w.human_mocap] = self._start + self.direction * travel
            data.mocap_quat[w.human_mocap] = self._quat
            data.ctrl[w.human_act] = 0.0  # the springs of the arm hold the hand
            return
        # While positioning, the hand passes through nothing: it only collides once it is
        # in place in front of its spot.
        on = t >= s.approach
        if on != self._colliding:
            self.world.model.geom_contype[w.human_geom] = 2 if on else 0
            self.world.model.geom_conaffinity[w.human_geom] = 1 if on else 0
            self._colliding = on
        if s.follow or t < s.press_start:
            # scalar arithmetic on 3-vectors (this runs every physics step)
            (sx, sy, sz), inward = self._spot(data)
            nx, ny, nz = inward
            off = HUMAN_RADIUS + _STANDOFF
            rest = (sx - nx * off, sy - ny * off, sz - nz * off)
            if t < s.approach:
                # The person starts 40 cm off the spot and comes in along the normal, so
                # the hand never passes through the arm.
                far = (sx - nx * 0.4, sy - ny * 0.4, sz - nz * 0.4)
                a = t / s.approach
                b = 1 - a
                rest = (
                    b * far[0] + a * rest[0],
                    b * far[1] + a * rest[1],
                    b * far[2] + a * rest[2],
                )
            data.mocap_pos[w.human_mocap] = rest
            data.mocap_quat[w.human_mocap] = _quat_z_to(inward)
        f = self.force_at(t)
        if s.force > 0.0 and t >= s.press_start:
            push = self._press(data, t, f)
        else:  # not pressing (or the live hand, whose force_at is the whole press)
            push = f if f > 0 else -3.0  # pulled back when not pressing
        q = float(data.qpos[w.human_push_qpos])
        if q < 0.0:  # pushed back behind the rest position: the arm's spring
            push -= s.stiffness * q
        data.ctrl[w.human_act] = push

    def _press(self, data: mujoco.MjData, t: float, f: float) -> float:
        """The push (N) of a scripted press at time t ≥ ``press_start`` with the
        script's force ``f``: reach in until the fingertip touches, then the force."""
        s, w = self.spec, self.world
        if not self._touched:
            tip = w.human_geom
            if data.ncon and any(tip in pair for pair in data.contact.geom.tolist()):
                self._touched = True
            elif f <= 0.0:
                return -3.0  # the press is over before the finger arrived
            else:
                spot, inward = self._spot(data)
                gap = (
                    float((np.array(spot) - data.geom_xpos[tip]) @ np.array(inward)) - HUMAN_RADIUS
                )
                v_goal = min(_REACH_SPEED, s.press_speed + _REACH_GAIN * max(gap, 0.0))
                v = float(data.qvel[w.human_push_dof])
                return s.arm_damping * v_goal + _REACH_SERVO * (v_goal - v)
        if f <= 0.0:
            self._push = 0.0
            return -3.0  # let go
        rate = s.force / max(s.ramp, self._dt)
        self._push = min(f, self._push + rate * self._dt)
        return self._push

    def position(self, data: mujoco.MjData) -> FloatArray:
        """Fingertip position (m)."""
        return data.geom_xpos[self.world.human_geom].copy()
