"""The mouse's hand without a browser: the drag's force is the pointer's lead over the
grabbed point where it is now, so a pointer held still is caught up with (the arm comes
to rest under it) and a long drag builds up to a protective stop."""

from __future__ import annotations

import numpy as np

from safetouch.live.hand import FORCE_PER_M
from safetouch.live.loop import LiveLoop

PUSH = np.array([-0.45, 0.89, 0.0]) / np.linalg.norm([-0.45, 0.89, 0.0])  # fig7's push


def press(lead: float) -> tuple[LiveLoop, np.ndarray]:
    """fig7 at rest, then the forearm cuff grabbed at its middle and the pointer held
    still ``lead`` m ahead of it along fig7's push (one pointer move, as a browser sends
    it). Returns the loop (stepped by hand, no thread) and the hand's start (m)."""
    loop = LiveLoop("fig7")
    sim = loop.sim
    for _ in range(50):
        sim.cycle()
    cuff = next(c for c in loop.robot.description.cuffs if c.name == "forearm_cuff")
    b = sim.model.body(cuff.link).id
    grab = cuff.origin + 0.5 * cuff.length * cuff.axis
    at = sim.data.xpos[b] + sim.data.xmat[b].reshape(3, 3) @ grab
    loop.press(cuff.name, grab, PUSH, at + lead * PUSH)
    loop._run_commands()
    return loop, sim.data.site_xpos[sim._tool_site].copy()


def test_a_pointer_held_still_is_caught_up_with() -> None:
    loop, h0 = press(0.06)
    sim = loop.sim
    path = []
    while sim.data.time < 2.5:
        sim.cycle()
        path.append(sim.data.site_xpos[sim._tool_site].copy())
    moved = path[-1] - h0
    assert not sim.ctl.events, sim.ctl.events
    assert np.linalg.norm(moved) > 0.04, moved  # it followed the pointer …
    assert moved @ PUSH / np.linalg.norm(moved) > 0.9, moved  # … along the push …
    rest = np.linalg.norm(path[-1] - path[-150])  # … and is at rest under it (last 0.3 s)
    assert rest < 5e-4, f"still moving: {rest * 1e3:.2f} mm in 0.3 s"
    # the force left is what the guiding's deadband ignores: the lead is ~1 cm
    hand = loop.hand
    assert hand.goal <= loop.sim.cfg.guiding.deadband + 0.5, hand.goal
    assert abs(hand.goal - FORCE_PER_M * hand.lead(sim.data)) < 0.01  # a step ago


def test_a_long_drag_stops_the_arm() -> None:
    loop, _ = press(0.4)
    sim = loop.sim
    while sim.data.time < 2.0 and not sim.ctl.events:
        sim.cycle()
    kinds = [(e.kind, e.reason) for e in sim.ctl.events]
    assert kinds and kinds[0][0] == "stop" and "forearm_cuff" in kinds[0][1], kinds
    assert sim.ctl.mode in ("stopping", "stopped")
