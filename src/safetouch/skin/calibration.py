"""Per-pad calibration: piecewise-linear maps fitted from reference loads, and its file.

A pad's calibration holds three piecewise-linear maps of the features of
:func:`raw_features` — ``ξ → u``, ``η → v`` and ``g − g₀ → F`` (conductance above the
untouched baseline → newtons) — plus the untouched drive currents (for the fault checks)
and the foam's unloading excess ``h`` (for the hysteresis compensation).

**Reference samples** are rows ``(pad, u, v, force_n, branch, x, y, z1, z2, ix, iy)``: the
raw counts (averaged over a hold) measured while a known load presses a known spot;
``force_n = 0`` rows are untouched; ``branch`` is ``loading`` or ``unloading``. They are
read from / written to CSV with that header (:func:`read_samples_csv`).

**Calibration file** (JSON, ``format = "safetouch-skin-calibration"``, ``version = 1``)::

    {"format": ..., "version": 1, "electrical": {r_x, r_y, r_lead, r_in, r_shunt},
     "hysteresis": 0.1,
     "pads": [{"pad": 0, "baseline_g": ..., "ix_nominal": ..., "iy_nominal": ...,
               "u_map": {"x": [...], "y": [...]}, "v_map": {...}, "force_map": {...}}]}
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from safetouch import jit
from safetouch.errors import CalibrationError
from safetouch.skin.kernel_records import float_fields
from safetouch.skin.pad_model import N_CHANNELS, ElectricalParameters
from safetouch.skin.simulated_skin import SimulatedSkin

FloatArray = npt.NDArray[np.float64]
FILE_FORMAT = "safetouch-skin-calibration"
FILE_VERSION = 1
_KERNELS = "safetouch.skin.touch_kernels"  # the feature and map helpers of the decoder


# -- piecewise-linear maps ---------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PiecewiseLinear:
    """A piecewise-linear map through knots, extrapolated linearly beyond the ends.

    Attributes:
        x: (K,) strictly increasing knot abscissae, K ≥ 2.
        y: (K,) values at the knots.
    """

    x: FloatArray
    y: FloatArray

    def __post_init__(self) -> None:
        x = np.asarray(self.x, dtype=np.float64)
        y = np.asarray(self.y, dtype=np.float64)
        if x.ndim != 1 or x.shape != y.shape or x.shape[0] < 2:
            raise CalibrationError(f"piecewise-linear map: need K ≥ 2 knots, got {x.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise CalibrationError("piecewise-linear map: knots contain NaN or inf")
        if np.any(np.diff(x) <= 0):
            raise CalibrationError("piecewise-linear map: knot abscissae must increase strictly")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)

    def __call__(self, q: npt.ArrayLike) -> FloatArray:
        """Evaluate at q (any shape)."""
        return eval_piecewise_linear(np.asarray(q, dtype=np.float64), self.x, self.y)

    def to_dict(self) -> dict[str, list[float]]:
        """Plain lists for the calibration file."""
        return {"x": self.x.tolist(), "y": self.y.tolist()}

    def padded(self, k: int) -> PiecewiseLinear:
        """The same function with ``k`` knots (extra knots continue the last segment)."""
        n = self.x.shape[0]
        if k <= n:
            return self
        span = self.x[-1] - self.x[0]
        slope = (self.y[-1] - self.y[-2]) / (self.x[-1] - self.x[-2])
        extra_x = self.x[-1] + span * np.arange(1, k - n + 1)
        extra_y = self.y[-1] + slope * (extra_x - self.x[-1])
        return PiecewiseLinear(np.concatenate([self.x, extra_x]), np.concatenate([self.y, extra_y]))


def eval_piecewise_linear(
    q: npt.ArrayLike, knots_x: npt.ArrayLike, knots_y: npt.ArrayLike
) -> FloatArray:
    """Evaluate piecewise-linear maps, one per row, with linear extrapolation.

    With the segment ``s`` of ``q`` (the number of inner knots ``x₁ … x_{K−2}`` that are
    ≤ q, so ``q`` below ``x₀`` uses the first segment and above ``x_{K−1}`` the last)::

        f(q) = y_s + (q − x_s)·(y_{s+1} − y_s)/(x_{s+1} − x_s)

    Compiled (:func:`safetouch.skin.touch_kernels.piecewise_linear`, the decoder's map).

    Args:
        q: (P,) or (k, P) query points (row p uses map p), or any shape when the
            knots are 1-D.
        knots_x: (K,) or (P, K) increasing knots.
        knots_y: same shape, values.

    Returns:
        Values, shaped like ``q``.

    Raises:
        CalibrationError: knots of different shapes, fewer than 2, or a ``q`` whose last
            axis does not match the P rows of 2-D knots.
    """
    qq = np.asarray(q, dtype=np.float64)
    kx = np.asarray(knots_x, dtype=np.float64)
    ky = np.asarray(knots_y, dtype=np.float64)
    if kx.shape != ky.shape or kx.ndim not in (1, 2) or kx.shape[-1] < 2:
        raise CalibrationError(
            f"piecewise-linear maps: knots_x {kx.shape} and knots_y {ky.shape} must be equal "
            "(K,) or (P, K) arrays with K ≥ 2"
        )
    rows = 1 if kx.ndim == 1 else kx.shape[0]
    if kx.ndim == 2 and (qq.ndim == 0 or qq.shape[-1] != rows):
        raise CalibrationError(f"piecewise-linear maps: q {qq.shape} for {rows} maps")
    q2 = np.ascontiguousarray(qq.reshape(-1, rows))
    out = np.empty(q2.shape)
    jit.kernels(_KERNELS).piecewise_linear(
        q2,
        np.ascontiguousarray(kx.reshape(rows, -1)),
        np.ascontiguousarray(ky.reshape(rows, -1)),
        out,
    )
    return out.reshape(qq.shape)


def fit_piecewise_linear(
    x: npt.ArrayLike, y: npt.ArrayLike, knots: npt.ArrayLike
) -> PiecewiseLinear:
    """Least-squares piecewise-linear fit with fixed knots (hat-function basis).

    Args:
        x: (N,) abscissae of the reference samples.
        y: (N,) reference values.
        knots: (K,) strictly increasing knot abscissae.

    Returns:
        The fitted map.

    Raises:
        CalibrationError: a segment without samples (the fit would be undetermined),
            or non-finite input.
    """
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    kn = np.asarray(knots, dtype=np.float64)
    if xs.shape != ys.shape or xs.ndim != 1:
        raise CalibrationError(f"fit: x and y must be equal 1-D arrays, got {xs.shape}, {ys.shape}")
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(ys))):
        raise CalibrationError("fit: reference samples contain NaN or inf")
    if kn.ndim != 1 or kn.shape[0] < 2 or np.any(np.diff(kn) <= 0):
        raise CalibrationError("fit: knots must be ≥ 2 strictly increasing values")
    k = kn.shape[0]
    seg = np.clip(np.searchsorted(kn, xs, side="right") - 1, 0, k - 2)
    t = (xs - kn[seg]) / (kn[seg + 1] - kn[seg])
    basis = np.zeros((xs.shape[0], k))
    rows = np.arange(xs.shape[0])
    basis[rows, seg] = 1.0 - t
    basis[rows, seg + 1] = t
    if np.linalg.matrix_rank(basis) < k:
        raise CalibrationError(
            f"fit: {xs.shape[0]} samples do not determine {k} knots "
            "(a segment between knots has too few reference samples)"
        )
    coef, *_ = np.linalg.lstsq(basis, ys, rcond=None)
    return PiecewiseLinear(kn, np.asarray(coef, dtype=np.float64))


# -- features ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Features:
    """Features of raw channels.

    Attributes:
        xi: (...) position ratio of the X layer, loading-corrected (≈ f_x(u), 0…1).
        eta: (...) position ratio of the Y layer, loading-corrected.
        g: (...) conductance between the layers (S).
    """

    xi: FloatArray
    eta: FloatArray
    g: FloatArray


class FeatureParams(NamedTuple):
    """The electrical values :func:`raw_features` needs, as the kernels read them (Ω)."""

    r_lead: float
    r_x: float
    r_y: float
    r_in: float


def feature_params(electrical: ElectricalParameters) -> FeatureParams:
    """The :class:`FeatureParams` of nominal electrical values."""
    return float_fields(FeatureParams, electrical)


def raw_features(channels: npt.ArrayLike, electrical: ElectricalParameters) -> Features:
    """Position ratios and contact conductance from raw counts (vectorised).

    ``r_xb = (x/4096)·(2·r_lead + r_x)``, ``r_yt = (1 − y/4096)·(2·r_lead + r_y)``,
    ``g = max(4096 − z2 + z1, 0) / (max(z2 − z1, 1)·max(r_xb + r_yt, 1))`` (= 1/r_t,
    TSC2046 Z1/Z2 scheme); the position ratios are corrected for the ADC load,
    ``ξ = (x/4096)·(R_in + r_xb‖r_xt + r_t + r_yt)/R_in`` (η alike, with r_xb, r_yb taken
    from the clipped ratios and ``r_t = 1/max(g, 1e-9)``), by two fixed-point passes
    (r_t needs ξ, η and they need r_t). Compiled: the decoder's own feature step
    (:func:`safetouch.skin.touch_kernels.features`).

    Args:
        channels: (..., 6) raw counts (any numeric dtype; averages allowed).
        electrical: nominal electrical values.

    Returns:
        :class:`Features` with arrays of shape ``channels.shape[:-1]``.

    Raises:
        CalibrationError: the last axis of ``channels`` is not the 6 channels.
    """
    ch = np.asarray(channels, dtype=np.float64)
    if ch.ndim == 0 or ch.shape[-1] != N_CHANNELS:
        raise CalibrationError(f"channels: expected shape (..., {N_CHANNELS}), got {ch.shape}")
    flat = np.ascontiguousarray(ch.reshape(-1, N_CHANNELS))
    n = flat.shape[0]
    xi, eta, g = np.empty(n), np.empty(n), np.empty(n)
    jit.kernels(_KERNELS).features(flat, feature_params(electrical), xi, eta, g)
    shape = ch.shape[:-1]
    return Features(xi=xi.reshape(shape), eta=eta.reshape(shape), g=g.reshape(shape))


# -- calibration ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PadCalibration:
    """Calibration of one pad.

    Attributes:
        u_map: ξ → u.
        v_map: η → v.
        force_map: g − baseline_g (S) → force on loading (N).
        baseline_g: untouched conductance at calibration time (S) (the decoder re-measures
            its own baseline at start).
        ix_nominal: untouched X drive-current counts.
        iy_nominal: untouched Y drive-current counts.
    """

    u_map: PiecewiseLinear
    v_map: PiecewiseLinear
    force_map: PiecewiseLinear
    baseline_g: float
    ix_nominal: float
    iy_nominal: float


class StackedCalibration(NamedTuple):
    """All pads' maps as (P, K) arrays (``<map>_x`` knots, ``<map>_y`` values) and the
    nominal drive currents (P,), for vectorised evaluation and for the decoder kernel."""

    u_x: FloatArray
    u_y: FloatArray
    v_x: FloatArray
    v_y: FloatArray
    f_x: FloatArray
    f_y: FloatArray
    ix_nominal: FloatArray
    iy_nominal: FloatArray


def _stack(maps: Sequence[PiecewiseLinear]) -> tuple[FloatArray, FloatArray]:
    k = max(m.x.shape[0] for m in maps)
    padded = [m.padded(k) for m in maps]
    return np.stack([m.x for m in padded]), np.stack([m.y for m in padded])


def _positive(name: str, value: object) -> float:
    """A finite positive number from a file field, or a CalibrationError naming it."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CalibrationError(f"{name}: {value!r} is not a number")
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise CalibrationError(f"{name}: {v!r} must be finite and > 0")
    return v


@dataclass(frozen=True, eq=False)
class SkinCalibration:
    """Calibration of every pad of a board.

    Attributes:
        pads: one :class:`PadCalibration` per pad, in board order.
        electrical: nominal electrical values used by :func:`raw_features`.
        hysteresis: the foam's unloading excess h (fraction), for compensation.
    """

    pads: tuple[PadCalibration, ...]
    electrical: ElectricalParameters
    hysteresis: float = 0.0

    @property
    def pad_count(self) -> int:
        """Number of pads."""
        return len(self.pads)

    def stacked(self) -> StackedCalibration:
        """The maps as (P, K) arrays."""
        ux, uy = _stack([p.u_map for p in self.pads])
        vx, vy = _stack([p.v_map for p in self.pads])
        fx, fy = _stack([p.force_map for p in self.pads])
        return StackedCalibration(
            ux,
            uy,
            vx,
            vy,
            fx,
            fy,
            np.array([p.ix_nominal for p in self.pads], dtype=np.float64),
            np.array([p.iy_nominal for p in self.pads], dtype=np.float64),
        )

    # -- file ---------------------------------------------------------------------------
    def to_dict(self) -> dict[str, object]:
        """The calibration file content."""
        return {
            "format": FILE_FORMAT,
            "version": FILE_VERSION,
            "electrical": asdict(self.electrical),
            "hysteresis": self.hysteresis,
            "pads": [
                {
                    "pad": i,
                    "baseline_g": p.baseline_g,
                    "ix_nominal": p.ix_nominal,
                    "iy_nominal": p.iy_nominal,
                    "u_map": p.u_map.to_dict(),
                    "v_map": p.v_map.to_dict(),
                    "force_map": p.force_map.to_dict(),
                }
                for i, p in enumerate(self.pads)
            ],
        }

    def save(self, path: str | Path) -> None:
        """Write the calibration file (JSON)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")

    @staticmethod
    def load(path: str | Path) -> SkinCalibration:
        """Read a calibration file.

        Raises:
            CalibrationError: unreadable, wrong format or version, or a bad field (the
                message names the file and the field).
        """
        p = Path(path)
        try:
            data = json.loads(p.read_text())
        except (OSError, ValueError) as e:
            raise CalibrationError(f"{p}: cannot read calibration file: {e}") from e
        return SkinCalibration.from_dict(data, source=str(p))

    @staticmethod
    def from_dict(data: object, source: str = "<calibration>") -> SkinCalibration:
        """Build from the file content; see :meth:`load`."""
        if not isinstance(data, dict) or data.get("format") != FILE_FORMAT:
            raise CalibrationError(f"{source}: not a {FILE_FORMAT} file")
        if data.get("version") != FILE_VERSION:
            raise CalibrationError(
                f"{source}: version {data.get('version')!r}, this code reads {FILE_VERSION}"
            )
        field = "electrical"
        try:
            el = data["electrical"]
            if not isinstance(el, dict):
                raise CalibrationError("not a table")
            electrical = ElectricalParameters(**{k: _positive(k, v) for k, v in el.items()})
            field = "hysteresis"
            hyst = float(data.get("hysteresis", 0.0))
            if not (0.0 <= hyst < 1.0):
                raise CalibrationError(f"{hyst!r} is not a fraction in [0, 1)")
            pads = []
            for i, pd in enumerate(data["pads"]):
                field = f"pads[{i}]"
                if int(pd["pad"]) != i:
                    raise CalibrationError(f"{source}: {field}.pad: expected {i}, got {pd['pad']}")
                maps = {}
                for name in ("u_map", "v_map", "force_map"):
                    field = f"pads[{i}].{name}"
                    maps[name] = PiecewiseLinear(
                        np.asarray(pd[name]["x"]), np.asarray(pd[name]["y"])
                    )
                field = f"pads[{i}]"
                baseline = float(pd["baseline_g"])
                if not np.isfinite(baseline):
                    raise CalibrationError(f"baseline_g {baseline!r} is not finite")
                pads.append(
                    PadCalibration(
                        maps["u_map"],
                        maps["v_map"],
                        maps["force_map"],
                        baseline,
                        _positive("ix_nominal", pd["ix_nominal"]),
                        _positive("iy_nominal", pd["iy_nominal"]),
                    )
                )
        except CalibrationError as e:
            if str(e).startswith(source):
                raise
            raise CalibrationError(f"{source}: {field}: {e}") from e
        except (KeyError, TypeError, ValueError) as e:
            raise CalibrationError(f"{source}: {field}: missing or malformed ({e!r})") from e
        if not pads:
            raise CalibrationError(f"{source}: pads: empty")
        return SkinCalibration(tuple(pads), electrical, hyst)

    @staticmethod
    def nominal(pad_count: int, rate_hz: float = 1000.0) -> SkinCalibration:
        """A calibration fitted on a noise-free simulated board with nominal parts.

        Good to a part-to-part spread (≈ ±10 % force); fit a real one for accuracy.
        """
        skin = SimulatedSkin(pad_count, rate_hz=rate_hz, noise=False)
        return fit_calibration(simulate_reference_samples(skin, positions=5, repeats=1))


# the reference procedure and the fit live in fitting.py; their names stay importable here
from safetouch.skin.fitting import (  # noqa: E402
    DEFAULT_LOADS,
    SAMPLE_COLUMNS,
    ReferenceSamples,
    fit_calibration,
    read_samples_csv,
    simulate_reference_samples,
    write_samples_csv,
)

__all__ = [
    "DEFAULT_LOADS",
    "SAMPLE_COLUMNS",
    "FeatureParams",
    "Features",
    "PadCalibration",
    "PiecewiseLinear",
    "ReferenceSamples",
    "SkinCalibration",
    "StackedCalibration",
    "eval_piecewise_linear",
    "feature_params",
    "fit_calibration",
    "fit_piecewise_linear",
    "raw_features",
    "read_samples_csv",
    "simulate_reference_samples",
    "write_samples_csv",
]
