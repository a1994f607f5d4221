"""The MuJoCo world drawn in viser, from the compiled model, posed from each frame.

Every geom of the model becomes a viser node under a frame per body (boxes, spheres,
capsules, cylinders, meshes and a grid for the floor, in the geom's colour); a cuff is
drawn as its pads (one mesh per pad, :func:`~safetouch.skin.pad_surface`), each coloured
by the force the skin chain decoded on it. Obstacles keep the world's colours (blue:
known to the controller, red: unseen). Bodies that move (the robot, the person's hand)
are posed from :attr:`Frame.xpos` / :attr:`Frame.xquat` on every :meth:`RobotScene.update`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
import trimesh
import viser

from safetouch.live.loop import Frame, LiveLoop
from safetouch.model.description import CuffSpec
from safetouch.model.lie import FloatArray
from safetouch.skin import pad_surface

#: A pad's colour at no force and at :data:`FULL_SCALE_N` and above (RGB 0…255).
PAD_IDLE = (235, 150, 60)
PAD_FULL = (200, 20, 30)
FULL_SCALE_N = 20.0
#: A body that moved less than this (m, and quaternion units) since it was last sent is
#: not sent again.
STILL = 2e-5
#: How far a pad is drawn outside its cuff (m): it is what the pointer grabs.
PAD_LIFT = 0.002

#: Called on a drag of a cuff: (cuff name, phase, grab point link frame (3,) m, grab
#: point world (3,), pointer world (3,)).
DragHandler = Callable[[str, str, FloatArray, FloatArray, FloatArray], None]


def pad_colour(force: float) -> tuple[int, int, int]:
    """The colour of a pad pressed with ``force`` N."""
    a = min(max(force / FULL_SCALE_N, 0.0), 1.0)
    return tuple(round((1 - a) * i + a * f) for i, f in zip(PAD_IDLE, PAD_FULL, strict=True))  # type: ignore[return-value]


def _rgb(rgba: FloatArray) -> tuple[int, int, int]:
    return (round(255 * rgba[0]), round(255 * rgba[1]), round(255 * rgba[2]))


def pad_mesh(cuff: CuffSpec, pad: int, steps: int = 5) -> tuple[FloatArray, FloatArray]:
    """Vertices (k, 3) m (link frame) and faces (f, 3) of one pad, :data:`PAD_LIFT`
    outside the cuff."""
    g = np.linspace(0.02, 0.98, steps)
    u, v = np.meshgrid(g, g, indexing="ij")
    pts, nrm = pad_surface(cuff, np.full(u.size, pad), u.ravel(), v.ravel())
    verts = pts - PAD_LIFT * nrm
    faces = []
    for i in range(steps - 1):
        for j in range(steps - 1):
            a, b, c, d = (
                i * steps + j,
                (i + 1) * steps + j,
                (i + 1) * steps + j + 1,
                i * steps + j + 1,
            )
            faces += [(a, b, c), (a, c, d)]
    return verts, np.array(faces, np.int32)


class RobotScene:
    """The world of a :class:`LiveLoop` in a viser scene.

    Args:
        server: the viser server.
        loop: the live loop (its model, robot and skin layout).
        on_drag: called on every drag of a cuff pad.
    """

    ROOT = "/world"

    def __init__(self, server: viser.ViserServer, loop: LiveLoop, on_drag: DragHandler) -> None:
        self.server = server
        self.loop = loop
        self.on_drag = on_drag
        self._bodies: dict[int, Any] = {}
        self._pads: list[Any] = []
        self._pad_colour: list[tuple[int, int, int]] = []
        self._nodes: list[Any] = []
        self._obstacles: dict[int, Any] = {}  # obstacle index → its node
        self.build()

    def build(self) -> None:
        """(Re)draw the whole world of the loop's current simulation."""
        for node in self._nodes:
            node.remove()
        self._nodes.clear()
        self._bodies.clear()
        self._pads.clear()
        self._pad_colour.clear()
        self._obstacles.clear()
        self._sent_pose: dict[int, FloatArray] = {}
        self._sent_trail = np.zeros(3)
        self._arrows_shown = self._trail_shown = False
        scene = self.server.scene
        sim = self.loop.sim
        m, world = sim.model, sim.world
        frame = self.loop.frame
        moving = set(int(b) for b in np.unique(m.geom_bodyid) if b != 0)
        for b in sorted(moving):
            node = scene.add_frame(
                f"{self.ROOT}/b{b}",
                show_axes=False,
                position=frame.xpos[b],
                wxyz=frame.xquat[b],
            )
            self._bodies[b] = node
            self._nodes.append(node)
        for g in range(m.ngeom):
            if g in world.cuff_geoms:
                continue
            node = self._geom(m, g)
            if node is not None:
                self._nodes.append(node)
                if g in world.obstacle_geoms:
                    self._obstacles[world.obstacle_geoms.index(g)] = node
                    node.visible = world.obstacle_geoms.index(g) < self.loop.added
        layout = sim.skin.layout
        link_body = {c.name: m.body(c.link).id for c in layout.cuffs}
        for cuff in layout.cuffs:
            b = link_body[cuff.name]
            for k in range(cuff.pad_count):
                verts, faces = pad_mesh(cuff, k)
                board = layout.board_pad(cuff.name, k)
                node = scene.add_mesh_simple(
                    f"{self.ROOT}/b{b}/pad{board}",
                    verts,
                    faces,
                    color=PAD_IDLE,
                    side="double",
                )
                self._bind_drag(node, cuff.name, b)
                while len(self._pads) <= board:
                    self._pads.append(None)
                    self._pad_colour.append(PAD_IDLE)
                self._pads[board] = node
                self._nodes.append(node)
        # hidden until there is something to draw (see show_lines); thickness in pixels:
        # viser's default unit is the metre, and 3 m and 5 m thick lines were the blue
        # disc and the magenta background of the browser test's screenshot
        self.trail, self.arrows = (
            scene.add_line_segments(
                f"{self.ROOT}/{name}",
                _PLACEHOLDER,
                colors=colour,
                thickness=px,
                thickness_units="screen",
                visible=False,
            )
            for name, colour, px in (
                ("trail", (40, 120, 220), 3.0),
                ("arrows", (220, 30, 200), 5.0),
            )
        )
        self._nodes += [self.trail, self.arrows]

    def _geom(self, m: mujoco.MjModel, g: int) -> Any:
        scene = self.server.scene
        kind = int(m.geom_type[g])
        size = m.geom_size[g]
        b = int(m.geom_bodyid[g])
        name = f"{self.ROOT}/b{b}/g{g}" if b else f"{self.ROOT}/g{g}"
        rgba = m.geom_rgba[g]
        colour = _rgb(rgba)
        pose = {"position": m.geom_pos[g].copy(), "wxyz": m.geom_quat[g].copy()}
        G = mujoco.mjtGeom
        if kind == G.mjGEOM_PLANE:
            return scene.add_grid(
                name, 2 * size[0], 2 * size[1], cell_size=0.25, section_size=1.0, **pose
            )
        if kind == G.mjGEOM_BOX:
            return scene.add_box(name, colour, dimensions=2 * size[:3], **pose)
        if kind == G.mjGEOM_SPHERE:
            return scene.add_icosphere(name, float(size[0]), colour, subdivisions=3, **pose)
        if kind == G.mjGEOM_CAPSULE:
            mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 16])
        elif kind == G.mjGEOM_CYLINDER:
            mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
        elif kind == G.mjGEOM_ELLIPSOID:
            mesh = trimesh.creation.icosphere(subdivisions=3)
            mesh.apply_scale(size[:3])
        elif kind == G.mjGEOM_MESH:
            k = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
            f0, nf = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
            mesh = trimesh.Trimesh(m.mesh_vert[v0 : v0 + nv], m.mesh_face[f0 : f0 + nf])
        else:
            return None
        return scene.add_mesh_simple(
            name,
            np.asarray(mesh.vertices, np.float32),
            np.asarray(mesh.faces, np.int32),
            color=colour,
            opacity=None if rgba[3] >= 1 else float(rgba[3]),
            **pose,
        )

    def _bind_drag(self, node: Any, cuff: str, body: int) -> None:
        """Call :attr:`on_drag` on every drag of the pad ``node``.

        The handler is a coroutine, so viser runs it on its event loop as the message
        comes in, in the order the browser sent them: a plain function would be handed
        to viser's thread pool, which costs a thread hand-off per message (waiting for a
        core and the GIL: up to 150 ms on a loaded 2-core machine, ``bench_live.py``)
        and lets a late ``update`` run after the ``end`` — a press after the release,
        the hand pushing on with nobody dragging. It only computes the grab point and
        queues a command for the loop (:meth:`LiveLoop.submit`), so it never holds the
        event loop up."""
        grab: dict[str, FloatArray] = {}

        @node.on_drag
        async def _(event: viser.SceneNodeDragEvent[Any]) -> None:
            start = np.asarray(event.start_position, float)
            end = np.asarray(event.end_position, float)
            f = self.loop.frame
            if event.phase == "start" or "p" not in grab:
                R = _quat_matrix(f.xquat[body])
                grab["p"] = R.T @ (start - f.xpos[body])
            self.on_drag(cuff, event.phase, grab["p"], start, end)
            if event.phase == "end":
                grab.clear()

    def move_obstacle(self, k: int, centre: FloatArray) -> None:
        """Draw obstacle ``k`` centred at ``centre`` (m)."""
        if k in self._obstacles:
            self._obstacles[k].position = centre
            self._obstacles[k].visible = True

    def colour_obstacle(self, k: int, known: bool) -> None:
        """Draw obstacle ``k`` as known (blue) or unseen (red)."""
        if k in self._obstacles:
            self._obstacles[k].color = (51, 115, 217) if known else (217, 64, 64)

    def update(self, frame: Frame) -> int:
        """Pose the moving bodies, colour the pads, draw the trail and the arrows; only
        what changed since the last update is sent (:data:`STILL`). Returns the number
        of properties sent."""
        sent = 0
        with self.server.atomic():
            for b, node in self._bodies.items():
                pose = np.concatenate([frame.xpos[b], frame.xquat[b]])
                last = self._sent_pose.get(b)
                if last is not None and float(np.max(np.abs(pose - last))) < STILL:
                    continue
                self._sent_pose[b] = pose
                node.position = frame.xpos[b]
                node.wxyz = frame.xquat[b]
                sent += 2
            for k, node in enumerate(self._pads):
                if node is None or k >= frame.pad_force.size:
                    continue
                colour = pad_colour(float(frame.pad_force[k]))
                if colour != self._pad_colour[k]:
                    node.color = colour
                    self._pad_colour[k] = colour
                    sent += 1
            trail = frame.trail
            if len(trail) >= 2 and not np.array_equal(trail[-1], self._sent_trail):
                self._sent_trail = trail[-1].copy()
                segments = np.stack([trail[:-1], trail[1:]], axis=1)
                self._trail_shown = show_lines(self.trail, segments, self._trail_shown)
                sent += 1
            arrows = frame.arrows
            if len(arrows) or self._arrows_shown:
                self._arrows_shown = show_lines(self.arrows, arrows, self._arrows_shown)
                sent += 1
        return sent


#: Line segments shorter than this (m) are not drawn (see :func:`show_lines`).
MIN_SEGMENT_M = 1e-4
#: The points of a hidden line node: one segment of some length, never drawn.
_PLACEHOLDER = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.01]]], np.float32)


def show_lines(node: Any, segments: FloatArray, shown: bool) -> bool:
    """Draw the line ``segments`` (k, 2, 3) m with ``node``, leaving out the shorter than
    :data:`MIN_SEGMENT_M` (a hand at rest), and hide the node when none is left (rather
    than sending a placeholder segment); ``shown``: whether it is visible now. Returns
    whether it is visible after."""
    seg = np.asarray(segments, float).reshape(-1, 2, 3)
    keep = seg[np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1) >= MIN_SEGMENT_M]
    if len(keep):
        node.points = keep.astype(np.float32)
    if bool(len(keep)) != shown:
        node.visible = bool(len(keep))
    return bool(len(keep))


def _quat_matrix(wxyz: FloatArray) -> FloatArray:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(wxyz, float))
    return R.reshape(3, 3)
