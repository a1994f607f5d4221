"""``safetouch live``: the simulation in a browser (a viser app).

:class:`LiveApp` serves the scene (:class:`~safetouch.live.scene.RobotScene`), the panel
and the mouse's touch, and runs a :class:`~safetouch.live.loop.LiveLoop`. A publisher
thread sends the newest frame to the browser :data:`SCENE_HZ` times a second (what moved),
the panel's text :data:`STATUS_HZ` times and the plots :data:`PLOT_HZ` times.

The touch: a drag on a cuff presses it where the pointer grabbed it; the vector from the
grab point to the pointer (on the camera-aligned plane through the grab point) is the
push — the direction it first takes picks the side of the cuff the hand pushes on and
stays for the drag, the pointer's lead over the grabbed point along it sets the force
(:data:`~safetouch.live.hand.FORCE_PER_M`, re-measured on every physics step as the arm
moves): the arm follows the pointer and stops under it; mouse-up lets go. The target's gizmo moves
the goal; each obstacle has a gizmo and a known/unseen switch. **Record** keeps every
cycle until it is pressed again, then writes the run's report and bag into a new folder
under ``out`` (:mod:`safetouch.live.record`).
"""

from __future__ import annotations

import errno
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import viser
import viser.uplot

from safetouch.errors import LiveError
from safetouch.live.loop import KEEP_UP, Frame, LiveLoop
from safetouch.live.scene import RobotScene
from safetouch.model.geometry import Capsule, Sphere
from safetouch.model.lie import FloatArray
from safetouch.sim.scenario import Scenario, available_scenarios

SCENE_HZ = 32.0
PLOT_HZ = 2.0
STATUS_HZ = 8.0
#: A drag shorter than this does not press yet (m).
MIN_DRAG_M = 0.01


def port_free(host: str, port: int) -> bool:
    """Whether ``host:port`` can be listened on."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


class LiveApp:
    """The live simulation served at ``http://host:port``.

    Args:
        scenario: scenario name, file or :class:`Scenario`.
        host, port: where to serve.
        seed: the skin board's seed.
        out: where recordings go (a folder ``SCENARIO-NNN`` each).

    Raises:
        LiveError: the port is taken.
        ScenarioError: the scenario is not valid.
    """

    def __init__(
        self,
        scenario: str | Scenario = "fig6",
        host: str = "127.0.0.1",
        port: int = 8080,
        seed: int = 0,
        out: str | Path = "out/live",
    ) -> None:
        if not port_free(host, port):
            raise LiveError(f"port {port} on {host} is in use (choose another with --port)")
        self.loop = LiveLoop(scenario, seed, out)
        try:
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        except OSError as err:  # lost a race for the port
            if err.errno == errno.EADDRINUSE:
                raise LiveError(
                    f"port {port} on {host} is in use (choose another with --port)"
                ) from err
            raise
        self.host, self.port = host, port
        self.url = f"http://{host}:{port}"
        self.scene_updates = 0  # frames sent to the browser
        self.last_drag: tuple[str, FloatArray, FloatArray] | None = None  # cuff, start, end
        self.drag_direction: FloatArray | None = None  # the push of the drag under way
        self._stop = threading.Event()
        self._generation = self.loop.generation
        self._obstacle_updates: dict[int, Any] = {}
        self.server.scene.set_up_direction("+z")
        self.server.initial_camera.position = (1.25, -1.1, 0.9)
        self.server.initial_camera.look_at = (0.0, 0.25, 0.25)
        self.scene = RobotScene(self.server, self.loop, self._on_cuff_drag)
        self._build_panel()
        self._build_gizmos()
        self.loop.start()
        self._publisher = threading.Thread(
            target=self._publish, name="safetouch-live-ui", daemon=True
        )
        self._publisher.start()

    def close(self) -> None:
        """Stop the loop, the publisher and the server."""
        self._stop.set()
        self.loop.close()
        self._publisher.join(timeout=5.0)
        self.server.stop()

    # --- the touch ------------------------------------------------------------------

    def _on_cuff_drag(
        self, cuff: str, phase: str, p_link: FloatArray, start: FloatArray, end: FloatArray
    ) -> None:
        """A drag on ``cuff``: ``start`` is where the grabbed point is now (it moves with
        the arm), ``end`` the pointer. The push keeps the direction the drag first took
        (:attr:`drag_direction`); its force is the pointer's lead over the grabbed point
        along it, measured by the hand on every physics step (the browser sends the
        pointer only when it moves), so the arm follows the pointer and comes to rest
        under it. Turning the
        push with the arm instead would move the person's hand round (or through) the
        cuff whenever the arm caught up with the pointer."""
        if phase == "end":
            self.loop.release()
            self.drag_direction = None
            return
        push = end - start
        self.last_drag = (cuff, start, end)
        if self.drag_direction is None:
            length = float(np.linalg.norm(push))
            if length < MIN_DRAG_M:
                return
            self.drag_direction = push / length
        self.loop.press(cuff, p_link, self.drag_direction, end)

    # --- the panel ------------------------------------------------------------------

    def _build_panel(self) -> None:
        gui = self.server.gui
        self.status = gui.add_markdown("sim time –")
        self.keep_up = gui.add_markdown("")
        self.press_text = gui.add_markdown("drag a cuff to press it")
        with gui.add_folder("Controls"):
            self.pause_button = gui.add_button("Pause")
            self.resume_button = gui.add_button("Resume after stop")
            self.reset_button = gui.add_button("Reset")
            self.record_button = gui.add_button("Record")
            self.record_text = gui.add_markdown("")
            names = available_scenarios()
            current = self.loop.base.name if self.loop.base.name in names else names[0]
            self.scenario_menu = gui.add_dropdown("Scenario", tuple(names), initial_value=current)

        @self.pause_button.on_click
        def _(_: Any) -> None:
            paused = not self.loop.paused
            self.loop.pause(paused)
            self.pause_button.label = "Continue" if paused else "Pause"

        @self.resume_button.on_click
        def _(_: Any) -> None:
            self.loop.resume()

        @self.reset_button.on_click
        def _(_: Any) -> None:
            self.loop.reset()

        @self.record_button.on_click
        def _(_: Any) -> None:
            self.loop.record()

        @self.scenario_menu.on_update
        def _(_: Any) -> None:
            self.loop.reset(self.scenario_menu.value)

        with gui.add_folder("Last 10 s"):
            self.plots = self._make_plots()
        with gui.add_folder("Safety events"):
            self.events_text = gui.add_markdown("none yet")
        self._obstacle_folder = gui.add_folder("Obstacles")
        with self._obstacle_folder:
            self.add_button = gui.add_button("Add obstacle")

        @self.add_button.on_click
        def _(_: Any) -> None:
            self._add_obstacle()

    def _make_plots(self) -> dict[str, Any]:
        gui = self.server.gui
        cuffs = [c.name for c in self.loop.robot.description.cuffs]
        x = np.zeros(2)
        colours = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd"]

        def plot(title: str, labels: list[str]) -> Any:
            series = (
                viser.uplot.Series(label="t (s)"),
                *(
                    viser.uplot.Series(label=lab, stroke=colours[i % 4], width=2)
                    for i, lab in enumerate(labels)
                ),
            )
            return gui.add_uplot(
                data=(x, *([x] * len(labels))),
                series=series,
                title=title,
                scales={"x": viser.uplot.Scale(time=False, auto=True)},
                aspect=2.2,
            )

        return {
            "arm_angle": plot("arm angle (rad)", ["α"]),
            "skin": plot("skin force per cuff (N)", cuffs),
            "clearance": plot("nearest clearance (m)", ["clearance"]),
        }

    def _build_gizmos(self) -> None:
        scene = self.server.scene
        sim = self.loop.sim
        target = self.loop.scenario.target
        where = np.asarray(target, float) if target is not None else self.loop.frame.hand
        self.target = scene.add_transform_controls(
            "/target", scale=0.15, position=where, disable_rotations=True
        )
        self.target_ball = scene.add_icosphere("/target/ball", 0.02, (30, 180, 60))

        @self.target.on_update
        def _(_: Any) -> None:
            self.loop.set_target(np.array(self.target.position, float))

        self.obstacle_nodes: list[Any] = []
        self._spares: list[tuple[Any, Any]] = []
        gui = self.server.gui
        in_play = self.loop.added
        with self._obstacle_folder:
            for k, ob in enumerate(self.loop.scenario.obstacles):
                g = sim.world.obstacle_geoms[k]
                centre = sim.model.geom_pos[g].copy()
                handle = scene.add_transform_controls(
                    f"/obstacle{k}",
                    scale=0.12,
                    position=centre,
                    disable_rotations=True,
                    visible=k < in_play,
                )
                known = gui.add_checkbox(f"{ob.name} known", ob.known, visible=k < in_play)
                self.obstacle_nodes += [handle, known]
                self._bind_obstacle(k, handle, known, centre)
                if k >= in_play:
                    self._spares.append((handle, known))

    def _add_obstacle(self) -> None:
        """Bring the next spare sphere in: 15 cm in front of the hand, unseen."""
        if not self._spares:
            self.press_text.content = "no more obstacles to add (Reset brings them back)"
            return
        handle, known = self._spares.pop(0)
        hand = self.loop.frame.hand
        handle.position = hand + np.array([0.15, 0.0, 0.05])
        handle.visible = True
        known.visible = True
        self.loop.added += 1
        k = self.loop.added - 1
        self.scene.move_obstacle(k, np.array(handle.position, float))
        self.loop.submit(self._obstacle_updates[k])

    def _bind_obstacle(self, k: int, handle: Any, known: Any, centre: FloatArray) -> None:
        def apply() -> None:
            loop = self.loop
            sim = loop.sim
            g = sim.world.obstacle_geoms[k]
            new = np.array(handle.position, float)
            sim.model.geom_pos[g] = new
            sim.model.geom_rgba[g] = (
                (0.2, 0.45, 0.85, 1.0) if known.value else (0.85, 0.25, 0.25, 1.0)
            )
            shift = new - centre
            obstacles: list[Sphere | Capsule] = []
            for j, ob in enumerate(loop.scenario.obstacles):
                if j == k:
                    is_known = bool(known.value)
                else:
                    is_known = loop.known.get(j, ob.known)
                if not is_known or j >= loop.added:
                    continue
                off = shift if j == k else loop.shift.get(j, np.zeros(3))
                a, b = np.asarray(ob.a, float) + off, np.asarray(ob.b, float) + off
                obstacles.append(
                    Sphere(a, ob.radius) if ob.kind == "sphere" else Capsule(a, b, ob.radius)
                )
            loop.known[k] = bool(known.value)
            loop.shift[k] = shift
            sim.ctl.set_obstacles(obstacles)

        self._obstacle_updates[k] = apply

        @handle.on_update
        def _(_: Any) -> None:
            self.loop.submit(apply)
            self.scene.move_obstacle(k, np.array(handle.position, float))

        @known.on_update
        def _(_: Any) -> None:
            self.loop.submit(apply)
            self.scene.colour_obstacle(k, bool(known.value))

    # --- publishing -----------------------------------------------------------------

    def _publish(self) -> None:
        next_plot = next_status = 0.0
        period = 1.0 / SCENE_HZ
        due = time.perf_counter()  # when the next update is due: a late one is made up
        while not self._stop.is_set():
            t0 = time.perf_counter()
            # on a deadline, not a sleep after each update: an update that took longer
            # than a period (a busy machine) is made up by the next ones coming sooner,
            # so the browser still gets SCENE_HZ a second; more than 0.25 s behind, skip
            due = max(due + period, t0 - 0.25)
            if self.loop.generation != self._generation:
                self._rebuild()
            frame = self.loop.frame
            if frame.xpos.shape[0] != self.loop.sim.model.nbody:
                self._stop.wait(0.01)  # a reset is under way: its first frame comes next
                continue
            try:
                self.scene.update(frame)
                if t0 >= next_status:
                    next_status = t0 + 1.0 / STATUS_HZ
                    self._status(frame)
                if t0 >= next_plot and frame.history:
                    next_plot = t0 + 1.0 / PLOT_HZ
                    self._plots(frame)
            except Exception as err:  # e.g. a client went away mid-update
                if self._stop.is_set():
                    return
                print(f"safetouch live: scene update failed: {err!r}", file=sys.stderr)
            self.scene_updates += 1
            self._stop.wait(max(due - time.perf_counter(), 0.001))

    def _rebuild(self) -> None:
        self._generation = self.loop.generation
        for node in [self.target, *self.obstacle_nodes]:
            node.remove()
        self.scene.build()
        self._build_gizmos()

    def _status(self, f: Frame) -> None:
        state = "paused" if f.paused else f.mode
        self.status.content = (
            f"**sim time** {f.t:.2f} s · **real time** {f.rtf:.2f}× · "
            f"**mode** {state} · **arm angle** {f.arm_angle:.3f} rad"
        )
        if f.error:
            warn = f"⚠ stopped: {f.error} — press Reset"
        elif f.lagging and not f.paused:
            warn = f"⚠ cannot keep up: the simulation runs at {f.rtf:.2f}× real time (< {KEEP_UP}×)"
        else:
            warn = ""
        if self.keep_up.content != warn:
            self.keep_up.content = warn
        text = (
            f"**press** {f.press[1]:.1f} N (drag asks {f.press[0]:.1f} N)"
            if f.press is not None
            else "drag a cuff to press it"
        )
        if self.press_text.content != text:
            self.press_text.content = text
        if f.recording is not None:
            label, note = "Stop recording", f"● recording {f.recording:.1f} s"
        else:
            label, note = "Record", f.record_note
        if self.record_button.label != label:
            self.record_button.label = label
        if self.record_text.content != note:
            self.record_text.content = note
        events = "\n".join(f"- {t:.2f} s **{kind}**: {why}" for t, kind, why in f.events[-6:])
        events = events or "none yet"
        if self.events_text.content != events:
            self.events_text.content = events

    def _plots(self, f: Frame) -> None:
        h = f.history
        t = h["t"]
        if t.size < 2:
            return
        self.plots["arm_angle"].data = (t, h["arm_angle"])
        skin = h["skin"].reshape(t.size, -1)
        self.plots["skin"].data = (t, *(skin[:, i] for i in range(skin.shape[1])))
        self.plots["clearance"].data = (t, h["clearance"])


def serve(
    scenario: str,
    port: int = 8080,
    host: str = "127.0.0.1",
    seed: int = 0,
    out: str | Path = "out/live",
) -> None:
    """Serve the live app until interrupted (Ctrl-C); prints the address."""
    app = LiveApp(scenario, host, port, seed, out)
    print(f"safetouch live: {app.loop.base.name} at {app.url}  (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        app.close()
