"""The scripted person's deliberate press (issue 11): a touch, then a force — never an
impact. Before, the full scripted force drove the 0.3–0.8 kg hand across its 5 cm
standoff, so it arrived at 0.3–1.3 m/s and 136 of 200 randomised presses were stopped
as collisions (the skin's rise rate or the joint torques)."""

from __future__ import annotations

import dataclasses

import numpy as np

from safetouch.sim import load_scenario
from safetouch.sim.runner import Simulation


def test_a_brisk_press_arrives_at_its_touch_speed_and_is_no_collision() -> None:
    """fig6's press made brisk: 30 N ramped in 0.1 s by a heavy 0.8 kg hand arriving at
    0.25 m/s (the top of ISO/TS 15066's quasi-static regime). The fingertip touches at
    ≤ 0.25 m/s (+ the servo's lag); the force then builds no faster than the ramp; no
    stop of any kind — neither the skin's rise rate nor the joint-torque monitor."""
    base = load_scenario("fig6")
    assert base.human is not None
    h = dataclasses.replace(base.human, force=30.0, ramp=0.1, press_speed=0.25, mass=0.8)
    sim = Simulation(dataclasses.replace(base, human=h, duration=1.4))
    d, w = sim.data, sim.world
    touch_t = touch_v = None
    force = []
    while d.time < 1.4:
        s = sim.cycle()
        if touch_t is None and any(w.human_geom in p for p in d.contact.geom.tolist()):
            touch_t, touch_v = s.t, float(d.qvel[w.human_push_dof])
        force.append((s.t, s.contact_force))
    assert touch_t is not None and touch_t > h.press_start
    assert touch_v is not None and touch_v <= 0.25 + 0.05, touch_v
    assert touch_t - h.press_start < 0.3  # reaching in takes ~0.15 s
    t, f = np.array(force).T
    after = t >= touch_t + 0.02  # past the arrival: the ramp, at most 300 N/s
    k = round(0.02 / sim.ctl.dt)
    rate = np.diff(f[after][::k]) / 0.02
    assert rate.max() < 1.3 * h.force / h.ramp, rate.max()
    assert f.max() < sim.cfg.safety.stop_force, f.max()
    assert not sim.ctl.events, sim.ctl.events
