"""``safetouch live`` in a real (headless) browser: one app, one page, one test.

The pointer drags in Chromium; what the simulation did is read from the app in this
process (the hand, the elbow, the controller's mode) and from the page (the panel's
text). The checks are the steps of one test, in order, on one app and one page: a
module of separate tests could be split over two pytest-xdist workers, and two apps and
two software-drawn browsers do not fit a 2-core machine. Without Chromium the module
skips (see conftest.HOW_TO); with ``SAFETOUCH_SCREENSHOT=PATH`` it also writes a
screenshot of the app while the forearm cuff is pressed to PATH (docs/img/live.png is
made so: ``SAFETOUCH_SCREENSHOT=docs/img/live.png``).
"""

from __future__ import annotations

import itertools
import math
import os
import re
import socket
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

SCENARIO = "fig7"  # no target: the hand holds still unless pushed
#: The page's size: the screenshot's, or smaller (fewer pixels for software WebGL to draw).
VIEW = {"width": 1100, "height": 680}
VIEW_TEST = {"width": 800, "height": 520}
#: How far the camera stands from the pad it aims at (m): the whole arm in view.
CAMERA_M = 1.2
#: The screenshot's camera: this far (m) from the arm's middle.
SHOT_M = 1.0
#: The pushes of the tests (world directions).
FOREARM_PUSH = np.array([-0.45, 0.89, 0.0])
#: fig6's push on the upper arm (`safetouch run fig6`); a push straight along the elbow
#: circle's tangent also turns the trunk's joint residual past its collision threshold.
UPPER_ARM_PUSH = np.array([-0.8, 0.2, 0.56])
#: The mean RGB of the 5×5 canvas pixels around the page point [x, y] (CSS pixels).
READ_PIXELS_JS = """([x, y]) => {
  const c = Array.from(document.querySelectorAll('canvas')).reduce((a, b) =>
    a.width * a.height >= b.width * b.height ? a : b);
  const gl = c.getContext('webgl2');
  if (!gl) return null;
  const r = c.getBoundingClientRect(), s = c.width / r.width;
  const px = Math.round((x - r.x) * s) - 2, py = Math.round(c.height - (y - r.y) * s) - 2;
  const buf = new Uint8Array(4 * 25);
  gl.readPixels(px, py, 5, 5, gl.RGBA, gl.UNSIGNED_BYTE, buf);
  const m = [0, 0, 0];
  for (let i = 0; i < 25; i++) for (let k = 0; k < 3; k++) m[k] += buf[4 * i + k] / 25;
  return m;
}"""
#: Buttons are clicked by dispatching the click event to them: Playwright's ``click()``
#: first waits for the button to be "stable" over animation frames, which the page draws
#: only BROWSER_FPS times a second — 20–80 s per click on a loaded machine.
CLICK_NOTE = "dispatch_event('click')"
#: The colour :meth:`Live.aim` paints a pad with to find it on the screen (cyan).
MARK = (0, 230, 230)


def clock_offset(page: Any) -> float:
    """``perf_counter()`` minus the page's clock (``performance.timeOrigin +
    performance.now()``, s), from the quickest of 15 round trips of ``page.evaluate``
    (its error is at most half that round trip, ~1 ms)."""
    best = (math.inf, 0.0)
    for _ in range(15):
        a = time.perf_counter()
        ms = float(page.evaluate("performance.timeOrigin + performance.now()"))
        b = time.perf_counter()
        best = min(best, (b - a, 0.5 * (a + b) - ms / 1e3))
    return best[1]


def schedstat(tid: int) -> tuple[float, float]:
    """A thread of this process's time on a core and waiting for one so far (s; Linux's
    ``/proc/self/task/TID/schedstat``; NaN elsewhere)."""
    try:
        run, wait = Path(f"/proc/self/task/{tid}/schedstat").read_text().split()[:2]
    except OSError:
        return math.nan, math.nan
    return int(run) * 1e-9, int(wait) * 1e-9


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Live:
    app: Any
    page: Any
    client: Any
    released_at: float = 0.0
    aimed: tuple[str, int, np.ndarray] | None = None  # the last aim: cuff, pad, its centre
    #: the camera position the browser last reported (m)
    reported: list[np.ndarray] = field(default_factory=lambda: [np.zeros(3)])

    @property
    def frame(self) -> Any:
        return self.app.loop.frame

    def canvas(self) -> dict[str, float]:
        """The page rectangle of the 3-D view (the largest canvas)."""
        boxes: list[dict[str, float]] = self.page.evaluate(
            "Array.from(document.querySelectorAll('canvas')).map(c => {"
            " const r = c.getBoundingClientRect();"
            " return {x: r.x, y: r.y, width: r.width, height: r.height}; })"
        )
        return max(boxes, key=lambda b: b["width"] * b["height"])

    def screen(self, p: np.ndarray) -> tuple[float, float]:
        """Page pixel (x, y) of the world point p (OpenCV camera: +z ahead, +y down)."""
        cam = self.client.camera
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, np.asarray(cam.wxyz, float))
        pc = R.reshape(3, 3).T @ (np.asarray(p, float) - np.asarray(cam.position, float))
        box = self.canvas()
        f = 0.5 * box["height"] / math.tan(0.5 * cam.fov)
        return (
            box["x"] + 0.5 * box["width"] + f * pc[0] / pc[2],
            box["y"] + 0.5 * box["height"] + f * pc[1] / pc[2],
        )

    def look(self) -> np.ndarray:
        cam = self.client.camera
        d = np.asarray(cam.look_at, float) - np.asarray(cam.position, float)
        return d / np.linalg.norm(d)

    def pads(self, cuff: str) -> tuple[np.ndarray, np.ndarray]:
        """World centres (k, 3) m and outward normals (k, 3) of the pads of ``cuff``."""
        from safetouch.live.scene import PAD_LIFT
        from safetouch.skin.cuff import pad_surface

        sim = self.app.loop.sim
        spec = next(c for c in sim.skin.layout.cuffs if c.name == cuff)
        b = sim.model.body(spec.link).id
        flat = np.zeros(9)
        mujoco.mju_quat2Mat(flat, self.frame.xquat[b])
        R = flat.reshape(3, 3)
        k = np.arange(spec.pad_count)
        pts, inward = pad_surface(spec, k, np.full(k.size, 0.5), np.full(k.size, 0.5))
        out = -inward @ R.T
        return self.frame.xpos[b] + pts @ R.T + PAD_LIFT * out, out

    def views(self, cuff: str, push: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray, int]]:
        """The camera (position, pad centre, pad) that looks straight at a pad of ``cuff``
        down its outward normal from :data:`CAMERA_M` away, so the pad is at the screen's
        centre: of the pads whose normal lies across ``push`` (the drag then runs across
        the view) and looks a little up (the camera above the table), those whose
        line of sight no geom (a MuJoCo ray from the pad) nor the target's gizmo crosses.
        Geometry only, best first; the browser sees the first (:meth:`aim`)."""
        sim = self.app.loop.sim
        m = sim.model
        d = mujoco.MjData(m)
        d.geom_xpos[:] = self.frame.geom_xpos
        d.geom_xmat[:] = self.frame.geom_xmat
        centres, out = self.pads(cuff)
        p = push / np.linalg.norm(push)
        score = -np.abs(out @ p) - np.abs(out[:, 2] - 0.35)
        target = np.asarray(self.app.target.position, float)
        geom = np.array([-1], np.int32)
        for k in np.argsort(-score):
            v, c = out[k], centres[k]
            if abs(v @ p) > 0.5 or v[2] < 0.0:
                break  # the rest are worse still
            hit = mujoco.mj_ray(m, d, c + 0.004 * v, v, None, 1, -1, geom)
            if 0.0 <= hit < CAMERA_M:
                continue  # a geom is in the way
            s = np.clip((target - c) @ v, 0.0, CAMERA_M)
            if np.linalg.norm(c + s * v - target) < 0.2:
                continue  # the target's gizmo is in the way
            yield c + CAMERA_M * v, c, int(k)

    def aim(self, cuff: str, push: np.ndarray) -> np.ndarray:
        """Point the camera at a pad of ``cuff`` (the first of :meth:`views` the browser
        shows, :meth:`sees`) and return that pad's centre (m)."""
        if self.aimed is not None and self.aimed[0] == cuff:
            # the camera is still on a pad of this cuff: if the arm has not moved since,
            # it is still where it was seen
            k, seen = self.aimed[1], self.aimed[2]
            now = self.pads(cuff)[0][k]
            if float(np.linalg.norm(now - seen)) < 0.003:
                return now
        self.aimed = None
        began = time.monotonic()
        for position, centre, k in itertools.islice(self.views(cuff, push), 3):
            if self.sees(cuff, k, position, centre):
                took = time.monotonic() - began
                print(f"live app: aimed at {cuff} pad {k} in {took:.1f} s", flush=True)
                self.aimed = (cuff, k, centre)
                return centre
        pytest.fail(f"the browser shows no pad of {cuff} where the camera looks")

    def sees(self, cuff: str, k: int, position: np.ndarray, centre: np.ndarray) -> bool:
        """Put the camera at ``position`` looking at ``centre``, the centre of pad ``k``
        of ``cuff``: whether the browser then draws that pad there (painted
        :data:`MARK` for the check)."""
        from safetouch.live.scene import PAD_IDLE

        self.client.camera.position = position
        self.client.camera.look_at = centre
        # the browser has the view once it reports that camera back (its first view of
        # a fresh page can take a minute to come, under load)
        end = time.monotonic() + 120.0
        while np.linalg.norm(self.reported[0] - position) > 1e-3 and time.monotonic() < end:
            time.sleep(0.05)
        board = self.app.loop.sim.skin.layout.board_pad(cuff, k)
        node = self.app.scene._pads[board]
        node.color = MARK
        rgb = np.zeros(3)
        try:
            end = time.monotonic() + 30.0
            while time.monotonic() < end:
                rgb = self.pixel(centre)
                if self.is_mark(rgb):
                    return True
                time.sleep(0.1)
        finally:
            node.color = PAD_IDLE
            self.app.scene._pad_colour[board] = PAD_IDLE
        print(f"live app: {cuff} pad {k} not seen from {position} (pixel {rgb})", flush=True)
        return False

    @staticmethod
    def is_mark(rgb: np.ndarray) -> bool:
        """Cyan, lit or in shade: green and blue alike and well above red (a lit pad
        facing a light reads about (160, 227, 230))."""
        r, g, b = rgb
        return bool(g > r + 50 and b > r + 50 and abs(g - b) < 40)

    def pixel(self, p: np.ndarray) -> np.ndarray:
        """Mean RGB of the 5×5 pixels of the 3-D view around the world point p: read from
        the WebGL canvas in the page (conftest keeps its drawing buffer), not by a
        screenshot, which waits for the compositor (minutes on a loaded machine)."""
        x, y = self.screen(p)
        rgb = self.page.evaluate(READ_PIXELS_JS, [x, y])
        assert rgb is not None, "the 3-D view has no WebGL2 canvas"
        return np.asarray(rgb, float)

    def pad_under(self, p: np.ndarray) -> bool:
        """Whether the browser draws an unpressed pad (orange) at p."""
        r, g, b = self.pixel(p)
        return bool(r > b + 60 and g > b + 20)

    def wait(self, ok: Callable[[], bool], timeout: float, what: str | Callable[[], str]) -> None:
        end = time.monotonic() + timeout
        while not ok():
            if time.monotonic() > end:
                said = what if isinstance(what, str) else what()
                pytest.fail(f"timed out after {timeout} s waiting for {said}")
            time.sleep(0.05)

    def wait_sim(self, dt: float, timeout: float = 240.0) -> None:
        t0 = self.frame.t
        self.wait(lambda: self.frame.t >= t0 + dt, timeout, f"{dt} s of sim time")

    def drag_line(
        self, cuff: str, push: np.ndarray, length: float
    ) -> tuple[np.ndarray, tuple[float, float], tuple[float, float]]:
        """Where a drag of ``length`` m along ``push`` (its part across the view) on
        ``cuff`` goes: its direction (world, unit) and its start and end on the screen
        (CSS px)."""
        a = self.aim(cuff, push)
        look = self.look()
        d = push - np.dot(push, look) * look
        d /= np.linalg.norm(d)
        return d, self.screen(a), self.screen(a + length * d)

    def drag(
        self,
        cuff: str,
        push: np.ndarray,
        length: float,
        until: Callable[[], bool],
        hold_sim: float = 6.0,
        steps: int = 3,
        before_release: Callable[[], None] | None = None,
    ) -> np.ndarray:
        """Press the mouse on ``cuff``, drag ``length`` m along ``push`` (its part across
        the view; the last 80 % in ``steps`` pointer moves), hold until ``until()`` or
        ``hold_sim`` s of sim time after the last pointer move, let go
        (:attr:`released_at`: ``perf_counter()`` just before the mouse-up). Returns the
        drag's direction (world, unit).

        The force is the pointer's lead over the grabbed point (the hand re-measures it
        as the arm moves), and a loaded browser takes seconds per move, in which the
        arm catches up: a hard press is one long move (``steps=1``)."""
        d, (x0, y0), (x1, y1) = self.drag_line(cuff, push, length)
        mouse = self.page.mouse
        mouse.move(x0, y0)
        t0, w0 = self.frame.t, time.monotonic()
        mouse.down()
        # few pointer moves: each waits for the browser to handle it (seconds apiece when
        # software WebGL has the machine busy); the first sets the push's direction
        mouse.move(x0 + 0.2 * (x1 - x0), y0 + 0.2 * (y1 - y0), steps=2)
        mouse.move(x1, y1, steps=steps)
        t1 = self.frame.t  # the hold counts from the last pointer move, which can be late
        try:
            self.wait(
                lambda: until() or self.frame.t > t1 + hold_sim, 300.0, f"the press on {cuff}"
            )
            took, sim = time.monotonic() - w0, self.frame.t - t0
            print(f"live app: pressed {cuff} {sim:.2f} s sim in {took:.1f} s", flush=True)
            if before_release is not None:
                before_release()
        finally:
            self.released_at = time.perf_counter()
            mouse.up()
        loop = self.app.loop
        self.wait(lambda: loop.released_at > self.released_at, 30, "the release in the loop")
        if before_release is None:  # (the screenshot's pause and redraw are not a click's)
            CLICKS_MS.append(1e3 * (loop.released_at - self.released_at))
            # the page's handling of the mouse-up, on its clock mapped onto perf_counter
            handled = float(self.page.evaluate("window.__safetouchUp")) / 1e3
            PAGE_CLICKS_MS.append(1e3 * (loop.released_at - handled - clock_offset(self.page)))
            CLICK_LOADS.append(os.getloadavg()[0])
        return d

    def settle(self, timeout: float = 120.0) -> None:
        """Wait until the hand and the elbow are at rest (< 0.3 mm in 0.2 s of sim time)."""
        end = time.monotonic() + timeout
        while True:
            f0 = self.frame
            self.wait_sim(0.2)
            f1 = self.frame
            still = max(
                float(np.linalg.norm(f1.hand - f0.hand)), float(np.linalg.norm(f1.elbow - f0.elbow))
            )
            if still < 3e-4 and f1.press is None:
                return
            print(f"live app: settling ({still * 1e3:.2f} mm in 0.2 s)", flush=True)
            if time.monotonic() > end:
                pytest.fail(f"the arm never came to rest ({still * 1e3:.2f} mm in 0.2 s)")

    def text(self) -> str:
        return str(self.page.inner_text("body"))

    def press_report(self) -> str:
        """What the last drag asked for and what the hand and the skin did (for failures)."""
        loop = self.app.loop
        hand = loop.hand
        h = self.frame.history
        skin = h["skin"].reshape(len(h["t"]), -1).max(axis=0) if h else None
        return (
            f"last drag {self.app.last_drag}, hand cuff {hand.spec.cuff} direction "
            f"{hand.direction} force {hand.force:.1f}/{hand.goal:.1f} N, peak skin force "
            f"per cuff (10 s) {skin}, mode {self.frame.mode}, events {self.frame.events}"
        )


def open_live(app: Any, page: Any, connect_s: float, camera_s: float) -> Live:
    """Load ``app`` in ``page``; wait up to ``connect_s`` (s) for its client and up to
    ``camera_s`` for the client's first camera report. The :class:`Live` handle, its
    :attr:`Live.reported` camera position kept up to date."""
    page.goto(app.url)
    end = time.monotonic() + connect_s
    while not app.server.get_clients():
        assert time.monotonic() < end, "the page never connected"
        time.sleep(0.1)
    client = next(iter(app.server.get_clients().values()))
    live = Live(app, page, client)

    @client.camera.on_update
    def _(camera: Any) -> None:
        live.reported[0] = np.array(camera.position, float)

    live.wait(lambda: client.camera._state.update_timestamp != 0.0, camera_s, "the camera")
    return live


@pytest.fixture(scope="module")
def live(browser: Any) -> Iterator[Live]:
    from safetouch.live.app import LiveApp

    began = time.monotonic()
    app = LiveApp(SCENARIO, port=free_port())
    print(f"\nlive app: the app started in {time.monotonic() - began:.1f} s", flush=True)
    page = browser.new_page()
    page.set_viewport_size(VIEW if os.environ.get("SAFETOUCH_SCREENSHOT") else VIEW_TEST)
    page.set_default_timeout(300_000)  # a loaded machine's software WebGL is slow
    try:
        live = open_live(app, page, connect_s=180, camera_s=300)
        # polled from here: wait_for_function polls on animation frames, which the page
        # draws only BROWSER_FPS times a second (and late on a loaded machine)
        live.wait(lambda: "sim time" in live.text(), 120, "the panel")
        live.wait(lambda: live.canvas()["width"] > 500, 120, "the 3-D view")
        # Chromium's "software WebGL" notice would cover part of the view (and the README
        # screenshot): hide the page's notifications
        page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")
        print(f"live app: the page is up {time.monotonic() - began:.1f} s in", flush=True)
        yield live
    finally:
        page.close()
        app.close()


def draws_robot_and_keeps_updating(live: Live) -> None:
    # the panel adds an obstacle (unseen: red), 15 cm beside the hand, out of the pushes' way
    added = live.app.loop.added
    t0 = time.monotonic()
    live.page.get_by_text("Add obstacle").dispatch_event("click")  # see CLICK_NOTE
    live.wait(lambda: live.app.loop.added == added + 1, 30, "the added obstacle")
    print(f"live app: added an obstacle in {time.monotonic() - t0:.1f} s", flush=True)
    # the scene holds the robot's geoms and the cuffs' pads
    names = set(live.app.server.scene._handle_from_node_name)
    assert sum("/pad" in n for n in names) == live.app.loop.sim.skin.pad_count
    assert sum(re.search(r"/b\d+/g\d+$", n) is not None for n in names) >= 10
    # and the browser draws it: aimed at a forearm pad in sight, the pixel there is the
    # pads' colour (aim fails if no view shows it)
    pad = live.aim("forearm_cuff", FOREARM_PUSH)
    # and back in its own colour (orange: red above green above blue)
    t0 = time.monotonic()
    live.wait(lambda: live.pad_under(pad), 60, lambda: f"the pad's orange, not {live.pixel(pad)}")
    print(f"live app: the pad's own colour back in {time.monotonic() - t0:.1f} s", flush=True)
    n0, t0 = live.app.scene_updates, time.monotonic()
    time.sleep(2.0)
    rate = (live.app.scene_updates - n0) / (time.monotonic() - t0)
    # 30/s with a core to spare; on an oversubscribed machine (make test's other worker)
    # the app's thread waits for a core in turn, like a click (click_bounds_ms): 27.7/s
    # once at load 6.7 on 2 cores
    cores = os.cpu_count() or 1
    wanted = 30.0 / max(1.0, os.getloadavg()[0] / cores)
    assert rate >= wanted, f"{rate:.1f} scene updates/s (< {wanted:.1f})"
    FIGURES["scene updates /s"] = rate


def screenshot(live: Live, path: str) -> None:
    """The app, paused, the whole arm in view, to ``path``; then it goes on."""
    loop, cam = live.app.loop, live.client.camera
    position, look_at = np.array(cam.position), np.array(cam.look_at)
    # from the side the test looks at the pressed pad from, further back and higher
    qpos = loop.sim.data.qpos[loop.sim.world.robot_qpos]
    middle = 0.5 * (loop.robot.shoulder_centre(qpos) + live.frame.hand)
    back = position - look_at
    back = back / np.linalg.norm(back) + np.array([0.0, 0.0, 0.4])
    cam.position = middle + SHOT_M * back / np.linalg.norm(back)
    cam.look_at = middle
    # the panel from its top (the status line, the press)
    live.page.evaluate("document.querySelectorAll('*').forEach(e => { e.scrollTop = 0; })")
    time.sleep(3.0)  # the browser draws the view
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    live.page.screenshot(path=path)
    cam.position, cam.look_at = position, look_at
    loop.pause(False)
    live.aimed = None  # the camera moved


def forearm_drag_moves_hand_along_the_drag(live: Live) -> None:
    live.settle()
    h0 = live.frame.hand.copy()

    path = os.environ.get("SAFETOUCH_SCREENSHOT")

    def pause() -> None:
        # for the screenshot: the simulation stops before the mouse-up, so the pads and
        # the arrows still show the press (a screenshot during the drag shows viser's
        # drag plane; of software WebGL it can take minutes on a loaded machine)
        live.app.loop.pause(True)
        live.wait(lambda: live.frame.paused, 30, "the pause")

    drag = live.drag(
        "forearm_cuff",
        FOREARM_PUSH,
        0.08,
        until=lambda: float(np.linalg.norm(live.frame.hand - h0)) > 0.035,
        before_release=pause if path else None,
    )
    if path:
        screenshot(live, path)
    assert live.app.last_drag is not None and live.app.last_drag[0] == "forearm_cuff"
    moved = live.frame.hand - h0
    assert np.linalg.norm(moved) >= 0.03, f"hand moved {moved}; {live.press_report()}"
    cos = float(moved @ drag / np.linalg.norm(moved))
    assert cos > 0.7, f"hand moved {moved}, drag {drag}; {live.press_report()}"


def upper_arm_drag_moves_elbow_hand_stays(live: Live) -> None:
    live.settle()
    h0, e0 = live.frame.hand.copy(), live.frame.elbow.copy()
    worst = [0.0]

    def moved() -> bool:
        worst[0] = max(worst[0], float(np.linalg.norm(live.frame.hand - h0)))
        return float(np.linalg.norm(live.frame.elbow - e0)) > 0.03

    live.drag("upper_arm_cuff", UPPER_ARM_PUSH, 0.06, until=moved, hold_sim=4.0)
    elbow = float(np.linalg.norm(live.frame.elbow - e0))
    assert live.app.last_drag is not None and live.app.last_drag[0] == "upper_arm_cuff"
    assert elbow > 0.02, f"elbow moved {elbow:.4f} m; {live.press_report()}"
    assert worst[0] <= 0.002, f"hand moved {worst[0]:.4f} m; {live.press_report()}"


def hard_drag_stops_the_arm_and_resume_works(live: Live) -> None:
    live.settle()

    def stopped() -> bool:
        return any(k == "stop" for _, k, _ in live.frame.events)

    live.drag("forearm_cuff", FOREARM_PUSH, 0.4, until=stopped, hold_sim=8.0, steps=1)
    assert stopped(), live.press_report()
    # every mouse-up so far reached the simulation (the release ran in the loop) soon
    FIGURES["mouse-up sent → simulation, worst (ms)"] = max(CLICKS_MS)
    FIGURES["mouse-up in the page → simulation, worst (ms)"] = worst = max(PAGE_CLICKS_MS)
    typical, bound, tail = float(np.median(PAGE_CLICKS_MS)), *click_bounds_ms()
    assert worst <= tail and typical <= bound, (
        f"mouse-up in the page → simulation took {PAGE_CLICKS_MS} ms (one > {tail:.0f} ms, "
        f"or the median > {bound:.0f} ms)"
    )
    live.wait(lambda: "stop" in live.text().split("Safety events")[-1], 60, "the event")
    live.wait(lambda: live.frame.press is None, 60, "the release")
    live.wait_sim(0.3)  # at standstill
    live.page.get_by_text("Resume after stop").dispatch_event("click")  # see CLICK_NOTE
    live.wait(lambda: live.frame.mode not in ("stopped", "stopping"), 120, "the resume")
    assert any(k == "resume" for _, k, _ in live.frame.events), live.frame.events


def sim_time_keeps_wall_clock_pace(live: Live) -> None:
    """The pace is measured here, in the app's process (sim time of the loop's frames over
    the wall clock); the page's text is read only for what it says: a loaded browser
    shows the panel late (it is read again until its sim time moves), so its sim time
    over the wall clock between two reads is not a pace, and its real-time factor is the
    last second's."""

    def shown() -> tuple[float, float, bool]:
        text = live.text()
        m = re.search(r"sim time\s*([\d.]+) s.*?real time\s*([\d.]+)", text, re.S)
        assert m, text[:300]
        return float(m.group(1)), float(m.group(2)), "cannot keep up" in text

    s0, _, _ = shown()
    thread = live.app.loop._thread
    assert thread is not None and thread.native_id is not None
    r0 = schedstat(thread.native_id)
    t0, w0 = live.frame.t, time.monotonic()
    lagged = False  # whether a frame of the loop's said it cannot keep up (the panel's text)
    while (now := time.monotonic()) < w0 + 3.0:
        lagged |= live.frame.lagging
        time.sleep(min(0.05, w0 + 3.0 - now))
    t1, w1 = live.frame.t, time.monotonic()
    r1 = schedstat(thread.native_id)
    pace = (t1 - t0) / (w1 - w0)
    s1, rtf, warned = shown()
    shown_by = time.monotonic() + 30.0  # a browser at load 6+ redraws the panel seconds late
    while s1 <= s0 and time.monotonic() < shown_by:
        time.sleep(0.25)
        s1, rtf, more = shown()
        warned |= more
    FIGURES["real-time factor (panel)"] = rtf
    FIGURES["real-time factor (measured)"] = pace
    # why a pace falls short: the simulation's thread's CPU per sim second (its own
    # work) and its share of the wall clock spent waiting for a core (the machine's)
    FIGURES["simulation thread: CPU s per sim s"] = (r1[0] - r0[0]) / max(t1 - t0, 1e-9)
    FIGURES["simulation thread: waiting for a core, share of wall"] = (r1[1] - r0[1]) / (w1 - w0)
    assert s1 > s0, "the panel's sim time does not advance"
    assert t1 > t0, "sim time does not advance"
    # never faster than real time, but a loop that fell behind by up to MAX_LAG_S runs its
    # cycles back to back until it is on time again (beyond that it drops the backlog):
    # over a window of w seconds that catch-up is up to (MAX_LAG_S + a frame or two) / w
    from safetouch.live.loop import FRAME_HZ, MAX_LAG_S

    catch_up = MAX_LAG_S + 2.0 / FRAME_HZ
    assert pace <= 1.0 + catch_up / (w1 - w0), f"faster than real time: {pace:.2f}×"
    assert 0.0 < rtf <= 1.0 + catch_up, f"the panel says {rtf}× real time"  # its last 1 s
    # either it keeps up, or it says it cannot (a loaded machine): on the panel, or in the
    # frames the panel shows (the loop's last second; a browser that draws late can show
    # the panel after a short lag is over, when the warning has gone again)
    assert pace >= 0.95 or warned or lagged, f"{pace:.2f}× and no frame or panel warned"


#: What the test measured (printed at its end: ``pytest -s`` shows them).
FIGURES: dict[str, float] = {}
#: How long each mouse-up took to reach the simulation (ms): from just before Playwright
#: sends it to the browser to the release running in the loop's thread.
CLICKS_MS: list[float] = []
#: From the page's handling of each mouse-up (its pointerup listener, conftest) to the
#: release running in the loop (ms): the websocket, viser, the app and the loop's queue.
#: This is what :func:`click_bounds_ms` bounds; the time before it is Chromium's input queue
#: behind a software-drawn frame (up to 0.9–1.3 s at load 6–11 on 2 cores).
PAGE_CLICKS_MS: list[float] = []
#: The 1-minute load average as each of those mouse-ups reached the loop.
CLICK_LOADS: list[float] = []
#: The bound on that with a core to spare (ms; the issue asks ≤ 50 ms).
CLICK_MS = 50.0


def click_bounds_ms() -> tuple[float, float]:
    """The bounds on the mouse-ups (ms): on the median and on every one. With a core to
    spare both are :data:`CLICK_MS`. On an oversubscribed machine (load average per core
    r > 1) the browser, viser's event loop and the simulation's thread wait for a core
    in turn: the median is allowed r × :data:`CLICK_MS` (as the rates are stretched),
    every one r² × — the slow mouse-ups of ``benchmarks/bench_live.py`` are those whose
    threads waited for a core (their run-queue waits), not a garbage collection nor a
    queue of the app's, and that wait has a long tail: 516 ms once at r = 4.6 while the
    other two took 71 and 17 ms, 425 ms once at r = 5.5. r is the load when the mouse-ups
    happened (the highest of :data:`CLICK_LOADS` and now): by the end of the test the
    other workers' load may have passed (a 121.35 ms mouse-up failed a 121.27 ms bound
    computed from the load at the end)."""
    cores = os.cpu_count() or 1
    r = max(1.0, max([os.getloadavg()[0], *CLICK_LOADS]) / cores)
    return CLICK_MS * r, CLICK_MS * r * r


def test_live_app_in_a_browser(live: Live) -> None:
    """The page draws the robot; a forearm drag guides the hand, an upper-arm drag turns
    the elbow with the hand still, a hard drag stops the arm, resume works, and sim time
    keeps the wall clock's pace (or the panel says it cannot)."""
    try:
        for step in (
            draws_robot_and_keeps_updating,
            forearm_drag_moves_hand_along_the_drag,
            upper_arm_drag_moves_elbow_hand_stays,
            hard_drag_stops_the_arm_and_resume_works,
            sim_time_keeps_wall_clock_pace,
        ):
            t0 = time.monotonic()
            print(f"live app: {step.__name__} at sim time {live.frame.t:.2f} s", flush=True)
            step(live)
            FIGURES[f"{step.__name__} (s)"] = took = time.monotonic() - t0
            print(f"live app: {step.__name__} took {took:.1f} s", flush=True)
    finally:
        FIGURES["load average"] = os.getloadavg()[0]
        print("\n".join(f"live app: {k}: {v:.3g}" for k, v in FIGURES.items()))
        print(f"live app: mouse-up sent → simulation (ms): {CLICKS_MS}")
        print(f"live app: mouse-up in the page → simulation (ms): {PAGE_CLICKS_MS}")
        print(f"live app: load average at each mouse-up: {CLICK_LOADS}")
