"""The compiled TouchDecoder against the numpy decoder it replaced (``reference_touch.py``).

Seeded streams from the simulated board — idle stretches, touches, releases, ramps,
injected faults (open, short, stuck, saturated), board pad-status bits, random counts,
stamp gaps and wraps — decoded by both in batches of 1 … 100 frames through every entry
point; the readings must agree exactly (touch states, fault codes, ready flags) and to
1e-9 (u, v, force).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from reference_touch import ReferenceTouchDecoder

from safetouch.skin.calibration import SkinCalibration, fit_calibration, simulate_reference_samples
from safetouch.skin.pad_model import CHANNELS, PadFault
from safetouch.skin.protocol import Frame
from safetouch.skin.readings import FAULT_REASONS, PadBatch
from safetouch.skin.simulated_skin import SimulatedSkin
from safetouch.skin.touch import TouchConfig, TouchDecoder

FAULTS = [
    "open:x",
    "open:y",
    "short:x",
    "short:y",
    *(f"stuck:{c}" for c in CHANNELS),
    *(f"saturated:{c}" for c in CHANNELS),
]


def stream(pads: int, n: int, seed: int, idle: int = 600) -> tuple[np.ndarray, np.ndarray]:
    """(n, P, 6) uint16 channels and (n, P) pad status of a scripted board (fresh copies
    of one simulation per argument set: the five configurations share a seed's stream)."""
    chans, status = _stream(pads, n, seed, idle)
    return chans.copy(), status.copy()


@functools.cache
def _stream(pads: int, n: int, seed: int, idle: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    skin = SimulatedSkin(pads, seed=seed)
    chans = np.empty((n, pads, 6), dtype=np.uint16)
    status = np.zeros((n, pads), dtype=np.uint8)
    u = rng.uniform(0, 1, pads)
    v = rng.uniform(0, 1, pads)
    peak = np.zeros(pads)
    for k in range(n):
        if k >= idle and k % 150 == 0:  # a new script segment per pad
            u = rng.uniform(0, 1, pads)
            v = rng.uniform(0, 1, pads)
            peak = np.where(rng.random(pads) < 0.6, rng.choice([0.45, 1.0, 5.0, 30.0], pads), 0.0)
        phase = (k % 150) / 150
        # ramp up, hold, overshoot and come down (unloading branch), release
        shape = np.interp(phase, [0, 0.2, 0.45, 0.55, 0.7, 0.85, 1], [0, 1, 1, 1.6, 1, 0, 0])
        force = peak * shape if k >= idle else np.zeros(pads)
        if k >= idle and k % 97 == 13:
            skin.inject_fault(int(rng.integers(0, pads)), PadFault.parse(str(rng.choice(FAULTS))))
        if k >= idle and k % 131 == 70:
            skin.clear_faults(int(rng.integers(0, pads)))
        chans[k] = skin.step(u, v, force)
        if k >= idle and k % 211 < 4:  # board status bits on a pad for a few frames
            status[k, (k // 211) % pads] = int(rng.integers(1, 4))
        if k >= idle and k % 389 == 7:  # a burst of random counts on one pad
            chans[k, int(rng.integers(0, pads))] = rng.integers(0, 4096, 6)
    return chans, status


def stamps(n: int, seed: int) -> list[int]:
    """Board stamps (µs) with jitter, gaps, a repeat, an over-long gap and a 2³² wrap."""
    rng = np.random.default_rng(seed)
    out = []
    t = 2**32 - 400_000  # wraps after 400 frames
    for k in range(n):
        step = 1000
        if k % 173 == 5:
            step = int(rng.integers(2000, 9000))  # lost frames
        elif k % 251 == 9:
            step = 0  # a repeated stamp
        elif k % 509 == 300:
            step = 2_000_000  # longer than a second: the nominal rate is used
        t = (t + step + int(rng.integers(-20, 21))) % 2**32
        out.append(t)
    return out


def assert_same(new: PadBatch, old: PadBatch) -> None:
    # np.array_equal and a plain |a − b| ≤ 1e-9 first (a tenth of the cost); where either
    # fails (a difference, or NaN in u, v, force) the numpy.testing assertion decides
    for name in ("ready", "touched", "fault"):
        a, b = getattr(new, name), getattr(old, name)
        if not np.array_equal(a, b):
            np.testing.assert_array_equal(a, b)
    for name in ("u", "v", "force"):
        a, b = getattr(new, name), getattr(old, name)
        if not (np.shape(a) == np.shape(b) and np.all(np.abs(a - b) <= 1e-9)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    for name in ("touched", "fault", "ready"):
        assert getattr(new, name).dtype == getattr(old, name).dtype
    assert new.u.dtype == new.v.dtype == new.force.dtype == np.float64


def batch_sizes(n: int, seed: int, largest: int) -> list[int]:
    rng = np.random.default_rng(seed)
    sizes = []
    while sum(sizes) < n:
        sizes.append(int(min(rng.choice([1, 1, 2, 3, 7, 32, rng.integers(1, largest + 1)]), n)))
    sizes[-1] -= sum(sizes) - n
    return [s for s in sizes if s > 0]


@functools.cache
def cal16() -> SkinCalibration:
    """The nominal 16-pad calibration, made on first use (at import its pad model would
    load, cold: compile, in every test worker during collection: tests/conftest.py)."""
    return SkinCalibration.nominal(16)


@pytest.fixture(scope="module")
def fitted32() -> SkinCalibration:
    return fit_calibration(simulate_reference_samples(SimulatedSkin(32, seed=4)))


CONFIGS = {
    "default": TouchConfig(),
    "short start": TouchConfig(baseline_frames=37),
    "no hysteresis": TouchConfig(compensate_hysteresis=False, baseline_frames=100),
    "icub": TouchConfig(freeze_baseline_when_touched=False, baseline_frames=50),
    "twitchy": TouchConfig(
        press_frames=1, release_frames=1, fault_confirm_frames=1, stuck_frames=6, filter_tau=0
    ),
}


@pytest.mark.parametrize("config", CONFIGS, ids=list(CONFIGS))
@pytest.mark.parametrize("seed", [1, 2])
def test_update_frames_equals_the_numpy_decoder(config: str, seed: int) -> None:
    pads, n = 16, 2400
    chans, status = stream(pads, n, seed)
    st = stamps(n, seed)
    frames = [Frame(k & 0xFFFF, st[k], 0, chans[k], status[k]) for k in range(n)]
    new = TouchDecoder(cal16(), CONFIGS[config])
    old = ReferenceTouchDecoder(cal16(), CONFIGS[config])
    i = 0
    touched = faults = 0
    for size in batch_sizes(n, seed, 100):
        a = new.update_frames(frames[i : i + size])
        b = old.update_frames(frames[i : i + size])
        assert_same(a, b)
        touched += int(b.touched.sum())
        faults += int((b.fault != 0).sum())
        i += size
    # the streams do exercise touches and faults, and the states end equal
    print(f"\n{config}: {touched} touched, {faults} faulty pad-frames")
    assert touched > 300 and faults > 100
    assert set(np.unique(b.fault)) <= set(range(len(FAULT_REASONS)))
    np.testing.assert_array_equal(new.touched, old.touched)
    np.testing.assert_array_equal(new.fault, old.fault)
    np.testing.assert_allclose(new.baseline, old.baseline, rtol=1e-12, atol=0)
    np.testing.assert_allclose(new.noise_g, old.noise_g, rtol=1e-9, atol=1e-30)
    assert new.ready == old.ready and new.frames == old.frames


@pytest.mark.parametrize("pads", [1, 32])
def test_every_entry_point_equals_the_numpy_decoder(pads: int, fitted32: SkinCalibration) -> None:
    """update_arrays, update_frame, update_batch (with and without pad status, integer
    and float channels, k up to 100) against the same calls on the numpy decoder."""
    n = 1800
    chans, status = stream(pads, n, seed=7 + pads, idle=550)
    cal = fitted32 if pads == 32 else SkinCalibration.nominal(1)
    new, old = TouchDecoder(cal), ReferenceTouchDecoder(cal)
    st = stamps(n, 3)
    rng = np.random.default_rng(pads)
    i = 0
    for size in batch_sizes(n, pads, 100):
        c, s = chans[i : i + size], status[i : i + size]
        kind = int(rng.integers(0, 5))
        if kind == 0 or size == 1:
            for j in range(size):
                if j % 2:
                    r, q = new.update_arrays(c[j], s[j]), old.update_arrays(c[j], s[j])
                else:
                    f = Frame(0, st[i + j], 0, c[j], s[j])
                    r, q = new.update_frame(f), old.update_frame(f)
                a = PadBatch(*(np.asarray(getattr(r, x))[None] for x in PadBatch.__annotations__))
                b = PadBatch(*(np.asarray(getattr(q, x))[None] for x in PadBatch.__annotations__))
                assert_same(a, b)
                assert r.readings() == q.readings()
        elif kind == 1:
            assert_same(new.update_batch(c), old.update_batch(c))
        elif kind == 2:
            dt = float(rng.uniform(0.0005, 0.004))
            assert_same(new.update_batch(c, s, dt), old.update_batch(c, s, dt))
        elif kind == 3:  # averaged (float) counts and int64 status
            cf = c.astype(np.float64) + rng.uniform(-0.4, 0.4, c.shape)
            si = s.astype(np.int64) + 256 * rng.integers(-1, 2, s.shape)
            assert_same(new.update_batch(cf, si), old.update_batch(cf, si))
        else:  # int64 counts
            ci = c.astype(np.int64)
            assert_same(new.update_batch(ci, s), old.update_batch(ci, s))
        i += size


def test_idle_and_touched_batches_of_two_like_the_sim() -> None:
    """The simulation's pattern: two frames per control cycle, idle, then touched."""
    pads = 32
    chans, status = stream(pads, 3000, seed=11)
    cal = SkinCalibration.nominal(pads)
    new, old = TouchDecoder(cal), ReferenceTouchDecoder(cal)
    for i in range(0, 3000, 2):
        frames = [Frame(k, 1000 * k, 0, chans[k], status[k]) for k in (i, i + 1)]
        assert_same(new.update_frames(frames), old.update_frames(frames))


def test_fault_codes_match_their_reasons() -> None:
    from safetouch.skin import readings as t

    assert FAULT_REASONS[t.FAULT_SATURATED] == "saturated channel x"
    assert FAULT_REASONS[t.FAULT_STUCK] == "stuck channel x"
    assert FAULT_REASONS[t.FAULT_STUCK - 1] == "saturated channel iy"
    assert FAULT_REASONS[t.FAULT_BOARD_OVERCURRENT] == "board: drive overcurrent"
    assert FAULT_REASONS[t.FAULT_BOARD_ADC] == "board: ADC error"
    assert len(FAULT_REASONS) == t.FAULT_BOARD_ADC + 1


def test_public_state_is_a_snapshot_and_assignable() -> None:
    """As with the numpy decoder: arrays read from the decoder do not change under later
    frames, and assigned state (as the accuracy test does) is used."""
    pads = 4
    chans, _ = stream(pads, 700, seed=3, idle=650)
    dec = TouchDecoder(SkinCalibration.nominal(pads), TouchConfig(baseline_frames=20))
    dec.update_batch(chans[:30])
    base, touched, fault = dec.baseline, dec.touched, dec.fault
    kept = base.copy(), touched.copy(), fault.copy()
    dec.update_batch(chans[30:700])
    for a, b in zip((base, touched, fault), kept, strict=True):
        np.testing.assert_array_equal(a, b)
    ref = ReferenceTouchDecoder(SkinCalibration.nominal(pads), TouchConfig(baseline_frames=20))
    ref.update_batch(chans[:30])
    ref.update_batch(chans[30:700])
    for d in (dec, ref):
        d.baseline = np.full(pads, 1e-6)
        d._g_press = np.full(pads, 1e-7)
    assert_same(dec.update_batch(chans[600:700]), ref.update_batch(chans[600:700]))
