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

import mujoco
import numpy as np

from safetouch import jit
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

_KERNELS = "safetouch.sim.hand_kernels"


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
        jit.warm_up(_KERNELS)
        k = jit.kernels(_KERNELS)
        self._quat = np.zeros(4)  # the wrist's turn of a hand that does not follow a spot
        ux, uy, uz = self.direction.tolist()
        k.quat_z_to_into(ux, uy, uz, self._quat)
        self._colliding: bool | None = None  # the hand geom's collision flags, once set
        self._touched = False  # a pressing fingertip has arrived on the cuff
        self._push = 0.0  # N, the press force of the last step once touched
        self._dt = dt = float(world.model.opt.timestep)
        # the press force's largest rise per step once touched, force / ramp · dt (N)
        self._rise = spec.force / max(spec.ramp, dt) * dt
        # the spot's inputs (spot_into): push direction (world frame), cuff axis and the
        # point on the axis at ``along`` (link frame), radius
        c = self.cuff
        self._cuff_args = (
            self._body,
            np.ascontiguousarray(self.direction),
            np.array(c.axis if c is not None else (0.0, 0.0, 1.0), float),
            (c.origin + spec.along * c.length * c.axis) if c is not None else np.zeros(3),
            float(c.radius) if c is not None else 0.0,
        )
        # their arguments always have the example's types (MjData's arrays, the above):
        # the compiled entry points skip numba's dispatch
        spot_example, place_example = k.example()
        self._spot_into = jit.entry_point(k.spot_into, *spot_example)
        self._place_hand = jit.entry_point(k.place_hand, *place_example)
        self._spot6 = np.zeros(6)  # spot (3,) m and inward normal (3,), world frame
        self._views_of: mujoco.MjData | None = None  # the MjData of _views
        self._views: tuple[np.ndarray, ...] = ()
        self._scripted = spec.scripted_press  # (a property of the spec: read once)
        self._place_args: tuple[object, ...] = ()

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

    def _data_views(self, data: mujoco.MjData) -> tuple[np.ndarray, ...]:
        """``data``'s arrays the hand reads and writes (fetched once per ``MjData``: each
        attribute read builds a numpy wrapper): xmat, xpos, mocap_pos, mocap_quat, ctrl,
        qpos, qvel, geom_xpos."""
        if self._views_of is not data:
            d, w = data, self.world
            self._views = (
                d.xmat,
                d.xpos,
                d.mocap_pos,
                d.mocap_quat,
                d.ctrl,
                d.qpos,
                d.qvel,
                d.geom_xpos,
            )
            self._views_of = data
            # place_hand's arguments after the time
            self._place_args = (
                d.xmat, d.xpos, self._cuff_args, HUMAN_RADIUS + _STANDOFF,
                float(self.spec.approach), int(w.human_mocap), d.mocap_pos, d.mocap_quat,
                self._spot6,
            )  # fmt: skip
        return self._views

    def _spot(self, data: mujoco.MjData) -> tuple[Vec3, Vec3]:
        """Spot on the cuff surface and the inward normal there, world frame (m; unit):
        :func:`~safetouch.sim.hand_kernels.spot_into`."""
        assert self.cuff is not None
        xmat, xpos = self._data_views(data)[:2]
        out = self._spot6
        self._spot_into(xmat, xpos, self._cuff_args, out)
        sx, sy, sz, nx, ny, nz = out.tolist()
        return (sx, sy, sz), (nx, ny, nz)

    def apply(self, data: mujoco.MjData) -> None:
        """Place the hand and set the push force for the next physics step."""
        s, w = self.spec, self.world
        t = float(data.time)
        views = self._views if self._views_of is data else self._data_views(data)
        _, _, mocap_pos, mocap_quat, ctrl, qpos, _, _ = views
        if not self._scripted:
            travel = s.speed * min(max(t - s.press_start, 0.0), s.hold) if s.moving else 0.0
            mocap_pos[w.human_mocap] = self._start + self.direction * travel
            mocap_quat[w.human_mocap] = self._quat
            ctrl[w.human_act] = 0.0  # the springs of the arm hold the hand
            return
        # While positioning, the hand passes through nothing: it only collides once it is
        # in place in front of its spot.
        on = t >= s.approach
        if on != self._colliding:
            self.world.model.geom_contype[w.human_geom] = 2 if on else 0
            self.world.model.geom_conaffinity[w.human_geom] = 1 if on else 0
            self._colliding = on
        if s.follow or t < s.press_start:
            # at rest in front of the spot, coming in from 40 cm off during the approach
            self._place_hand(t, *self._place_args)
        f = self.force_at(t)
        if s.force > 0.0 and t >= s.press_start:
            push = self._press(data, t, f)
        else:  # not pressing (or the live hand, whose force_at is the whole press)
            push = f if f > 0 else -3.0  # pulled back when not pressing
        q = float(qpos[w.human_push_qpos])
        if q < 0.0:  # pushed back behind the rest position: the arm's spring
            push -= s.stiffness * q
        ctrl[w.human_act] = push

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
        self._push = push = min(f, self._push + self._rise)
        return push

    def position(self, data: mujoco.MjData) -> FloatArray:
        """Fingertip position (m)."""
        return self._data_views(data)[7][self.world.human_geom].copy()
