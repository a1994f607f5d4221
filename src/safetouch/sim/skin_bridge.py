"""MuJoCo contacts on the cuffs → the skin's whole sensing chain → ``SkinContact``s.

Every physics step (the board's 1 kHz sample), :meth:`SkinBridge.sense` takes the contacts
on the cuff geoms (``mj_contactForce``: normal force in the contact frame, first
component), maps each contact point into its cuff's link frame and onto a pad
(:func:`~safetouch.skin.surface_to_pad`), and samples the foam pad model
(:class:`~safetouch.skin.SimulatedSkin`) with the force-weighted touch of every pad. The
board frame is encoded (:func:`~safetouch.skin.encode_frame`) into a byte stream.
:meth:`SkinBridge.read` is the host side: :class:`~safetouch.skin.FrameDecoder` →
:class:`~safetouch.skin.TouchDecoder` (calibrated on this board) →
:meth:`~safetouch.skin.SkinLayout.contacts` — exactly what runs against a real board.
"""

from __future__ import annotations

import mujoco
import numpy as np

from safetouch.model.robot import Robot
from safetouch.sim.world import World
from safetouch.skin import (
    FAULT_REASONS,
    FrameDecoder,
    SimulatedSkin,
    SkinCalibration,
    SkinContact,
    SkinLayout,
    TouchDecoder,
    encode_frame,
    fit_calibration,
    simulate_reference_samples,
    surface_to_pad,
)

_CAL_CACHE: dict[tuple[int, int], SkinCalibration] = {}


def board_calibration(pad_count: int, seed: int) -> SkinCalibration:
    """The factory calibration of the simulated board ``seed`` (cached per process)."""
    key = (pad_count, seed)
    if key not in _CAL_CACHE:
        board = SimulatedSkin(pad_count, seed=seed)
        _CAL_CACHE[key] = fit_calibration(simulate_reference_samples(board))
    return _CAL_CACHE[key]


class SkinBridge:
    """The simulated sensor board and the host-side decoding chain.

    Args:
        robot: the robot (its cuffs and link names).
        world: the MuJoCo world.
        seed: the board's part-to-part variation and noise.
    """

    def __init__(self, robot: Robot, world: World, seed: int = 0) -> None:
        self.robot = robot
        self.world = world
        self.layout = SkinLayout.from_cuffs(robot.description.cuffs)
        self.pad_count = self.layout.pad_count
        self.skin = SimulatedSkin(self.pad_count, seed=seed)
        self.decoder = FrameDecoder(self.pad_count)
        self.touch = TouchDecoder(board_calibration(self.pad_count, seed))
        cuffs = {c.name: c for c in robot.description.cuffs}
        self._cuff_of_geom = {g: cuffs[name] for g, name in world.cuff_geoms.items()}
        self._body_of_cuff = {c.name: world.model.body(c.link).id for c in robot.description.cuffs}
        self._buffer = bytearray()
        self._seq = 0
        self._f6 = np.zeros(6)

    def sense(self, data: mujoco.MjData) -> None:
        """One board sample from the current contacts (call after each physics step)."""
        m = self.world.model
        force = np.zeros(self.pad_count)
        uf = np.zeros(self.pad_count)
        vf = np.zeros(self.pad_count)
        for i in range(data.ncon):
            c = data.contact[i]
            cuff = self._cuff_of_geom.get(c.geom1) or self._cuff_of_geom.get(c.geom2)
            if cuff is None:
                continue
            mujoco.mj_contactForce(m, data, i, self._f6)
            fn = float(self._f6[0])
            if fn <= 0.0:
                continue
            b = self._body_of_cuff[cuff.name]
            R = data.xmat[b].reshape(3, 3)
            p_link = R.T @ (c.pos - data.xpos[b])
            pad, u, v = surface_to_pad(cuff, p_link[None])
            k = self.layout.board_pad(cuff.name, int(pad[0]))
            force[k] += fn
            uf[k] += fn * float(u[0])
            vf[k] += fn * float(v[0])
        touched = force > 0
        u = np.where(touched, uf / np.where(touched, force, 1.0), 0.5)
        v = np.where(touched, vf / np.where(touched, force, 1.0), 0.5)
        channels = self.skin.step(u, v, force)
        stamp_us = round(data.time * 1e6)
        self._buffer += encode_frame(self._seq, stamp_us, channels)
        self._seq += 1

    def read(self) -> tuple[list[SkinContact], tuple[str, ...]]:
        """Decode every byte the board sent since the last call.

        Returns:
            The newest contacts and the pads' faults (texts).
        """
        frames = self.decoder.feed(bytes(self._buffer))
        self._buffer.clear()
        if not frames:
            return [], ()
        batch = self.touch.update_frames(frames)
        row = batch.row(-1)
        contacts = self.layout.contacts(row, frames[-1].stamp_us * 1e-6)
        faults = tuple(
            f"pad {k}: {FAULT_REASONS[int(code)]}" for k, code in enumerate(row.fault) if code
        )
        return (contacts if row.ready else []), faults
