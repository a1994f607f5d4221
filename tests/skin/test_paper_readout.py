"""The paper's read-out (§2.1): the compiled sweep against its numpy oracle, the physics it
claims (the null reads the unloaded divider, the slope the contact resistance), decoding
through the unchanged host side, faults, and choosing the read-out."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import reference_paper_readout as ref
from hypothesis import given, settings
from hypothesis import strategies as st

from safetouch.errors import SkinError
from safetouch.skin.calibration import SkinCalibration, raw_features
from safetouch.skin.pad_model import PadFault, contact_resistance
from safetouch.skin.paper_readout import (
    DEFAULT_READOUT,
    PaperSkin,
    SweepParameters,
    calibration_electrical,
    make_skin,
    nominal_calibration,
    report_channels,
)
from safetouch.skin.readings import FAULT_REASONS
from safetouch.skin.serial_link import BoardSpec
from safetouch.skin.simulated_skin import SimulatedSkin
from safetouch.skin.touch import TouchConfig, TouchDecoder

P = 4
U = np.array([0.1, 0.35, 0.6, 0.95])
V = np.array([0.8, 0.5, 0.05, 0.3])
F = np.array([0.4, 2.0, 12.0, 55.0])


@functools.cache
def _calibration(pads: int, readout: str) -> SkinCalibration:
    return nominal_calibration(pads, readout)


def _g(skin: PaperSkin, force: np.ndarray) -> np.ndarray:
    """Contact conductance of each pad (its own r_c) under a static force, mean leakage."""
    fo = skin.foam
    return 1.0 / (fo.r_series + skin.r_c * force ** (-fo.beta)) + fo.g_leak


def test_compiled_sweep_equals_the_numpy_oracle_noise_off_and_on() -> None:
    quiet = PaperSkin(P, seed=5, noise=False)
    got = quiet.step(U, V, F)
    reads, want = ref.sample(quiet, U, V, _g(quiet, F), None, 0.0)
    np.testing.assert_allclose(quiet.last_reads, reads, atol=1.0)
    assert np.mean(quiet.last_reads == reads) > 0.97
    np.testing.assert_allclose(got, want, atol=1.0)

    noisy = PaperSkin(P, seed=5, foam=quiet.foam)
    for _ in range(3):  # the same noise block rows, the creep held off by a fresh load
        noisy.step(U, V, 0.0)
    noise = noisy._paper_noise.block[noisy._paper_noise.row]
    t = noisy.t
    zero = noisy.zero.copy()
    assert np.all(zero != 0)  # the auto-zero has followed the idle offsets
    got = noisy.step(U, V, F)
    # the first loaded sample: creep log10(1 + dt/τ) is tiny but present
    f_eff = F * (1 + noisy.foam.creep * np.log10(1 + noisy.dt / noisy.foam.creep_tau))
    leak = noisy.foam.g_leak * (
        1
        + noisy.foam.leak_drift
        * np.sin(2 * np.pi * t / noisy.foam.drift_period + noisy._pad.leak_phase)
    )
    g = 1.0 / (noisy.foam.r_series + noisy.r_c * f_eff ** (-noisy.foam.beta)) + leak
    reads, _ = ref.sample(noisy, U, V, g, noise, t, zero)
    np.testing.assert_allclose(noisy.last_reads, reads, atol=1.0)
    assert np.mean(noisy.last_reads == reads) > 0.97
    el, sw = noisy.electrical, noisy.sweep
    want = ref.report(
        noisy.last_reads, sw.level_counts(), sw.r_sense, el.r_shunt, el.r_x, el.r_y, el.r_lead, zero
    )
    np.testing.assert_allclose(got, np.clip(np.rint(want), 0, 4095), atol=1.0)
    np.testing.assert_array_equal(noisy.zero, zero)  # frozen while touched


def test_auto_zero_follows_the_idle_offsets_and_removes_them() -> None:
    """An ADC offset on the Y nodes would move the null by 2δ/(m·r_s); idle frames teach
    the offsets (as the oracle's update rule), and a light touch then reads right."""
    skin = PaperSkin(P, seed=6)
    skin._offset_phase[:] = np.pi / 2  # every conversion +3 LSB (the drift at its peak)
    skin._offset_period[:] = 1e9
    sw = skin.sweep
    el = skin.electrical
    zero = skin.zero.copy()
    for _ in range(5):
        skin.step(0.5, 0.5, 0.0)
        zero = ref.auto_zero(skin.last_reads, sw.level_counts(), sw.r_sense, zero)
        np.testing.assert_allclose(skin.zero, zero, rtol=1e-9, atol=1e-9)
    for _ in range(600):
        skin.step(0.5, 0.5, 0.0)
    np.testing.assert_allclose(skin.zero, skin.foam.offset_drift_lsb, atol=0.3)
    pad = skin._pad
    fx = U + pad.a_x * np.sin(np.pi * U)
    r_xb = pad.r_lead + pad.r_x * fx
    true_x = 4096 * r_xb / (2 * pad.r_lead + pad.r_x)
    err_with = np.zeros(P)
    err_without = np.zeros(P)
    for _ in range(40):
        skin.step(U, V, F)
        err_with += report_channels(skin.last_reads, sw, el, skin.zero)[:, 0] - true_x
        err_without += report_channels(skin.last_reads, sw, el)[:, 0] - true_x
    err_with, err_without = np.abs(err_with / 40), np.abs(err_without / 40)
    # uncorrected, 3 LSB move the null by 2δ/(m·r_s): ≈ 280 counts at 0.4 N, 75 at 2 N
    assert err_without[0] > 150 and err_without[1] > 30
    assert err_with[0] < 40 and np.all(err_with[1:] < 5)


@settings(deadline=None, max_examples=40)
@given(
    reads=st.lists(
        st.lists(st.floats(0, 4095), min_size=2 * 4 + 3, max_size=2 * 4 + 3), min_size=1, max_size=4
    )
)
def test_report_equals_the_oracle_on_any_conversions(reads: list[list[float]]) -> None:
    sweep = SweepParameters(levels=4)
    a = np.array(reads)
    skin_el = calibration_electrical("four_wire")
    got = report_channels(a, sweep, skin_el)
    want = ref.report(
        a,
        sweep.level_counts(),
        sweep.r_sense,
        skin_el.r_shunt,
        skin_el.r_x,
        skin_el.r_y,
        skin_el.r_lead,
    )
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-6)


def test_the_null_reads_the_unloaded_divider_and_the_slope_the_contact() -> None:
    """u is read at zero current: x does not move with the force beyond the ADC's
    quantisation (the 4-wire x drops by the ADC load through r_t, 16 counts at 0.3 N);
    z1/z2 give back r_t within a few per cent."""
    skin = PaperSkin(1, noise=False)
    four = SimulatedSkin(1, noise=False)
    el = skin.electrical
    r_xb = el.r_lead + el.r_x * 0.3
    want_x = 4096 * r_xb / (2 * el.r_lead + el.r_x)
    xs, xs4 = [], []
    for f in (0.3, 1.0, 5.0, 50.0):
        ch = skin.step(0.3, 0.6, f).astype(float)
        xs.append(ch[0, 0])
        xs4.append(four.step(0.3, 0.6, f)[0, 0])
        g = raw_features(ch, calibration_electrical("paper")).g[0]
        r_t = float(contact_resistance(f, skin.foam))
        assert 1 / g == pytest.approx(r_t, rel=0.03)
    err = [abs(x - want_x) for x in xs]
    assert max(err) <= 4.0 and max(err[2:]) <= 1.0
    assert want_x - xs4[0] >= 10  # the loaded 4-wire reading falls at light force


@pytest.mark.parametrize("readout", ["four_wire", "paper"])
def test_touches_decode_through_the_unchanged_host_side(readout: str) -> None:
    skin = make_skin(readout, P, seed=3)
    dec = TouchDecoder(_calibration(P, readout), config=TouchConfig(baseline_frames=100))
    for _ in range(150):
        dec.update_arrays(skin.step(0.5, 0.5, 0.0))
    u, v, f = (
        np.array([0.2, 0.4, 0.6, 0.8]),
        np.array([0.7, 0.3, 0.5, 0.9]),
        np.array([1.0, 3.0, 10.0, 30.0]),
    )
    for _ in range(100):
        r = dec.update_arrays(skin.step(u, v, f))
    assert r.touched.all() and not r.fault.any()
    np.testing.assert_allclose(r.u, u, atol=0.04)
    np.testing.assert_allclose(r.v, v, atol=0.04)
    np.testing.assert_allclose(r.force, f, rtol=0.15)


@pytest.mark.parametrize(
    ("fault", "reason"),
    [
        ("open:x", "open electrode (x layer)"),
        ("open:y", "open electrode (y layer)"),
        ("short:x", "shorted electrodes (x layer)"),
        ("short:y", "shorted electrodes (y layer)"),
    ],
)
def test_electrode_faults_are_named_by_the_decoder(fault: str, reason: str) -> None:
    skin = PaperSkin(2, seed=2)
    dec = TouchDecoder(_calibration(2, "paper"), config=TouchConfig(baseline_frames=50))
    for _ in range(60):
        dec.update_arrays(skin.step(0.5, 0.5, 0.0))
    skin.inject_fault(1, PadFault.parse(fault))
    for _ in range(10):
        r = dec.update_arrays(skin.step(0.4, 0.6, np.array([0.0, 5.0])))
    assert FAULT_REASONS[int(r.fault[1])] == reason
    assert r.fault[0] == 0 and not r.touched[1]


def test_node_voltages_are_the_oracle_circuit() -> None:
    skin = PaperSkin(2, seed=4)
    skin.inject_fault(1, PadFault("open", layer="y"))
    for pad in range(2):
        got = skin.node_voltages(pad, 0.25, 0.75, 8.0, 1000.0, 3000.0)
        g = _g(skin, np.array([8.0, 8.0]))
        want = ref.node_voltages(
            skin, np.full(2, 0.25), np.full(2, 0.75), g, 1000.0, 3000.0, 1000.0
        )
        np.testing.assert_allclose(got, [w[pad] for w in want], rtol=1e-9)


def test_choosing_the_readout() -> None:
    assert DEFAULT_READOUT == "four_wire"
    assert type(make_skin("four_wire", 1)) is SimulatedSkin
    assert isinstance(make_skin("paper", 1), PaperSkin)
    with pytest.raises(SkinError, match="readout = 'tsc'"):
        make_skin("tsc", 1)
    spec = BoardSpec.from_toml('[skin]\npad_count = 3\nreadout = "paper"\n')
    assert spec == BoardSpec(3, readout="paper")
    assert BoardSpec.from_toml("[skin]\npad_count = 2\n").readout == DEFAULT_READOUT
    with pytest.raises(SkinError, match="readout = 'x'"):
        BoardSpec.from_toml('[skin]\npad_count = 3\nreadout = "x"\n')
    with pytest.raises(SkinError, match=r"\[skin\] rate: unknown field"):
        BoardSpec.from_toml("[skin]\npad_count = 3\nrate = 5\n")
    with pytest.raises(SkinError, match="levels"):
        SweepParameters(levels=2)
