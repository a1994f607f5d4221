"""MuJoCo contacts on the cuffs → the skin's whole sensing chain → ``SkinContact``s.

Every physics step (the board's 1 kHz sample), :meth:`SkinBridge.sense` takes the contacts
on the cuff geoms (``mj_contactForce``: normal force in the contact frame, first
component), maps each contact point into its cuff's link frame and onto a pad
(:func:`~safetouch.skin.surface_to_pad`), and samples the foam pad model
(:class:`~safetouch.skin.SimulatedSkin`) with the force-weighted touch of every pad. The
board frame is encoded into a byte stream. A sample's inputs (per pad the sums Σ N,
Σ N·u, Σ N·v) are taken at its physics step; its pad model and frame are computed when
the bytes are wanted (:meth:`SkinBridge.read`, :meth:`SkinBridge.take_bytes`, a fault
injected, or :data:`PENDING_SAMPLES` samples pending), all pending samples in one
compiled call from the sums to the bytes (:meth:`~safetouch.skin.SimulatedSkin.sample_frames`):
the same counts, noise and bytes as one :meth:`~safetouch.skin.SimulatedSkin.step` and
:func:`~safetouch.skin.encode_frame` per step, without two Python→kernel round trips per
physics step.
:meth:`SkinBridge.read` is the host side (:class:`~safetouch.skin.BoardHost`):
:class:`~safetouch.skin.FrameDecoder` → :class:`~safetouch.skin.TouchDecoder` (calibrated
on this board) → the cuffs' contacts — exactly what runs against a real board.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from safetouch.model.robot import Robot
from safetouch.sim.world import World
from safetouch.skin import (
    BoardHost,
    FrameDecoder,
    PadFault,
    SimulatedSkin,
    SkinCalibration,
    SkinContact,
    SkinLayout,
    TouchDecoder,
    fit_calibration,
    simulate_reference_samples,
    surface_to_pad,
)

_CAL_CACHE: dict[tuple[int, int], SkinCalibration] = {}

PENDING_SAMPLES = 64
"""Board samples whose inputs :meth:`SkinBridge.sense` holds at most before it computes
their frames."""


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
        host: build the host side (:attr:`decoder`, :attr:`touch` and the board's
            calibration, fitted from a simulated reference procedure) now; a board whose
            bytes are decoded elsewhere (the live sim node) passes False and never pays
            for them (they are built on first use).
    """

    def __init__(self, robot: Robot, world: World, seed: int = 0, *, host: bool = True) -> None:
        self.robot = robot
        self.world = world
        self.layout = SkinLayout.from_cuffs(robot.description.cuffs)
        self.pad_count = self.layout.pad_count
        self.seed = seed
        self.skin = SimulatedSkin(self.pad_count, seed=seed)
        if host:  # fit and warm up now, not inside the first cycle
            _ = self.host  # its decoder and touch decoder with it
        cuffs = {c.name: c for c in robot.description.cuffs}
        self._body_of_cuff = {c.name: world.model.body(c.link).id for c in robot.description.cuffs}
        # geom id → index into self._cuffs, or -1 for every geom that is not a cuff
        self._cuffs = [cuffs[name] for name in world.cuff_geoms.values()]
        self._cuff_index = [-1] * world.model.ngeom
        for j, g in enumerate(world.cuff_geoms):
            self._cuff_index[g] = j
        # per cuff geom j: its body, its index in the layout and its pads' board indices
        names = [c.name for c in self.layout.cuffs]
        self._layout_cuff = [names.index(c.name) for c in self._cuffs]
        self._bodies = [self._body_of_cuff[c.name] for c in self._cuffs]
        self._board_pads = [
            [self.layout.board_pad(ci, k) for k in range(self.layout.cuffs[ci].pad_count)]
            for ci in self._layout_cuff
        ]
        self._kernels = self.layout.kernels()
        self._where = (np.empty(1, dtype=np.int64), np.empty(1), np.empty(1))  # pad, u, v
        # the pending samples' inputs, one row each: per-pad sums (N, N·u, N·v) and the
        # board time (µs); rows [0, _pending) are taken, every other row is zero
        shape = (PENDING_SAMPLES, self.pad_count)
        self._force = np.zeros(shape)
        self._uf = np.zeros(shape)
        self._vf = np.zeros(shape)
        self._stamps = np.zeros(PENDING_SAMPLES, dtype=np.int64)
        self._pending = 0
        self._buffer = bytearray()
        self._seq = 0
        self._f6 = np.zeros(6)
        self._data: mujoco.MjData | None = None  # the MjData whose views _accumulate holds
        self._xmat = self._xpos = np.zeros((0, 3))
        # the compiled call from the sums to the bytes, built now, not in the first cycle
        self.skin.sample_frames(self._force, self._uf, self._vf, 0, 0, self._stamps)

    @functools.cached_property
    def decoder(self) -> FrameDecoder:
        """The host's frame decoder (bytes → frames)."""
        return FrameDecoder(self.pad_count)

    @functools.cached_property
    def touch(self) -> TouchDecoder:
        """The host's touch decoder, calibrated on this board (:func:`board_calibration`)."""
        return TouchDecoder(board_calibration(self.pad_count, self.seed))

    @functools.cached_property
    def host(self) -> BoardHost:
        """The host's chain: :attr:`decoder` → :attr:`touch` → the layout's contacts."""
        return BoardHost(self.layout, self.decoder, self.touch)

    def sense(self, data: mujoco.MjData) -> None:
        """One board sample from the current contacts (call after each physics step)."""
        k = self._pending
        if k == PENDING_SAMPLES:
            self.flush()
            k = 0
        if data.ncon:
            self._accumulate(data, k)
        self._stamps[k] = round(data.time * 1e6)
        self._pending = k + 1

    def flush(self) -> None:
        """Compute the pending samples' pad counts and frames (into the byte stream): one
        compiled call from the force sums to the bytes
        (:meth:`~safetouch.skin.SimulatedSkin.sample_frames`, which also clears them)."""
        k = self._pending
        if not k:
            return
        self._buffer += self.skin.sample_frames(
            self._force, self._uf, self._vf, k, self._seq, self._stamps
        )
        self._seq += k
        self._pending = 0

    def inject_fault(self, pad: int, fault: PadFault) -> None:
        """Start a fault on the board's ``pad`` from the next sample on."""
        self.flush()  # the samples taken so far are without it
        self.skin.inject_fault(pad, fault)

    def _accumulate(self, data: mujoco.MjData, row: int) -> None:
        """Add the normal force of each cuff contact to its pad (force-weighted u, v) in
        pending sample ``row``."""
        index = self._cuff_index
        if data is not self._data:  # the bodies' poses as views of this MjData's arrays
            self._data, self._xmat, self._xpos = data, data.xmat.reshape(-1, 3, 3), data.xpos
        contact = data.contact
        # a few contacts per step: a Python scan beats array calls on (ncon, 2)
        for i, (g1, g2) in enumerate(contact.geom.tolist()):
            j = index[g1] if index[g1] >= 0 else index[g2]
            if j < 0:
                continue
            mujoco.mj_contactForce(self.world.model, data, i, self._f6)
            fn = float(self._f6[0])
            if fn <= 0.0:
                continue
            b = self._bodies[j]
            p_link = self._xmat[b].T @ (contact.pos[i] - self._xpos[b])
            # surface_to_pad of the one point, on the layout's compiled entry point
            where_pad, where_u, where_v = self._where
            if self._kernels.surface_to_pad(
                p_link[None], self._layout_cuff[j], where_pad, where_u, where_v,
                self._kernels.geometry,
            ):  # fmt: skip
                pad, uu, vv = surface_to_pad(self._cuffs[j], p_link[None])  # NaN: its warning
                k = self.layout.board_pad(self._cuffs[j].name, int(pad[0]))
                u, v = float(uu[0]), float(vv[0])
            else:
                k = self._board_pads[j][int(where_pad[0])]
                u, v = float(where_u[0]), float(where_v[0])
            self._force[row, k] += fn
            self._uf[row, k] += fn * u
            self._vf[row, k] += fn * v

    def take_bytes(self) -> bytes:
        """Every byte the board sent since the last call (what :meth:`read` decodes):
        for a host elsewhere, e.g. the live sim node's ``/skin/board``."""
        self.flush()
        out = bytes(self._buffer)
        self._buffer.clear()
        return out

    def read(self) -> tuple[list[SkinContact], tuple[str, ...]]:
        """Decode every byte the board sent since the last call
        (:class:`~safetouch.skin.BoardHost`).

        Returns:
            The newest contacts and the pads' faults (texts).
        """
        self.flush()
        out = self.host.read(self._buffer)
        self._buffer.clear()
        return out
