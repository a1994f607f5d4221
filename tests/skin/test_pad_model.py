"""Pad physics: the resistive divider, the Z1/Z2 scheme, foam curve, hysteresis, creep,
quantisation and injected faults."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from safetouch.errors import SkinError
from safetouch.skin.calibration import raw_features
from safetouch.skin.pad_model import (
    ADC_MAX,
    CHANNELS,
    ElectricalParameters,
    FoamParameters,
    PadFault,
    Touch,
    contact_resistance,
    force_for_resistance,
    ideal_channels,
)
from safetouch.skin.simulated_skin import SimulatedSkin

EL = ElectricalParameters()
FOAM = FoamParameters()


def _ideal(u: float, v: float, r_t: float) -> np.ndarray:
    return ideal_channels(
        np.array([u]),
        np.array([v]),
        np.array([1.0 / r_t]),
        r_x=EL.r_x,
        r_y=EL.r_y,
        r_lead=EL.r_lead,
        r_in=EL.r_in,
        r_shunt=EL.r_shunt,
    )[0]


@given(u=st.floats(0, 1), v=st.floats(0, 1), r_t=st.floats(200.0, 5e4))
def test_z1_z2_give_the_contact_resistance(u: float, v: float, r_t: float) -> None:
    ch = _ideal(u, v, r_t)
    # TSC2046: R_touch = R_xplate·(X/4096)·(Z2/Z1 − 1), with the lead-inclusive plate
    r_xb = EL.r_lead + EL.r_x * u
    assert r_xb * (ch[3] / ch[2] - 1.0) == pytest.approx(r_t, rel=1e-9)
    # and the features invert the whole read-out (loading-corrected x, y) over the
    # touch range (r_t ≤ 50 kΩ is F ≳ 0.4 N); two fixed-point passes of the ADC-load
    # correction are exact to 1e-3 there, worst in the corner u = 0, v = 1
    g = raw_features(ch[None, :], EL).g[0]
    assert g == pytest.approx(1.0 / r_t, rel=1e-3)


@given(u=st.floats(0, 1), v=st.floats(0, 1))
def test_position_is_the_divider_ratio(u: float, v: float) -> None:
    ch = _ideal(u, v, 1000.0)
    rl, rx, ry = EL.r_lead, EL.r_x, EL.r_y
    # the ADC load lowers the reading by (r_t + plate)/R_in at most
    assert ch[0] / 4096 == pytest.approx((rl + rx * u) / (2 * rl + rx), rel=1e-3)
    assert ch[1] / 4096 == pytest.approx((rl + ry * v) / (2 * rl + ry), rel=1e-3)
    f = raw_features(ch[None, :], EL)
    assert f.xi[0] == pytest.approx((rl + rx * u) / (2 * rl + rx), rel=1e-4)


def test_adc_load_lowers_position_reading_more_at_light_force() -> None:
    light = _ideal(0.8, 0.5, 40_000.0)[0]
    firm = _ideal(0.8, 0.5, 800.0)[0]
    assert light < firm
    assert (firm - light) / firm == pytest.approx(39_200.0 / EL.r_in, rel=0.05)


@given(f=st.floats(0.01, 500.0))
def test_foam_curve_is_monotone_and_invertible(f: float) -> None:
    r = contact_resistance(f, FOAM)
    assert contact_resistance(f * 1.01, FOAM) < r
    assert force_for_resistance(r, FOAM) == pytest.approx(f, rel=1e-9)


def test_no_force_is_no_contact() -> None:
    assert np.isinf(contact_resistance(0.0, FOAM))
    assert force_for_resistance(np.inf, FOAM) == 0.0


def _quiet(p: int = 1) -> SimulatedSkin:
    return SimulatedSkin(p, noise=False)


def test_output_is_12_bit_and_shaped() -> None:
    skin = SimulatedSkin(5, seed=3)
    for f in (0.0, 0.5, 200.0):
        out = skin.step(0.5, 0.5, f)
        assert out.shape == (5, len(CHANNELS)) and out.dtype == np.uint16
        assert out.max() <= ADC_MAX


def test_hysteresis_reads_higher_on_unloading() -> None:
    skin = _quiet()
    for f in np.linspace(0, 10, 50):
        skin.effective_force(np.array([f]))
    assert skin.effective_force(np.array([10.0]))[0] == pytest.approx(10.0)
    for f in np.linspace(10, 20, 20):
        skin.effective_force(np.array([f]))
    down = [skin.effective_force(np.array([f]))[0] for f in np.linspace(20, 10, 40)]
    assert down[-1] == pytest.approx(10.0 * (1 + FOAM.hysteresis))
    assert down[0] == pytest.approx(20.0)  # the turning point stays on the curve


def test_creep_under_static_load() -> None:
    skin = SimulatedSkin(1, rate_hz=100.0, seed=0)
    f0 = skin.effective_force(np.array([5.0]))[0]
    for _ in range(999):
        f = skin.effective_force(np.array([5.0]))[0]
    assert f / f0 == pytest.approx(1 + FOAM.creep * np.log10(1 + 10.0), rel=1e-3)


def test_quantisation_and_noise() -> None:
    skin = SimulatedSkin(1, seed=1)
    samples = np.array([skin.step(0.5, 0.5, 5.0)[0, 0] for _ in range(2000)], dtype=float)
    assert np.all(samples == np.rint(samples))
    assert samples.std() == pytest.approx(FOAM.noise_lsb, rel=0.2)


def test_bad_input_is_named() -> None:
    with pytest.raises(SkinError, match=r"Touch.u = 1.5"):
        Touch(1.5, 0.5, 1.0)
    with pytest.raises(SkinError, match="force"):
        Touch(0.5, 0.5, -1.0)
    with pytest.raises(SkinError, match="pad 7"):
        SimulatedSkin(2).inject_fault(7, PadFault("open", layer="x"))
    with pytest.raises(SkinError, match="fault kind"):
        PadFault("melted")
    with pytest.raises(SkinError, match="layer"):
        PadFault.parse("open:z")
    with pytest.raises(SkinError, match="channel"):
        PadFault.parse("stuck:q")
    with pytest.raises(SkinError, match="NaN"):
        SimulatedSkin(1).step(0.5, 0.5, np.nan)


@pytest.mark.parametrize(
    ("fault", "check"),
    [
        ("open:x", lambda c: c[0] == 0 and c[2] == 0 and c[4] == 0),
        ("open:y", lambda c: c[1] == 0 and c[3] == 0 and c[5] == 0),
        ("short:x", lambda c: abs(int(c[0]) - 2048) < 2 and c[4] > 1000),
        ("short:y", lambda c: abs(int(c[1]) - 2048) < 2 and c[5] > 1000),
        ("saturated:z1", lambda c: c[2] == ADC_MAX),
    ],
)
def test_faults_change_the_channels(fault: str, check) -> None:  # type: ignore[no-untyped-def]
    skin = _quiet()
    healthy = skin.step(0.3, 0.6, 5.0)[0]
    assert not check(healthy)
    skin.inject_fault(0, PadFault.parse(fault))
    assert check(skin.step(0.3, 0.6, 5.0)[0])
    skin.clear_faults(0)
    assert not check(skin.step(0.3, 0.6, 5.0)[0])


def test_stuck_channel_freezes_at_its_last_value() -> None:
    skin = SimulatedSkin(1, seed=2)
    last = skin.step(0.4, 0.4, 3.0)[0]
    skin.inject_fault(0, PadFault.parse("stuck:x"))
    vals = {int(skin.step(u, 0.4, 3.0)[0, 0]) for u in np.linspace(0, 1, 20)}
    assert vals == {int(last[0])}


@given(st.text(max_size=20))
def test_fault_parser_only_raises_skin_errors(text: str) -> None:
    try:
        fault = PadFault.parse(text)
    except SkinError:
        return
    assert fault.kind in ("open", "short", "stuck", "saturated")
    assert f"{fault.kind}:{fault.layer or fault.channel}" == text


def test_step_touches_matches_array_step() -> None:
    a, b = SimulatedSkin(3, seed=4), SimulatedSkin(3, seed=4)
    touches = [Touch(0.2, 0.3, 4.0), None, Touch(0.9, 0.1, 0.5)]
    got = a.step_touches(touches)
    want = b.step(np.array([0.2, 0.5, 0.9]), np.array([0.3, 0.5, 0.1]), np.array([4.0, 0.0, 0.5]))
    np.testing.assert_array_equal(got, want)
    assert got[1, 2] < 10 and got[0, 2] > 100  # z1: untouched vs pressed
    with pytest.raises(SkinError, match="2 touches for 3 pads"):
        a.step_touches(touches[:2])


# -- the compiled step against the numpy model it replaced (tests/skin/reference_pad_model.py)
def _scripted_run(skin, p: int, steps: int, seed: int, faults: bool):  # type: ignore[no-untyped-def]
    """Counts of ``steps`` samples under a random touch script (with faults)."""
    rng = np.random.default_rng(seed)
    out = []
    u = rng.uniform(-0.2, 1.2, p)
    v = rng.uniform(-0.2, 1.2, p)
    force = np.zeros(p)
    for k in range(steps):
        if k % 37 == 0:  # new touches, releases, ramps, huge forces, scalars
            u = rng.uniform(-0.2, 1.2, p)
            v = rng.uniform(-0.2, 1.2, p)
            force = np.where(rng.random(p) < 0.5, rng.choice([0.0, 0.3, 2.0, 60.0, 1e4], p), 0.0)
        f = force * (1.0 + 0.5 * np.sin(k / 7.0)) if k % 3 else -force
        if k % 101 == 50:
            out.append(skin.step(0.25, 0.75, 3.0))  # scalars broadcast
            continue
        if faults and k % 53 == 17:
            pad = int(rng.integers(0, p))
            skin.inject_fault(pad, PadFault.parse(str(rng.choice(FAULT_TEXTS))))
        if faults and k % 89 == 40:
            skin.clear_faults(int(rng.integers(0, p)))
        out.append(skin.step(u, v, f))
    return np.array(out)


FAULT_TEXTS = [
    "open:x",
    "open:y",
    "short:x",
    "short:y",
    *(f"stuck:{c}" for c in CHANNELS),
    *(f"saturated:{c}" for c in CHANNELS),
]


@pytest.mark.parametrize(("pads", "noise"), [(1, False), (7, False), (32, False), (32, True)])
def test_compiled_step_equals_the_numpy_model(pads: int, noise: bool) -> None:
    """Noise off, the counts are the numpy model's exactly; noise on (same seed) too: the
    block-drawn Gaussian stream is the per-sample stream."""
    from reference_pad_model import ReferenceSkin

    for seed in (0, 1):
        new = SimulatedSkin(pads, seed=seed, noise=noise)
        old = ReferenceSkin(pads, seed=seed, noise=noise)
        steps = 1500 if noise else 600
        got = _scripted_run(new, pads, steps, seed + 10, faults=True)
        want = _scripted_run(old, pads, steps, seed + 10, faults=True)
        assert got.dtype == want.dtype == np.uint16
        np.testing.assert_array_equal(got, want)
        assert new.t == old.t
        np.testing.assert_array_equal(new._s.f_hyst, old._s.f_hyst)
        np.testing.assert_array_equal(new._s.t_load, old._s.t_load)


def test_noise_blocks_refill_deterministically_per_seed() -> None:
    """Across several noise blocks the stream is the per-sample stream of the seed."""
    from reference_pad_model import ReferenceSkin

    new, old = SimulatedSkin(16, seed=5), ReferenceSkin(16, seed=5)
    rows = new._noise.rows
    got = np.array([new.step(0.5, 0.5, 1.0) for _ in range(2 * rows + 3)])
    want = np.array([old.step(0.5, 0.5, 1.0) for _ in range(2 * rows + 3)])
    np.testing.assert_array_equal(got, want)
    again = SimulatedSkin(16, seed=5)
    np.testing.assert_array_equal(got, [again.step(0.5, 0.5, 1.0) for _ in range(2 * rows + 3)])
    assert not np.array_equal(got, [SimulatedSkin(16, seed=6).step(0.5, 0.5, 1.0)] * len(got))


def test_nan_force_changes_nothing_and_nan_position_warns_like_numpy() -> None:
    skin = SimulatedSkin(2, seed=1)
    skin.step(0.5, 0.5, 1.0)
    t, fh = skin.t, skin._s.f_hyst.copy()
    with pytest.raises(SkinError, match="NaN or inf"):
        skin.step(0.5, 0.5, np.array([1.0, np.inf]))
    assert skin.t == t
    np.testing.assert_array_equal(skin._s.f_hyst, fh)
    with pytest.warns(RuntimeWarning, match="invalid value encountered in cast"):
        out = skin.step(np.array([np.nan, 0.5]), 0.5, 1.0)
    assert out[0, 0] == 0  # what numpy's cast gave
    with pytest.raises(ValueError, match="broadcast"):
        skin.step(np.zeros(3), 0.5, 1.0)


def test_step_many_is_k_steps() -> None:
    """k samples in one call: the counts, clock, state and noise stream of k step calls,
    across noise-block boundaries, with touches, a fault and without noise."""
    rng = np.random.default_rng(3)
    for noise in (True, False):
        many, one = SimulatedSkin(8, seed=4, noise=noise), SimulatedSkin(8, seed=4, noise=noise)
        k = many._noise.rows + 5
        u, v = rng.uniform(0, 1, (k, 8)), rng.uniform(0, 1, (k, 8))
        force = np.where(rng.uniform(0, 1, (k, 8)) < 0.3, rng.uniform(0, 9, (k, 8)), 0.0)
        want = [one.step(u[j], v[j], force[j]) for j in range(3)]
        got = [many.step_many(u[:3], v[:3], force[:3])]
        for skin in (many, one):
            skin.inject_fault(2, PadFault.parse("stuck:z1"))
        want += [one.step(u[j], v[j], force[j]) for j in range(3, k)]
        got.append(many.step_many(u[3:], v[3:], force[3:]))
        np.testing.assert_array_equal(np.concatenate(got), want)
        assert many.t == one.t
        np.testing.assert_array_equal(many._s.f_hyst, one._s.f_hyst)
        np.testing.assert_array_equal(many._s.t_load, one._s.t_load)
    skin = SimulatedSkin(2, seed=1)
    bad = np.ones((3, 2))
    bad[1, 1] = np.nan
    with pytest.raises(SkinError, match="NaN or inf"):
        skin.step_many(bad, bad * 0.5, bad)
    assert skin.t == skin.dt  # the sample before the bad one was taken
    with pytest.raises(SkinError, match="shape"):
        skin.step_many(np.zeros(2), np.zeros(2), np.zeros(2))
