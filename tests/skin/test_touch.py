"""Touch decoding against the simulated foam, noise on: the issue's acceptance figures.

Figures are printed (``pytest -s``) as well as asserted.
"""

from __future__ import annotations

import functools
import time

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import safetouch
from safetouch.errors import SkinError
from safetouch.skin.calibration import (
    SkinCalibration,
    eval_piecewise_linear,
    fit_calibration,
    simulate_reference_samples,
)
from safetouch.skin.cuff import pad_surface
from safetouch.skin.pad_model import CHANNELS, PadFault
from safetouch.skin.protocol import Frame
from safetouch.skin.readings import FAULT_REASONS, PadArrays
from safetouch.skin.serial_link import demo_script
from safetouch.skin.simulated_skin import SimulatedSkin
from safetouch.skin.touch import TouchConfig, TouchDecoder

CUFF = safetouch.load_robot("cora").description.cuffs[0]  # the default cuff
P = CUFF.pad_count


def board(seed: int, rate_hz: float = 1000.0) -> tuple[SimulatedSkin, SkinCalibration]:
    skin = SimulatedSkin(P, rate_hz=rate_hz, seed=seed)
    return skin, fit_calibration(simulate_reference_samples(skin))


def started(
    skin: SimulatedSkin, cal: SkinCalibration, config: TouchConfig | None = None
) -> TouchDecoder:
    dec = TouchDecoder(cal, config, rate_hz=skin.rate_hz)
    while not dec.ready:
        dec.update_arrays(skin.step(0.5, 0.5, 0.0))
    return dec


def test_accuracy_over_a_thousand_touches() -> None:
    skin, cal = board(seed=3)
    dec = started(skin, cal)
    # the same decoder without hysteresis compensation, fed the same frames
    plain = TouchDecoder(cal, TouchConfig(compensate_hysteresis=False))
    for name in ("baseline", "noise_g", "_g_press", "_n_start"):
        setattr(plain, name, np.copy(getattr(dec, name)))
    rng = np.random.default_rng(5)
    pad_idx = np.arange(P)
    load_err, unload_err, unload_plain, forces, pos_err = [], [], [], [], []
    missed = 0

    def step(u: np.ndarray, v: np.ndarray, f: np.ndarray):  # type: ignore[no-untyped-def]
        ch = skin.step(u, v, f)
        return dec.update_arrays(ch), plain.update_arrays(ch)

    for _ in range(64):  # 64 × 16 pads = 1024 touches
        u, v = rng.uniform(0, 1, P), rng.uniform(0, 1, P)
        force = np.exp(rng.uniform(np.log(1.0), np.log(50.0), P))
        for k in range(20):
            step(u, v, force * (k + 1) / 20)
        for _ in range(30):
            r, _ = step(u, v, force)
        missed += int((~r.touched).sum())
        load_err.append(r.force - force)
        forces.append(force)
        p_true, _ = pad_surface(CUFF, pad_idx, u, v)
        p_meas, _ = pad_surface(CUFF, pad_idx, r.u, r.v)
        pos_err.append(np.linalg.norm(p_meas - p_true, axis=1))
        peak = force * rng.uniform(1.3, 2.5, P)
        for k in range(20):
            step(u, v, force + (peak - force) * (k + 1) / 20)
        for k in range(20):
            step(u, v, peak - (peak - force) * (k + 1) / 20)
        for _ in range(20):
            r, rp = step(u, v, force)
        unload_err.append(r.force - force)
        unload_plain.append(rp.force - force)
        for _ in range(30):
            step(u, v, np.zeros(P))
    f = np.concatenate(forces)
    le = np.concatenate(load_err)
    ue = np.concatenate(unload_err)
    up = np.concatenate(unload_plain)
    pe = np.concatenate(pos_err)
    tol = np.maximum(0.05 * f, 0.2)
    rmse_mm = 1e3 * np.sqrt(np.mean(pe**2))

    def rel(e: np.ndarray) -> str:
        return (
            f"mean {np.mean(e / f) * 100:+.2f} %, "
            f"RMS {np.sqrt(np.mean((e / f) ** 2)) * 100:.2f} %, "
            f"max |e|/tol {np.max(np.abs(e) / tol):.2f}"
        )

    print(
        f"\n{f.size} touches 1–50 N on {CUFF.name}: position RMSE {rmse_mm:.3f} mm"
        f"\n  loading:   {rel(le)}, max |e| {np.abs(le).max():.3f} N"
        f"\n  unloading, compensated:   {rel(ue)}"
        f"\n  unloading, uncompensated: {rel(up)}"
    )
    assert missed == 0
    assert rmse_mm <= 2.0
    assert np.all(np.abs(le) <= tol)
    # the foam reads ~10 % high on unloading; the compensation takes most of it out
    assert np.mean(up / f) > 0.05
    assert abs(np.mean(ue / f)) < 0.02


def test_touches_are_detected_from_half_a_newton() -> None:
    skin, cal = board(seed=4)
    dec = started(skin, cal)
    rng = np.random.default_rng(8)
    delays = []
    for _ in range(40):  # 640 touches of 0.5 N anywhere on the pads
        u, v = rng.uniform(0, 1, P), rng.uniform(0, 1, P)
        first = np.full(P, -1)
        for k in range(40):
            r = dec.update_arrays(skin.step(u, v, 0.5))
            first = np.where((first < 0) & r.touched, k, first)
        delays.append(first)
        for _ in range(40):
            r = dec.update_arrays(skin.step(u, v, 0.0))
        assert not r.touched.any()
    d = np.concatenate(delays)
    print(
        f"\n{d.size} touches at 0.5 N: detected {np.mean(d >= 0) * 100:.1f} %, "
        f"delay median {np.median(d) + 1:.0f} frames, max {d.max() + 1} frames"
    )
    assert np.all(d >= 0)
    assert d.max() < 20


def test_no_false_touch_in_sixty_seconds_untouched() -> None:
    skin, cal = board(seed=6)
    dec = started(skin, cal)
    t0 = time.perf_counter()
    touched = 0
    faults = 0
    base0 = dec.baseline.copy()
    half = np.full((50, P), 0.5)
    for _ in range(60_000 // 50):  # 60 s at 1 kHz, drift and noise on
        r = dec.update_batch(skin.step_many(half, half, np.zeros((50, P))))  # 50 × step
        touched += int(r.touched.sum())
        faults += int((r.fault != 0).sum())
    cal_maps = cal.stacked()
    # the force the drift would have read as, had the baseline not followed it
    tracked = eval_piecewise_linear(np.abs(dec.baseline - base0), cal_maps.f_x, cal_maps.f_y).max()
    print(
        f"\n60 s untouched × {P} pads: {touched} touched pad-frames, {faults} faulty pad-frames, "
        f"baseline followed drift worth {tracked:.3f} N ({time.perf_counter() - t0:.1f} s)"
    )
    assert touched == 0
    assert faults == 0
    assert tracked > 0.005  # the drift compensation did follow the drift


@pytest.mark.parametrize("freeze", [True, False])
def test_sustained_touch_survives_thirty_seconds(freeze: bool) -> None:
    """The iCub failure: a drift compensation that also adapts while touched erases a
    sustained touch. Frozen while touched, the touch is still there after 30 s."""
    rate = 250.0
    skin, cal = board(seed=7, rate_hz=rate)
    dec = started(skin, cal, TouchConfig(freeze_baseline_when_touched=freeze))
    force = 2.0
    for _ in range(int(30 * rate) // 25):
        batch = dec.update_batch(
            skin.step_many(np.full((25, P), 0.4), np.full((25, P), 0.6), np.full((25, P), force)),
            dt=1 / rate,
        )
    r = batch.row(-1)
    print(
        f"\nfreeze={freeze}: after 30 s at {force} N: touched {int(r.touched.sum())}/{P} pads, "
        f"force {np.median(r.force):.2f} N (creep +{skin.foam.creep * np.log10(31) * 100:.1f} %)"
    )
    if freeze:
        assert r.touched.all()
        np.testing.assert_allclose(r.force, force, rtol=0.10)
    else:
        assert not r.touched.any()


FAULTS = [
    ("open:x", False, "open electrode (x layer)"),
    ("open:y", False, "open electrode (y layer)"),
    ("short:x", False, "shorted electrodes (x layer)"),
    ("short:y", True, "shorted electrodes (y layer)"),
    *((f"saturated:{c}", c == "z2", f"saturated channel {c}") for c in CHANNELS),
    *((f"stuck:{c}", c in ("z1", "z2"), f"stuck channel {c}") for c in CHANNELS),
]


@pytest.mark.parametrize(("fault", "touched", "reason"), FAULTS)
def test_each_injected_fault_is_named_within_ten_frames(
    fault: str, touched: bool, reason: str
) -> None:
    skin, cal = cal_board()
    skin.clear_faults(3)
    dec = started(skin, cal)
    force = np.zeros(P)
    if touched:
        force[3] = 5.0
    for _ in range(30):
        r = dec.update_arrays(skin.step(0.3, 0.7, force))
    assert r.fault[3] == 0
    skin.inject_fault(3, PadFault.parse(fault))
    named_at = None
    for k in range(10):
        r = dec.update_arrays(skin.step(0.3, 0.7, force))
        if r.fault[3]:
            named_at = k + 1
            break
    assert named_at is not None, f"{fault} not detected in 10 frames"
    assert FAULT_REASONS[r.fault[3]] == reason
    assert not r.touched[3]
    assert np.all(r.fault[np.arange(P) != 3] == 0)
    skin.clear_faults(3)
    for _ in range(200):
        r = dec.update_arrays(skin.step(0.3, 0.7, force))
    assert r.fault[3] == 0  # the fault clears once the pad is healthy again


@functools.cache
def cal_board() -> tuple[SimulatedSkin, SkinCalibration]:
    """:func:`board` of seed 9, made once on first use (not at import: tests/conftest.py)."""
    return board(seed=9)


def test_not_ready_until_the_baseline_is_measured() -> None:
    skin, cal = board(seed=10)
    dec = TouchDecoder(cal, TouchConfig(baseline_frames=50))
    for _ in range(49):
        r = dec.update_arrays(skin.step(0.5, 0.5, 20.0))
        assert not r.ready and not r.touched.any()
    frame = Frame(0, 0, 0, skin.step(0.5, 0.5, 0.0), np.zeros(P, np.uint8))
    readings = dec.update(frame)
    assert [r.pad for r in readings] == list(range(P))
    assert dec.ready


def test_config_and_shape_errors_are_named() -> None:
    with pytest.raises(SkinError, match="release_n < press_n"):
        TouchConfig(press_n=0.2, release_n=0.3)
    dec = TouchDecoder(SkinCalibration.nominal(2))
    with pytest.raises(SkinError, match=r"expected shape \(2, 6\)"):
        dec.update_arrays(np.zeros((3, 6)))


def test_batches_decode_like_single_frames() -> None:
    skin = SimulatedSkin(P, seed=2)
    script = demo_script(P, 0.3, 0.6)
    chans = []
    for k in range(3000):
        if k == 2000:
            skin.inject_fault(5, PadFault.parse("stuck:x"))
        chans.append(skin.step(*script(k * 1e-3)))
    ch = np.array(chans)
    cal = SkinCalibration.nominal(P)
    single = TouchDecoder(cal)
    rows = [single.update_arrays(c) for c in ch]
    batched = TouchDecoder(cal)
    parts = [batched.update_batch(ch[i : i + 37]) for i in range(0, len(ch), 37)]
    touched = np.concatenate([b.touched for b in parts])
    assert touched.sum() > 1000
    np.testing.assert_array_equal(touched, [r.touched for r in rows])
    np.testing.assert_array_equal(np.concatenate([b.fault for b in parts]), [r.fault for r in rows])
    # the force differs only by the baseline drift inside a batch
    np.testing.assert_allclose(
        np.concatenate([b.force for b in parts]), [r.force for r in rows], atol=1e-3
    )
    np.testing.assert_allclose(
        np.concatenate([b.u for b in parts]), [r.u for r in rows], atol=1e-12
    )


def test_update_frames_splits_long_backlogs() -> None:
    skin = SimulatedSkin(P, seed=3)
    cal = SkinCalibration.nominal(P)
    frames = [
        Frame(k, 1000 * k, 0, skin.step(0.5, 0.5, 8.0 if k > 600 else 0.0), np.zeros(P, np.uint8))
        for k in range(800)
    ]
    a, b = TouchDecoder(cal), TouchDecoder(cal)
    whole = a.update_frames(frames)
    rows = [b.update_frame(f) for f in frames]
    assert whole.touched.shape == (800, P)
    np.testing.assert_array_equal(whole.touched, [r.touched for r in rows])
    assert whole.touched[-1].all() and not whole.ready[0] and whole.ready[-1]


@given(st.lists(st.integers(0, len(FAULT_REASONS) - 1), min_size=1, max_size=64))
def test_fault_texts_name_every_faulty_pad_in_order(codes: list[int]) -> None:
    fault = np.array(codes, dtype=np.int64)
    z = np.zeros(len(codes))
    row = PadArrays(z > 0, z, z, z, fault, True)
    want = tuple(f"pad {k}: {FAULT_REASONS[c]}" for k, c in enumerate(codes) if c)
    assert row.fault_texts() == want
