"""Offscreen rendering of a recording's frames with MuJoCo.

:class:`FrameRenderer` loads the recorded world, dresses it for pictures
(:func:`safetouch.sim.world.add_scenery`, a floor under the lowest geom), colours the
obstacles, picks a camera that frames the whole run and renders cycle after cycle.
``mujoco`` comes from :func:`safetouch.report.gl.import_mujoco` (the offscreen backend).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from safetouch.errors import RenderError
from safetouch.model.lie import FloatArray
from safetouch.report.gl import import_mujoco
from safetouch.report.style import finite_rows
from safetouch.sim.recording import Recording
from safetouch.sim.world import add_scenery


class FrameRenderer:
    """Renders frames of a recording offscreen (one MuJoCo model, data and renderer)."""

    def __init__(
        self, rec: Recording, width: int, height: int, trail: bool = True, shadows: bool = True
    ) -> None:
        """``width`` × ``height`` px frames of ``rec``; ``trail`` draws the hand's path so
        far, ``shadows`` the key light's shadows (in software OpenGL the shadow pass costs
        about three quarters of a frame, so small frames such as the GIF's go without)."""
        self.mj = import_mujoco()
        mj = self.mj
        if not rec.mjcf.strip():
            raise RenderError("the recording has no MuJoCo world (mjcf is empty)")
        if len(rec.t) == 0:
            raise RenderError("the recording has no samples")
        self.rec, self.trail = rec, trail
        self.width, self.height = width, height
        try:
            spec = mj.MjSpec.from_string(rec.mjcf)
        except Exception as err:
            raise RenderError(f"the recording's MJCF does not parse: {err}") from err
        try:
            floor = self._floor_height(spec.compile())
            add_scenery(spec, floor)
            self.m = spec.compile()
        except Exception as err:
            raise RenderError(f"the recording's MuJoCo world does not load: {err}") from err
        glob = self.m.vis.global_
        glob.offwidth, glob.offheight = max(width, glob.offwidth), max(height, glob.offheight)
        self.d = mj.MjData(self.m)
        self._joint_adr = self._joint_addresses()
        self._colour_obstacles()
        self.camera = self._camera()
        try:
            self.renderer = mj.Renderer(self.m, height=height, width=width)
            self.renderer.scene.flags[mj.mjtRndFlag.mjRND_SHADOW] = shadows
        except Exception as err:
            backend = os.environ.get("MUJOCO_GL", "<unset>")
            raise RenderError(
                f"offscreen rendering is not available (MUJOCO_GL={backend}): "
                f"{type(err).__name__}: {err}. Set MUJOCO_GL=egl or osmesa before starting, "
                "or skip rendering."
            ) from err

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # set-up

    def _floor_height(self, model: Any) -> float:
        d = self.mj.MjData(model)
        self._set(model, d, 0, self._addresses(model))
        z = d.geom_xpos[:, 2] - model.geom_rbound
        keep = model.geom_type != self.mj.mjtGeom.mjGEOM_PLANE
        return float(z[keep].min()) - 0.002 if keep.any() else 0.0

    def _addresses(self, model: Any) -> list[tuple[int, int]]:
        """(column of rec.q, qpos address) for the recording's joints found in ``model``."""
        out = []
        for j, name in enumerate(self.rec.joint_names):
            jid = self.mj.mj_name2id(model, self.mj.mjtObj.mjOBJ_JOINT, name)
            if jid >= 0:
                out.append((j, int(model.jnt_qposadr[jid])))
        return out

    def _joint_addresses(self) -> list[tuple[int, int]]:
        return self._addresses(self.m)

    def _colour_obstacles(self) -> None:
        for o in self.rec.obstacles:
            gid = self.mj.mj_name2id(self.m, self.mj.mjtObj.mjOBJ_GEOM, o.name)
            if gid >= 0:
                rgba = (0.18, 0.44, 0.82, 0.85) if o.known else (0.84, 0.16, 0.16, 0.9)
                self.m.geom_rgba[gid] = rgba
                self.m.geom_matid[gid] = -1

    def _set(self, model: Any, d: Any, i: int, adr: list[tuple[int, int]]) -> None:
        rec = self.rec
        qpos = np.asarray(rec.qpos, float)
        if qpos.ndim == 2 and qpos.shape[1] == model.nq and len(qpos) > i:
            d.qpos[:] = qpos[i]
        else:
            d.qpos[:] = model.qpos0
            q = np.asarray(rec.q, float)
            for j, a in adr:
                d.qpos[a] = q[i, j]
        mocap = np.asarray(rec.mocap, float)
        if model.nmocap and mocap.ndim == 3 and mocap.shape[1] == model.nmocap and len(mocap) > i:
            pos = mocap[i].copy()
            bad = ~np.isfinite(pos).all(axis=1)
            if bad.any():
                home = model.body_pos[model.body_mocapid >= 0][
                    np.argsort(model.body_mocapid[model.body_mocapid >= 0])
                ]
                pos[bad] = home[bad]
            d.mocap_pos[:] = pos
        self.mj.mj_forward(model, d)

    def _frame_points(self, i: int) -> tuple[FloatArray, FloatArray]:
        """What must be in the picture at cycle ``i``: (P, 3) points (m) and (P,) margins
        (m) — geom centres or capsule ends with their radii, plus the scenario's objects.
        Planes, large static geoms (tables, walls) and mocap bodies while the recording has
        no human hand (NaN) are left out."""
        mj, m, d, rec = self.mj, self.m, self.d, self.rec
        self._set(m, d, i, self._joint_adr)
        pts: list[FloatArray] = []
        margins: list[float] = []
        G = mj.mjtGeom
        no_human = not np.isfinite(np.asarray(rec.human[i], float)).all()
        for g in range(m.ngeom):
            kind = m.geom_type[g]
            body = m.geom_bodyid[g]
            static = m.body_weldid[body] == 0 and m.body_mocapid[body] < 0
            if kind == G.mjGEOM_PLANE or (static and m.geom_rbound[g] > 0.4):
                continue
            if no_human and m.body_mocapid[body] >= 0:
                continue  # the human hand waits out of the scene
            if m.geom_rgba[g, 3] == 0:
                continue
            c = d.geom_xpos[g].copy()
            if kind in (G.mjGEOM_CAPSULE, G.mjGEOM_CYLINDER):
                ax = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
                pts += [c + ax, c - ax]
                margins += [float(m.geom_size[g, 0])] * 2
            elif kind == G.mjGEOM_SPHERE:
                pts.append(c)
                margins.append(float(m.geom_size[g, 0]))
            else:
                pts.append(c)
                margins.append(float(m.geom_rbound[g]))
        extra = [finite_rows(rec.human[i]), finite_rows(np.asarray(rec.hand[i]))]
        if rec.target is not None:
            extra.append(np.asarray(rec.target, float).reshape(1, 3))
        for e in extra:
            pts += list(e)
            margins += [0.04] * len(e)
        for o in rec.obstacles:
            pts += [np.asarray(o.a, float), np.asarray(o.b, float)]
            margins += [o.radius] * 2
        return np.array(pts).reshape(-1, 3), np.array(margins)

    def _key_points(self, i: int) -> list[tuple[FloatArray, float]]:
        """Points a good view sees at cycle ``i`` with how far in front of them a ray may
        stop (m): the hand, the human hand, the obstacles, the target."""
        rec = self.rec
        out = [(np.asarray(rec.hand[i], float), 0.07)]
        human = np.asarray(rec.human[i], float)
        if np.isfinite(human).all():
            out.append((human, 0.08))
        for o in rec.obstacles:
            out.append(((np.asarray(o.a, float) + np.asarray(o.b, float)) / 2, o.radius + 0.01))
        if rec.target is not None:
            out.append((np.asarray(rec.target, float), 0.03))
        return out

    @staticmethod
    def _axes(azimuth: float, elevation: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        az, el = math.radians(azimuth), math.radians(elevation)
        f = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        r = np.cross(f, [0.0, 0.0, 1.0])
        r /= np.linalg.norm(r)
        return f, r, np.cross(r, f)

    def _camera(self) -> Any:
        """A free camera that frames the arm, the obstacles, the human hand and the target
        over the whole run.

        Twelve azimuths at 22° elevation are tried; each gets the distance that fits every
        point of :meth:`_frame_points` (sampled over the run) into the picture, and a score:
        how many of the :meth:`_key_points` a ray from the camera reaches unoccluded, plus
        a preference for a three-quarter view from the front of the robot.
        """
        mj, m, d, rec = self.mj, self.m, self.d, self.rec
        samples = [int(i) for i in np.unique(np.linspace(0, len(rec.t) - 1, 6).round())]
        framed = [self._frame_points(i) for i in samples]
        P = np.concatenate([p for p, _ in framed])
        M = np.concatenate([r for _, r in framed])
        lo, hi = (P - M[:, None]).min(axis=0), (P + M[:, None]).max(axis=0)
        centre = (lo + hi) / 2
        base = d.xpos[1].copy() if m.nbody > 1 else np.zeros(3)
        front = centre[:2] - base[:2]
        front = front / np.linalg.norm(front) if np.linalg.norm(front) > 1e-6 else np.array([1, 0])
        ty = math.tan(math.radians(float(m.vis.global_.fovy)) / 2) * 0.9
        tx = ty * self.width / self.height
        elevation = -22.0
        geomid = np.zeros(1, np.int32)
        best: tuple[float, float, float] = (-math.inf, 0.0, 1.0)
        for azimuth in range(0, 360, 30):
            f, r, u = self._axes(azimuth, elevation)
            v = P - centre
            depth_off = v @ f
            need = np.maximum(
                (np.abs(v @ r) + M) / tx - depth_off, (np.abs(v @ u) + M) / ty - depth_off
            )
            dist = float(max(need.max(), 0.3))
            score = 0.0
            for i in samples:
                self._set(m, d, i, self._joint_adr)
                eye = centre - dist * f
                for p, tol in self._key_points(i):
                    ray = p - eye
                    length = float(np.linalg.norm(ray))
                    hit = mj.mj_ray(m, d, eye, ray / length, None, 1, -1, geomid)
                    score += float(hit < 0 or hit >= length - tol)
            side = -f[:2] / np.linalg.norm(f[:2])
            off = math.degrees(math.acos(float(np.clip(side @ front, -1.0, 1.0))))
            score = score / max(len(samples), 1) + 0.5 * math.cos(math.radians(off - 40.0))
            if score > best[0]:
                best = (score, float(azimuth), dist)
        cam = mj.MjvCamera()
        cam.type = mj.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = centre
        cam.azimuth = best[1]
        cam.elevation = elevation
        cam.distance = best[2]
        return cam

    # drawing

    def _add_markers(self, i: int) -> None:
        mj, scn, rec = self.mj, self.renderer.scene, self.rec
        eye = np.eye(3).ravel()
        if rec.target is not None and scn.ngeom < scn.maxgeom:
            g = scn.geoms[scn.ngeom]
            mj.mjv_initGeom(
                g,
                mj.mjtGeom.mjGEOM_SPHERE,
                np.array([0.02, 0, 0]),
                np.asarray(rec.target, float),
                eye,
                np.array([0.1, 0.75, 0.2, 0.8], np.float32),
            )
            scn.ngeom += 1
        if not self.trail or i < 1:
            return
        hand = np.asarray(rec.hand, float)[: i + 1]
        idx = np.unique(np.linspace(0, i, min(i + 1, 120)).round().astype(int))
        rgba = np.array([0.1, 0.16, 0.3, 0.9], np.float32)
        pts = hand[idx]
        # a segment is drawn when both ends are finite and it is not of zero length
        drawn = np.isfinite(pts).all(axis=1)
        drawn = drawn[:-1] & drawn[1:]
        drawn &= ~np.isclose(pts[:-1], pts[1:]).all(axis=1)
        for k in np.flatnonzero(drawn):
            if scn.ngeom >= scn.maxgeom:
                break
            p, q = pts[k], pts[k + 1]
            g = scn.geoms[scn.ngeom]
            mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), eye, rgba)
            mj.mjv_connector(g, mj.mjtGeom.mjGEOM_LINE, 3.0, p, q)
            scn.ngeom += 1

    def render(self, i: int) -> np.ndarray:
        """(H, W, 3) uint8 image of cycle ``i``."""
        self._set(self.m, self.d, i, self._joint_adr)
        try:
            self.renderer.update_scene(self.d, camera=self.camera)
            self._add_markers(i)
            return np.asarray(self.renderer.render()).copy()
        except Exception as err:
            raise RenderError(f"rendering frame {i} failed: {err}") from err


__all__ = [
    "FrameRenderer",
]
