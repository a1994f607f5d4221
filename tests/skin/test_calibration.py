"""Piecewise-linear maps, the calibration fit, the calibration file and the samples CSV."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from safetouch.errors import CalibrationError
from safetouch.skin.calibration import (
    PiecewiseLinear,
    SkinCalibration,
    eval_piecewise_linear,
    fit_calibration,
    fit_piecewise_linear,
    read_samples_csv,
    simulate_reference_samples,
    write_samples_csv,
)
from safetouch.skin.simulated_skin import SimulatedSkin

increasing = arrays(np.float64, st.integers(2, 12), elements=st.floats(-100, 100), unique=True).map(
    np.sort
)


@given(xs=increasing, seed=st.integers(0, 1000))
def test_map_interpolates_inside_and_extrapolates_linearly(xs: np.ndarray, seed: int) -> None:
    if np.any(np.diff(xs) < 1e-6):
        return
    ys = np.random.default_rng(seed).normal(size=xs.shape)
    m = PiecewiseLinear(xs, ys)
    q = np.linspace(xs[0], xs[-1], 37)
    np.testing.assert_allclose(m(q), np.interp(q, xs, ys), atol=1e-9)
    np.testing.assert_allclose(m(xs), ys, atol=1e-9)
    slope = (ys[-1] - ys[-2]) / (xs[-1] - xs[-2])
    assert m(xs[-1] + 3.0) == pytest.approx(ys[-1] + 3.0 * slope)
    padded = m.padded(xs.shape[0] + 3)
    np.testing.assert_allclose(padded(q), m(q), atol=1e-9)


@given(a=st.floats(-5, 5), b=st.floats(-5, 5), seed=st.integers(0, 1000))
def test_fit_recovers_a_linear_map_exactly(a: float, b: float, seed: int) -> None:
    x = np.random.default_rng(seed).uniform(0, 10, 200)
    m = fit_piecewise_linear(x, a * x + b, np.linspace(0, 10, 6))
    np.testing.assert_allclose(m.y, a * m.x + b, atol=1e-8)


def test_fit_recovers_knot_values_of_a_piecewise_map() -> None:
    truth = PiecewiseLinear(np.array([0.0, 1.0, 3.0, 4.0]), np.array([0.0, 2.0, 2.5, 6.0]))
    x = np.random.default_rng(0).uniform(0, 4, 500)
    m = fit_piecewise_linear(x, truth(x), truth.x)
    np.testing.assert_allclose(m.y, truth.y, atol=1e-9)


def test_stacked_evaluation_matches_per_row() -> None:
    rng = np.random.default_rng(3)
    maps = [
        PiecewiseLinear(np.sort(rng.uniform(0, 1, 5)) + np.arange(5), rng.normal(size=5))
        for _ in range(7)
    ]
    kx = np.stack([m.x for m in maps])
    ky = np.stack([m.y for m in maps])
    q = rng.uniform(-1, 6, 7)
    np.testing.assert_allclose(
        eval_piecewise_linear(q, kx, ky), [m(qq) for m, qq in zip(maps, q, strict=True)]
    )


def test_fit_errors_are_named() -> None:
    with pytest.raises(CalibrationError, match="too few"):
        fit_piecewise_linear(np.array([0.1, 0.2]), np.array([1.0, 2.0]), np.array([0.0, 1.0, 2.0]))
    with pytest.raises(CalibrationError, match="increase strictly"):
        PiecewiseLinear(np.array([0.0, 0.0]), np.array([1.0, 2.0]))
    with pytest.raises(CalibrationError, match="NaN"):
        fit_piecewise_linear(np.array([np.nan, 1.0]), np.array([1.0, 2.0]), np.array([0.0, 1.0]))


@pytest.fixture(scope="module")
def samples():  # type: ignore[no-untyped-def]
    return simulate_reference_samples(SimulatedSkin(3, seed=11), positions=5, repeats=2)


def test_fit_finds_each_pads_own_force_curve(samples) -> None:  # type: ignore[no-untyped-def]
    cal = fit_calibration(samples)
    assert cal.pad_count == 3
    # the simulated parts differ; so do the fitted maps (same g → different force)
    g = np.array([1e-4])
    forces = [float(p.force_map(g)[0]) for p in cal.pads]
    assert max(forces) - min(forces) > 0.01 * max(forces)
    assert cal.hysteresis == pytest.approx(0.10, abs=0.02)


def test_fit_needs_untouched_rows(samples) -> None:  # type: ignore[no-untyped-def]
    from dataclasses import replace

    touched = samples.force_n > 0
    bad = replace(
        samples,
        pad=samples.pad[touched],
        u=samples.u[touched],
        v=samples.v[touched],
        force_n=samples.force_n[touched],
        unloading=samples.unloading[touched],
        channels=samples.channels[touched],
    )
    with pytest.raises(CalibrationError, match="pad 0 has no untouched"):
        fit_calibration(bad)


def test_calibration_file_round_trip(samples, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    cal = fit_calibration(samples)
    path = tmp_path / "cal.json"
    cal.save(path)
    back = SkinCalibration.load(path)
    assert back.pad_count == cal.pad_count
    assert back.hysteresis == cal.hysteresis
    for a, b in zip(cal.pads, back.pads, strict=True):
        np.testing.assert_array_equal(a.force_map.y, b.force_map.y)
        np.testing.assert_array_equal(a.u_map.x, b.u_map.x)
        assert a.ix_nominal == b.ix_nominal


def test_calibration_file_errors_name_the_field(samples, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    data = fit_calibration(samples).to_dict()
    path = tmp_path / "bad.json"
    data["pads"][1]["force_map"]["x"] = [0.0, 0.0]  # type: ignore[index]
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=r"bad.json: pads\[1\].force_map"):
        SkinCalibration.load(path)
    path.write_text("{}")
    with pytest.raises(CalibrationError, match="not a safetouch-skin-calibration"):
        SkinCalibration.load(path)
    with pytest.raises(CalibrationError, match="cannot read"):
        SkinCalibration.load(tmp_path / "missing.json")


def test_samples_csv_round_trip(samples, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "s.csv"
    write_samples_csv(samples, path)
    back = read_samples_csv(path)
    np.testing.assert_array_equal(back.pad, samples.pad)
    np.testing.assert_array_equal(back.channels, samples.channels)
    np.testing.assert_array_equal(back.unloading, samples.unloading)
    np.testing.assert_array_equal(np.isnan(back.u), np.isnan(samples.u))
    text = path.read_text().splitlines()
    text[3] = text[3].replace("loading", "sideways", 1)
    path.write_text("\n".join(text))
    with pytest.raises(CalibrationError, match=r"s.csv:4"):
        read_samples_csv(path)


json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=20,
)


@given(
    st.dictionaries(
        st.sampled_from(["format", "version", "electrical", "hysteresis", "pads", "x"]), json_values
    )
)
def test_calibration_parser_only_raises_calibration_errors(data: dict) -> None:  # type: ignore[type-arg]
    try:
        SkinCalibration.from_dict(data, source="fuzz.json")
    except CalibrationError as e:
        assert str(e).startswith("fuzz.json")


@given(st.integers(0, 2), st.sampled_from(["pads", "electrical", "hysteresis"]), json_values)
def test_calibration_parser_names_a_corrupted_field(pad: int, key: str, value: object) -> None:
    data = good().to_dict()
    if key == "pads":
        data["pads"][pad]["force_map"] = value  # type: ignore[index]
    else:
        data[key] = value
    try:
        SkinCalibration.from_dict(data, source="c.json")
    except CalibrationError as e:
        assert str(e).startswith("c.json: ")
        assert key in str(e) or "pads" in str(e)


@given(st.text(max_size=300))
def test_samples_csv_parser_only_raises_calibration_errors(text: str) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.csv"
        path.write_text("pad,u,v,force_n,branch,x,y,z1,z2,ix,iy\n" + text)
        try:
            read_samples_csv(path)
        except CalibrationError:
            pass


@functools.cache
def good() -> SkinCalibration:
    """A fitted 3-pad calibration, made on first use: at import its pad model would load
    (cold: compile) in every test worker during collection (tests/conftest.py)."""
    return fit_calibration(
        simulate_reference_samples(SimulatedSkin(3, seed=12), positions=4, repeats=1)
    )


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("hysteresis", float("nan"), "hysteresis"),
        ("hysteresis", 1.5, "hysteresis"),
        ("electrical", {"r_x": "1k"}, "electrical"),
        ("electrical", {"r_in": -5.0}, "electrical"),
    ],
)
def test_calibration_file_values_are_validated(key: str, value: object, message: str) -> None:
    data = good().to_dict()
    data[key] = value
    with pytest.raises(CalibrationError, match=rf"c.json: {message}"):
        SkinCalibration.from_dict(data, source="c.json")
