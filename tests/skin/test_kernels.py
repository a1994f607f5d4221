"""The skin's compiled kernels against their numpy oracles, and their JIT wiring.

The public numpy-facing functions (``raw_features``, ``eval_piecewise_linear``,
``ideal_channels``, ``contact_resistance``, ``SimulatedSkin.effective_force``) run the
same kernel helpers as the decoder and the pad model; the readable numpy versions they
replaced live in ``tests/skin/reference_*.py``.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import reference_pad_model as ref_pad
import reference_touch as ref_touch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from safetouch import jit
from safetouch.errors import CalibrationError, SkinError
from safetouch.skin.calibration import eval_piecewise_linear, raw_features
from safetouch.skin.pad_model import (
    ElectricalParameters,
    FoamParameters,
    contact_resistance,
    ideal_channels,
)
from safetouch.skin.simulated_skin import SimulatedSkin

EL = ElectricalParameters()
KERNEL_MODULES = (
    "safetouch.skin.pad_model_kernels",
    "safetouch.skin.protocol_kernels",
    "safetouch.skin.touch_kernels",
    "safetouch.skin.cuff_kernels",
)


counts = arrays(
    np.float64,
    st.tuples(st.integers(0, 6), st.just(6)),
    elements=st.one_of(st.floats(-10, 4200), st.sampled_from([0.0, 4095.0, 4096.0])),
)


@settings(deadline=None)
@given(ch=counts, r_in=st.sampled_from([5e6, 1e4]))
def test_raw_features_equal_the_numpy_formulation(ch: np.ndarray, r_in: float) -> None:
    el = ElectricalParameters(r_in=r_in)
    got = raw_features(ch, el)
    want = ref_touch.raw_features(ch, el)
    for name in ("xi", "eta", "g"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        assert getattr(got, name).shape == ch.shape[:-1]


def test_raw_features_keep_leading_shapes_and_check_the_channel_axis() -> None:
    ch = np.random.default_rng(0).uniform(0, 4095, (3, 4, 6))
    f = raw_features(ch.astype(np.uint16), EL)
    assert f.g.shape == (3, 4)
    np.testing.assert_array_equal(f.g, ref_touch.raw_features(ch.astype(np.uint16), EL).g)
    with pytest.raises(CalibrationError, match=r"channels: expected shape \(\.\.\., 6\)"):
        raw_features(np.zeros((2, 5)), EL)


@settings(deadline=None)
@given(
    seed=st.integers(0, 10_000),
    pads=st.integers(1, 5),
    knots=st.integers(2, 9),
    rows=st.integers(1, 4),
)
def test_piecewise_linear_equals_the_numpy_formulation(
    seed: int, pads: int, knots: int, rows: int
) -> None:
    rng = np.random.default_rng(seed)
    kx = np.cumsum(rng.uniform(0.1, 2.0, (pads, knots)), axis=1) - 3.0
    ky = rng.normal(size=(pads, knots))
    q = rng.uniform(-6.0, 25.0, (rows, pads))
    q[0, 0] = np.nan
    np.testing.assert_array_equal(
        eval_piecewise_linear(q, kx, ky), ref_touch.eval_piecewise_linear(q, kx, ky)
    )
    np.testing.assert_array_equal(
        eval_piecewise_linear(q[0], kx, ky), ref_touch.eval_piecewise_linear(q[0], kx, ky)
    )
    # 1-D knots: q of any shape
    q3 = rng.uniform(-6.0, 25.0, (2, rows, 3))
    np.testing.assert_array_equal(
        eval_piecewise_linear(q3, kx[0], ky[0]), ref_touch.eval_piecewise_linear(q3, kx[0], ky[0])
    )


def test_piecewise_linear_rejects_mismatched_knots() -> None:
    with pytest.raises(CalibrationError, match="knots_x"):
        eval_piecewise_linear(np.zeros(2), np.zeros((2, 3)), np.zeros((2, 4)))
    with pytest.raises(CalibrationError, match="for 2 maps"):
        eval_piecewise_linear(np.zeros(3), np.array([[0.0, 1.0]] * 2), np.zeros((2, 2)))


@settings(deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(1, 7),
    scalar_plates=st.booleans(),
)
def test_ideal_channels_equal_the_numpy_formulation(seed: int, n: int, scalar_plates: bool) -> None:
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    g = np.where(rng.random(n) < 0.3, 0.0, 1.0 / rng.uniform(150.0, 5e4, n))
    if scalar_plates:
        plates = {"r_x": 1000.0, "r_y": 1500.0, "r_lead": 100.0}
        a = {}
    else:
        plates = {
            "r_x": rng.uniform(900, 1100, n),
            "r_y": 1500.0,
            "r_lead": rng.uniform(90, 110, n),
        }
        a = {"a_x": rng.uniform(-0.03, 0.03, n), "a_y": 0.02}
    kw = {**plates, **a, "r_in": 5e6, "r_shunt": 100.0}
    got = ideal_channels(u, v, g, **kw)  # type: ignore[arg-type]
    want = ref_pad.ideal_channels(u, v, g, **kw)  # type: ignore[arg-type]
    assert got.shape == want.shape == (n, 6)
    # sin() of numpy's SIMD loop and of libm may differ in the last bit
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=0)


@given(f=arrays(np.float64, st.integers(0, 8), elements=st.floats(-5.0, 500.0)))
def test_contact_resistance_equals_the_numpy_formulation(f: np.ndarray) -> None:
    foam = FoamParameters()
    np.testing.assert_allclose(
        contact_resistance(f, foam), ref_pad.contact_resistance(f, foam), rtol=1e-15
    )
    assert np.isinf(contact_resistance(np.array([0.0, -1.0, np.nan]), foam)).all()
    assert contact_resistance(2.0, foam).shape == ()


@pytest.mark.parametrize("noise", [False, True])
def test_effective_force_equals_the_numpy_model(noise: bool) -> None:
    new = SimulatedSkin(3, seed=4, noise=noise)
    old = ref_pad.ReferenceSkin(3, seed=4, noise=noise)
    rng = np.random.default_rng(2)
    for k in range(300):
        f = rng.choice([0.0, 0.5, 3.0, 20.0], 3) * (1 + 0.3 * np.sin(k / 9)) - (k % 50 == 7)
        np.testing.assert_array_equal(new.effective_force(f), old.effective_force(f))
    np.testing.assert_array_equal(new._s.f_hyst, old._s.f_hyst)
    np.testing.assert_array_equal(new._s.t_load, old._s.t_load)
    # NaN propagates as numpy's maximum/clip did
    assert np.isnan(new.effective_force(np.array([np.nan, 1.0, 1.0]))[0])


def test_every_kernel_module_registers_a_warm_up_and_constructors_run_it() -> None:
    import safetouch
    from safetouch.skin import FrameDecoder, SkinCalibration, SkinLayout, TouchDecoder

    SimulatedSkin(1)
    FrameDecoder()
    TouchDecoder(SkinCalibration.nominal(1))
    SkinLayout.from_cuffs(safetouch.load_robot("cora").description.cuffs)
    for name in KERNEL_MODULES:
        assert jit.is_warm(name), name
        jit.warm_up(name)  # a second call is free


def test_importing_the_skin_does_not_import_numba() -> None:
    code = (
        "import sys, safetouch.skin, safetouch.skin.serial_link, safetouch.skin.fitting; "
        "assert 'numba' not in sys.modules, 'numba imported'; "
        "assert not any(m.endswith('_kernels') for m in sys.modules if 'skin' in m)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_skin_errors_are_safetouch_errors() -> None:
    with pytest.raises(SkinError):
        raw_features(np.zeros(3), EL)


def test_flattened_kernel_entries_list_the_namedtuple_fields_in_order() -> None:
    """The per-frame entries take the NamedTuples' fields as plain parameters (faster
    to call than NamedTuple arguments); their names must follow the fields."""
    import inspect

    from safetouch.skin import pad_model_kernels as pk
    from safetouch.skin import touch_kernels as tk
    from safetouch.skin.calibration import StackedCalibration
    from safetouch.skin.kernel_records import BoardConstants, PadConstants, SkinState
    from safetouch.skin.touch import TouchParams, TouchState

    def tail(fn: object, n: int) -> list[str]:
        return list(inspect.signature(fn.py_func).parameters)[-n:]  # type: ignore[attr-defined]

    want = [
        *("cal_" + f for f in StackedCalibration._fields),
        *("p_" + f for f in TouchParams._fields),
        *("s_" + f for f in TouchState._fields),
    ]
    assert tail(tk.decode_frames, len(want)) == want
    # the pad model's entries take each NamedTuple as a plain tuple and rebuild it
    # (``PadConstants(*pad)``), so the field order is the NamedTuple's own
    assert tail(pk.effective_force, 2) == ["board_fields", "state_fields"]
    assert tail(pk.step, 3) == ["pad_fields", "board_fields", "state_fields"]
    skin = SimulatedSkin(3, seed=2)
    packed = (PadConstants, BoardConstants, SkinState)
    for cls, tup, nt in zip(packed, skin._packed, (skin._pad, skin._board, skin._s), strict=True):
        assert len(tup) == len(cls._fields)
        assert all(a is b for a, b in zip(tup, nt, strict=True))  # the same (state) arrays


def test_decode_by_hand_checks_its_arguments_before_the_loop() -> None:
    """``touch_kernels.decode`` called by hand: arguments of other pad counts or bounds
    raise SkinError (the loop does not check indices: it would write out of bounds); the
    right ones pass."""
    from safetouch.skin import touch_kernels as tk
    from safetouch.skin.calibration import SkinCalibration
    from safetouch.skin.touch import TouchDecoder

    p, k = 4, 2
    decoder = TouchDecoder(SkinCalibration.nominal(p))
    ch = np.full((k, p, 6), 1000.0)

    def call(ch: np.ndarray, j0: int = 0, n_start: int = 500, finish: bool = False) -> None:
        outs = (np.empty((k, p), bool), *(np.empty((k, p)) for _ in range(3)))
        outs += (np.empty((k, p), np.int64), np.empty(k, bool))
        state = [np.array(a) for a in decoder._state]
        no_status = np.zeros((1, 1), np.uint8)
        head = (ch, ch.astype(np.int64), no_status, False, j0, n_start, finish, True, 0.5, 0.5)
        tk.decode(*head, *outs, *decoder._packed, *state)

    call(ch)
    with pytest.raises(SkinError, match=r"touched_out has shape \(2, 4\), expected \(2, 204\)"):
        call(np.full((k, p + 200, 6), 1000.0))  # the case that corrupted memory
    with pytest.raises(SkinError, match=r"j0 = 3, n_start = 2: expected 0 ≤ j0 ≤ n_start"):
        call(ch, j0=3, n_start=2)
    with pytest.raises(SkinError, match="n_start ≥ 1"):
        call(ch, n_start=0, finish=True)
    with pytest.raises(SkinError, match="arguments, expected"):
        tk.decode(ch)
