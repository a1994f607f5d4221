"""A drag on a pad reaches the loop from viser's event loop, in the browser's order."""

from __future__ import annotations

import asyncio
import inspect
import math
import socket
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np


def test_pad_drags_are_coroutines_run_in_message_order(tmp_path: Path) -> None:
    """viser awaits a coroutine handler on its event loop as each message comes in; a
    plain one goes to its thread pool (a thread hand-off per click, and messages that
    can overtake each other). Run in order, start → update → end presses, then lets go."""
    from safetouch.live.app import LiveApp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    app = LiveApp("fig7", port=port, out=tmp_path)
    try:
        loop = app.loop
        cuff = next(c for c in loop.sim.skin.layout.cuffs if c.name == "forearm_cuff")
        node = app.scene._pads[loop.sim.skin.layout.board_pad(cuff.name, 0)]
        callbacks = [entry.callback for entry in node._impl.drag_cb]
        assert callbacks and all(inspect.iscoroutinefunction(cb) for cb in callbacks)
        body = loop.sim.model.body(cuff.link).id
        grab = np.asarray(loop.frame.xpos[body], float)
        push = np.array([0.0, 0.05, 0.0])

        async def drag() -> None:
            for phase in ("start", "update", "end"):
                event = SimpleNamespace(
                    phase=phase, start_position=tuple(grab), end_position=tuple(grab + push)
                )
                for cb in callbacks:
                    await cb(event)

        sent = time.perf_counter()
        asyncio.run(drag())
        assert app.last_drag is not None and app.last_drag[0] == "forearm_cuff"
        assert app.drag_direction is None  # the end came last

        def let_go() -> bool:  # the release ran in the loop, after the presses
            return loop.released_at > sent and loop.hand.lead(loop.sim.data) == 0.0

        end = time.monotonic() + 30.0
        while not let_go() and time.monotonic() < end:
            time.sleep(0.01)
        assert let_go(), "the hand still follows a pointer after the mouse-up"
        start, stop = loop.sim.press  # the press began, and ends after the mouse-up
        assert math.isfinite(start) and start < stop < math.inf
    finally:
        app.close()
