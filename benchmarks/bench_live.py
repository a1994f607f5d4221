"""The live app's click latency, hop by hop: mouse-up in a headless Chromium → the
simulation's next physics step.

    python benchmarks/bench_live.py [--quick] [--cycles N] [--cuff forearm_cuff]

Starts ``LiveApp("fig7")`` in this process on a free port and one headless Chromium page
(the browser test's flags and init script, tests/live/conftest.py), then presses and
releases a cuff ``--cycles`` times (30; ``--quick``: 10) — a 3 cm drag, alternately one
way and back so the arm stays in view — and stamps every mouse-up on one clock,
``time.perf_counter`` of this process (the page's ``performance.now()`` is mapped onto
it by the round trip of ``page.evaluate`` with the smallest delay, re-measured before
every click):

=========== ==========================================================================
``sent``    just before Playwright sends the mouse-up to Chromium
``event``   the event's own time stamp (Chromium's input pipeline took it)
``page``    the page's first ``pointerup`` listener (capture, on the window)
``worker``  the page posts viser's drag-end message to its websocket worker
``recv``    the message comes out of ``websocket.recv()`` in viser's event loop thread
``handler`` our drag handler (``RobotScene`` → ``LiveApp._on_cuff_drag``) starts
``submit``  the release is queued for the loop's thread (``LiveLoop.submit``)
``loop``    the loop's thread runs the release (the person's hand lets go)
``step``    the first physics step after it (``MouseHand.apply``)
=========== ==========================================================================

It prints each hop's median, p90 and max (ms), the whole page → step and sent → step,
and for the slowest clicks which hop took the time. The load average is printed beside
the figures (2 cores shared with other work make them noisy). Not part of ``make test``
(about a minute); ``make bench`` runs it.
"""

from __future__ import annotations

import argparse
import gc
import itertools
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "live"))

from test_live_app import (  # noqa: E402
    FOREARM_PUSH,
    VIEW_TEST,
    Live,
    clock_offset,
    free_port,
    open_live,
    schedstat,
)

from conftest import launch  # noqa: E402

HOPS = (
    "sent",
    "event",
    "page",
    "worker",
    "ws.send",
    "data",
    "recv",
    "handler",
    "submit",
    "loop",
    "step",
)
#: Stamps the page's side of each mouse-up (performance.now(), ms): the event's time
#: stamp and its first listener, and when viser's drag-end message goes to its worker.
PROBE_JS = """
(() => {
  const now = () => performance.timeOrigin + performance.now();
  window.__probe = [];
  window.__sends = {};
  let posts = 0;
  window.addEventListener("pointerup", (e) => {
    window.__probe.push({
      event: performance.timeOrigin + e.timeStamp, page: now(), worker: null, n: -1});
  }, true);
  const post = Worker.prototype.postMessage;
  Worker.prototype.postMessage = function (data, ...rest) {
    const m = data && data.type === "send" ? data.message : null;
    const out = post.call(this, data, ...rest);
    if (m) posts += 1;
    if (m && m.type === "SceneNodeDragMessage" && m.phase === "end") {
      const last = window.__probe[window.__probe.length - 1];
      if (last && last.worker === null) { last.worker = now(); last.n = posts; }
    }
    return out;
  };
  // viser's websocket worker: stamp each ws.send, in order
  const channel = new BroadcastChannel("safetouch-probe");
  channel.onmessage = (e) => { window.__sends[e.data.n] = e.data.t; };
  const W = window.Worker;
  const Stamped = function (url, opts) {
    const pre = `(() => {
      const ch = new BroadcastChannel("safetouch-probe");
      const send = WebSocket.prototype.send;
      let n = 0;
      WebSocket.prototype.send = function (d) {
        const r = send.call(this, d);
        n += 1;
        ch.postMessage({n: n, t: performance.timeOrigin + performance.now()});
        return r;
      };
    })();
    ${opts && opts.type === "module" ? "import" : "importScripts"}(${
      JSON.stringify(String(url))});`;
    return new W(URL.createObjectURL(new Blob([pre], {type: "text/javascript"})), opts);
  };
  Stamped.prototype = W.prototype;
  window.Worker = Stamped;
})();
"""


class Stamps:
    """The app-side stamps of the click under way (perf_counter s)."""

    def __init__(self) -> None:
        self.now: dict[str, float] = {}
        self.last_data = 0.0  # when bytes last came in on the websocket

    def mark(self, hop: str) -> None:
        if hop not in self.now:
            self.now[hop] = time.perf_counter()


def instrument(app: Any, stamps: Stamps) -> None:
    """Stamp viser's receive, our handler, the submit, the loop's release and the next
    physics step (wrappers around the app's own objects; viser's consumer is patched
    before the page connects)."""
    import viser.infra._infra as infra
    from viser import _messages

    consumer = infra._message_consumer

    async def stamped_consumer(websocket: Any, handle: Any, message_class: Any) -> None:
        while True:
            raw = await websocket.recv()
            at = time.perf_counter()
            message = message_class.deserialize(raw)
            if isinstance(message, _messages.SceneNodeDragMessage) and message.phase == "end":
                stamps.now.setdefault("recv", at)
                stamps.now.setdefault("data", stamps.last_data)
            handle(message)

    infra._message_consumer = stamped_consumer  # type: ignore[assignment]
    del consumer
    from websockets.asyncio.connection import Connection

    received = Connection.data_received

    def stamped_received(self: Any, data: bytes) -> None:
        stamps.last_data = time.perf_counter()
        received(self, data)

    Connection.data_received = stamped_received  # type: ignore[method-assign]
    scene = app.scene
    on_drag = scene.on_drag

    def handler(cuff: str, phase: str, *args: Any) -> None:
        if phase == "end":
            stamps.mark("handler")
        on_drag(cuff, phase, *args)

    scene.on_drag = handler
    loop = app.loop
    submit = loop.submit

    def stamped_submit(command: Any) -> None:
        if getattr(command, "__qualname__", "").startswith("LiveLoop.release"):
            stamps.mark("submit")
        submit(command)

    loop.submit = stamped_submit
    hand = loop.hand
    apply = hand.apply

    def stamped_apply(data: Any) -> None:
        if loop.released_at > stamps.now.get("sent", np.inf):
            stamps.mark("step")
        apply(data)

    hand.apply = stamped_apply


class Pauses:
    """Garbage collections (start, s taken, generation) and how long each thread of this
    process waited for a core (its run-queue wait, /proc schedstat)."""

    def __init__(self) -> None:
        self.gcs: list[tuple[float, float, int]] = []
        self._t0 = 0.0
        gc.callbacks.append(self._gc)

    def _gc(self, phase: str, info: dict[str, int]) -> None:
        now = time.perf_counter()
        if phase == "start":
            self._t0 = now
        else:
            self.gcs.append((self._t0, now - self._t0, info["generation"]))

    def gc_within(self, a: float, b: float) -> tuple[float, int]:
        """s of garbage collection that overlapped [a, b], and the oldest generation."""
        took, gen = 0.0, -1
        for t0, dt, g in self.gcs:
            if t0 < b and t0 + dt > a:
                took += min(t0 + dt, b) - max(t0, a)
                gen = max(gen, g)
        return took, gen

    @staticmethod
    def waits() -> dict[str, float]:
        """Run-queue wait so far (s) of each named thread of this process."""
        names = {t.native_id: t.name for t in threading.enumerate()}
        out: dict[str, float] = {}
        for task in Path("/proc/self/task").iterdir():
            tid = int(task.name)
            wait = schedstat(tid)[1]
            if np.isnan(wait):
                continue
            name = names.get(tid, "?")
            name = "viser pool" if name.startswith("ThreadPoolExecutor") else name
            out[name] = out.get(name, 0.0) + wait
        return out


def click(
    live: Live, push: np.ndarray, length: float, stamps: Stamps, pauses: Pauses
) -> dict[str, float]:
    """One press and release of the forearm cuff; the stamps of its mouse-up (s)."""
    loop = live.app.loop
    _, (x0, y0), (x1, y1) = live.drag_line(CUFF, push, length)
    mouse = live.page.mouse
    mouse.move(x0, y0)
    mouse.down()
    mouse.move(x0 + 0.2 * (x1 - x0), y0 + 0.2 * (y1 - y0), steps=2)
    mouse.move(x1, y1, steps=2)
    live.wait(lambda: loop.hand.pressing, 30, "the press")
    t0 = live.frame.t
    live.wait(lambda: live.frame.t > t0 + 0.25, 30, "the hold")
    offset = clock_offset(live.page)
    stamps.now.clear()
    w0 = pauses.waits()
    stamps.now["sent"] = time.perf_counter()
    mouse.up()
    released_from = stamps.now["sent"]
    live.wait(lambda: loop.released_at > released_from, 30, "the release in the loop")
    stamps.now["loop"] = loop.released_at
    live.wait(lambda: "step" in stamps.now, 30, "the next physics step")
    w1 = pauses.waits()
    waits = {k: 1e3 * (v - w0.get(k, 0.0)) for k, v in w1.items()}
    page = live.page.evaluate("window.__probe[window.__probe.length - 1]")
    sends = live.page.evaluate("window.__sends")
    if str(page["n"]) in sends:
        page["ws.send"] = sends[str(page["n"])]
    out = dict(stamps.now)
    for hop in ("event", "page", "worker", "ws.send"):
        if page.get(hop) is not None:
            out[hop] = offset + float(page[hop]) / 1e3
    took, gen = pauses.gc_within(out["page"], out["step"])
    out["gc ms"], out["gc gen"] = 1e3 * took, gen
    WAITS.append(waits)
    return out


#: Per click: ms each thread waited for a core from the mouse-up's send to the step.
WAITS: list[dict[str, float]] = []


CUFF = "forearm_cuff"


def report(rows: list[dict[str, float]]) -> None:
    hops = [h for h in HOPS if all(h in r for r in rows)]
    print(f"\n{len(rows)} mouse-ups, load average {os.getloadavg()[0]:.2f} (2 cores)")
    print(f"{'hop (ms)':<22} {'median':>8} {'p90':>8} {'max':>8}")
    gaps = {}
    for a, b in itertools.pairwise(hops):
        gaps[f"{a} → {b}"] = np.array([1e3 * (r[b] - r[a]) for r in rows])
    gaps["page → step (total)"] = np.array([1e3 * (r["step"] - r["page"]) for r in rows])
    gaps["sent → step (total)"] = np.array([1e3 * (r["step"] - r["sent"]) for r in rows])
    for name, g in gaps.items():
        print(f"{name:<22} {np.median(g):8.1f} {np.percentile(g, 90):8.1f} {g.max():8.1f}")
    total = gaps["page → step (total)"]
    print("\nthe slowest page → step, by hop (ms):")
    for i in np.argsort(-total)[:6]:
        parts = ", ".join(
            f"{k.split(' → ')[1]} {g[i]:.1f}" for k, g in gaps.items() if "total" not in k
        )
        gc_part = f"gc {rows[i]['gc ms']:.0f} ms (gen {rows[i]['gc gen']:.0f})"
        print(f"  {total[i]:6.1f}: {parts}; {gc_part}")
        if i < len(WAITS):
            busy = sorted(WAITS[i].items(), key=lambda kv: -kv[1])[:4]
            print("          waited for a core: " + ", ".join(f"{k} {v:.1f}" for k, v in busy))


def main() -> int:
    global CUFF
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="10 clicks")
    p.add_argument("--cycles", type=int, default=30)
    p.add_argument("--cuff", default=CUFF)
    p.add_argument("--scenario", default="fig7")
    args = p.parse_args()
    CUFF = args.cuff
    cycles = 10 if args.quick else args.cycles
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        path = None
    if path is None:
        print("bench_live: skipped, it needs `chromium` on the PATH and Playwright for Python")
        return 0

    from safetouch.live.app import LiveApp

    stamps = Stamps()
    pauses = Pauses()
    with tempfile.TemporaryDirectory() as out, sync_playwright() as pw:
        app = LiveApp(args.scenario, port=free_port(), out=out)
        instrument(app, stamps)
        browser, context = launch(pw, path, Path(out))
        try:
            context.add_init_script(PROBE_JS)
            page = context.new_page()
            page.set_viewport_size(VIEW_TEST)
            page.set_default_timeout(300_000)
            live = open_live(app, page, connect_s=120, camera_s=120)
            live.wait(lambda: "sim time" in live.text(), 120, "the panel")
            rows = []
            push = FOREARM_PUSH if CUFF == "forearm_cuff" else np.array([-0.8, 0.2, 0.56])
            for k in range(cycles):
                live.settle()
                row = click(live, push if k % 2 == 0 else -push, 0.03, stamps, pauses)
                rows.append(row)
                tot = 1e3 * (row["step"] - row["page"])
                print(f"click {k + 1}: page → step {tot:.1f} ms", flush=True)
            rtf = live.frame.rtf
            report(rows)
            print(f"real-time factor (panel) at the end: {rtf:.3f}")
        finally:
            browser.close()
            app.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
