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

import csv
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from safetouch.errors import CalibrationError
from safetouch.skin.pad_model import (
    ADC_SCALE,
    CHANNELS,
    N_CHANNELS,
    ElectricalParameters,
    SimulatedSkin,
)

FloatArray = npt.NDArray[np.float64]
FILE_FORMAT = "safetouch-skin-calibration"
FILE_VERSION = 1
SAMPLE_COLUMNS = ("pad", "u", "v", "force_n", "branch", *CHANNELS)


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


def eval_piecewise_linear(q: FloatArray, knots_x: FloatArray, knots_y: FloatArray) -> FloatArray:
    """Evaluate piecewise-linear maps, one per row, with linear extrapolation.

    Args:
        q: (P,) or (k, P) query points (row p uses map p), or any shape when the
            knots are 1-D.
        knots_x: (K,) or (P, K) increasing knots.
        knots_y: same shape, values.

    Returns:
        Values, shaped like ``q``.
    """
    if knots_x.ndim == 1:
        seg = np.clip(np.searchsorted(knots_x, q, side="right") - 1, 0, knots_x.shape[0] - 2)
        x0, x1 = knots_x[seg], knots_x[seg + 1]
        y0, y1 = knots_y[seg], knots_y[seg + 1]
    else:
        seg = (q[..., None] >= knots_x[:, 1:-1]).sum(axis=-1)
        rows = np.arange(knots_x.shape[0])
        x0, x1 = knots_x[rows, seg], knots_x[rows, seg + 1]
        y0, y1 = knots_y[rows, seg], knots_y[rows, seg + 1]
    return y0 + (q - x0) * (y1 - y0) / (x1 - x0)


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


def raw_features(channels: npt.ArrayLike, electrical: ElectricalParameters) -> Features:
    """Position ratios and contact conductance from raw counts (pure, vectorised).

    ``r_xb = (x/4096)·(2·r_lead + r_x)``, ``r_yt = (1 − y/4096)·(2·r_lead + r_y)``,
    ``g = (4096 − z2 + z1) / ((z2 − z1)·(r_xb + r_yt))`` (= 1/r_t, TSC2046 Z1/Z2 scheme);
    the position ratios are corrected for the ADC load,
    ``ξ = (x/4096)·(R_in + r_xb‖r_xt + r_t + r_yt)/R_in`` (η alike), by two fixed-point
    passes (r_t needs ξ, η and they need r_t).

    Args:
        channels: (..., 6) raw counts (any numeric dtype; averages allowed).
        electrical: nominal electrical values.

    Returns:
        :class:`Features` with arrays of shape ``channels.shape[:-1]``.
    """
    ch = np.asarray(channels, dtype=np.float64)
    x, y, z1, z2 = ch[..., 0], ch[..., 1], ch[..., 2], ch[..., 3]
    el = electrical
    rx_tot = 2 * el.r_lead + el.r_x
    ry_tot = 2 * el.r_lead + el.r_y
    num = np.maximum(ADC_SCALE - z2 + z1, 0.0)
    d = np.maximum(z2 - z1, 1.0)
    xr = x / ADC_SCALE
    yr = y / ADC_SCALE
    g = num / (d * np.maximum(xr * rx_tot + (1.0 - yr) * ry_tot, 1.0))
    for _ in range(2):  # fixed point: the load correction needs r_t, r_t needs x and y
        r_t = 1.0 / np.maximum(g, 1e-9)
        r_xb = np.minimum(np.maximum(xr, 0.0), 1.0) * rx_tot
        r_yb = np.minimum(np.maximum(yr, 0.0), 1.0) * ry_tot
        r_xt = rx_tot - r_xb
        r_yt = ry_tot - r_yb
        load_x = (el.r_in + r_xb * r_xt / rx_tot + r_t + r_yt) / el.r_in
        load_y = (el.r_in + r_yb * r_yt / ry_tot + r_t + r_xt) / el.r_in
        xr = x / ADC_SCALE * load_x
        yr = y / ADC_SCALE * load_y
        g = num / (d * np.maximum(xr * rx_tot + (1.0 - yr) * ry_tot, 1.0))
    return Features(xi=xr, eta=yr, g=g)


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


@dataclass(frozen=True, eq=False)
class StackedCalibration:
    """All pads' maps as (P, K) arrays, for vectorised evaluation."""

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
    """A finite positive number from a file field, or ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name}: {value!r} is not a number")
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name}: {v!r} must be finite and > 0")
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
            np.array([p.ix_nominal for p in self.pads]),
            np.array([p.iy_nominal for p in self.pads]),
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
                raise TypeError("not a table")
            electrical = ElectricalParameters(**{k: _positive(k, v) for k, v in el.items()})
            field = "hysteresis"
            hyst = float(data.get("hysteresis", 0.0))
            if not (0.0 <= hyst < 1.0):
                raise ValueError(f"{hyst!r} is not a fraction in [0, 1)")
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
                    raise ValueError(f"baseline_g {baseline!r} is not finite")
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


# -- reference samples and the fit ---------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ReferenceSamples:
    """Reference measurements (one row per hold).

    Attributes:
        pad: (N,) pad index.
        u, v: (N,) reference position (NaN when untouched).
        force_n: (N,) reference load (N); 0 = untouched.
        unloading: (N,) True where the load was reached from above.
        channels: (N, 6) raw counts averaged over the hold.
    """

    pad: npt.NDArray[np.int64]
    u: FloatArray
    v: FloatArray
    force_n: FloatArray
    unloading: npt.NDArray[np.bool_]
    channels: FloatArray

    def __len__(self) -> int:
        return int(self.pad.shape[0])


DEFAULT_LOADS = (
    0.3,
    0.5,
    0.75,
    1.0,
    1.5,
    2.0,
    3.0,
    5.0,
    7.5,
    10.0,
    15.0,
    20.0,
    30.0,
    40.0,
    50.0,
    60.0,
)


def simulate_reference_samples(
    skin: SimulatedSkin,
    *,
    loads: Sequence[float] = DEFAULT_LOADS,
    positions: int = 7,
    repeats: int = 3,
    position_load: float = 10.0,
    seed: int = 1,
    hold: int = 40,
) -> ReferenceSamples:
    """The reference procedure, run on a simulated board (all pads at once).

    1. ``10·hold`` untouched frames → one untouched row per pad.
    2. ``positions × positions`` grid of touches at ``position_load``.
    3. each load of ``loads``, reached from zero, at ``repeats`` random spots.
    4. each load reached from 1.5× above (unloading) at one random spot.

    Each touch ramps over ``hold/2`` frames, holds ``hold`` frames (the last half is
    averaged) and is released for ``hold/2`` frames.

    Returns:
        The samples, ``len = P·(1 + positions² + len(loads)·(repeats + 1))``.
    """
    p = skin.pad_count
    rng = np.random.default_rng(seed)
    rows: list[tuple[FloatArray, FloatArray, float, bool, FloatArray]] = []
    acc = np.zeros((p, N_CHANNELS))
    for _ in range(10 * hold):
        acc += skin.step(0.5, 0.5, 0.0)
    nan = np.full(p, np.nan)
    rows.append((nan, nan, 0.0, False, acc / (10 * hold)))

    ramp = max(hold // 2, 1)

    def press(u: FloatArray, v: FloatArray, load: float, start: float) -> FloatArray:
        for k in range(ramp):
            skin.step(
                u, v, start + (load - start) * (k + 1) / ramp if start else load * (k + 1) / ramp
            )
        a = np.zeros((p, N_CHANNELS))
        for k in range(hold):
            c = skin.step(u, v, load)
            if k >= hold // 2:
                a += c
        for _ in range(ramp):
            skin.step(u, v, 0.0)
        return a / (hold - hold // 2)

    grid = (np.arange(positions) + 0.5) / positions
    for gu in grid:
        for gv in grid:
            u = np.full(p, gu)
            v = np.full(p, gv)
            rows.append((u, v, position_load, False, press(u, v, position_load, 0.0)))
    for load in loads:
        for _ in range(repeats):
            u = rng.uniform(0.1, 0.9, p)
            v = rng.uniform(0.1, 0.9, p)
            rows.append((u, v, float(load), False, press(u, v, float(load), 0.0)))
        u = rng.uniform(0.1, 0.9, p)
        v = rng.uniform(0.1, 0.9, p)
        # climb to 1.5·load, then come down to the load and hold
        for k in range(ramp):
            skin.step(u, v, 1.5 * load * (k + 1) / ramp)
        rows.append((u, v, float(load), True, press(u, v, float(load), 1.5 * load)))
    pads = np.tile(np.arange(p), len(rows))
    return ReferenceSamples(
        pad=pads,
        u=np.concatenate([r[0] for r in rows]),
        v=np.concatenate([r[1] for r in rows]),
        force_n=np.concatenate([np.full(p, r[2]) for r in rows]),
        unloading=np.concatenate([np.full(p, r[3]) for r in rows]),
        channels=np.concatenate([r[4] for r in rows]),
    )


def fit_calibration(
    samples: ReferenceSamples,
    electrical: ElectricalParameters | None = None,
    *,
    force_knots: int = 16,
    position_knots: int = 8,
) -> SkinCalibration:
    """Fit every pad's maps from reference samples.

    Per pad: the baseline and the nominal drive currents from the untouched rows; the
    position maps by least squares with knots at quantiles of ξ (η); the force map from
    the loading rows with knots at quantiles of ``g − g₀`` plus one at 0 → 0 N; the
    hysteresis ``h`` as the median of ``F_unloading/F_loading − 1`` over all pads.

    Raises:
        CalibrationError: a pad without untouched rows, or too few touched rows.
    """
    el = electrical or ElectricalParameters()
    if len(samples) == 0:
        raise CalibrationError("fit: no reference samples")
    feats = raw_features(samples.channels, el)
    n_pads = int(samples.pad.max()) + 1
    pads: list[PadCalibration] = []
    excess: list[FloatArray] = []
    for i in range(n_pads):
        mine = samples.pad == i
        idle = mine & (samples.force_n == 0)
        touch = mine & (samples.force_n > 0)
        if not idle.any():
            raise CalibrationError(f"fit: pad {i} has no untouched (force_n = 0) reference rows")
        load = touch & ~samples.unloading
        if np.unique(samples.force_n[load]).shape[0] < 2:
            raise CalibrationError(
                f"fit: pad {i} needs loading rows at ≥ 2 distinct reference loads"
            )
        g0 = float(np.mean(feats.g[idle]))
        ix0 = float(np.mean(samples.channels[idle, 4]))
        iy0 = float(np.mean(samples.channels[idle, 5]))
        maps = []
        for feat, ref in ((feats.xi, samples.u), (feats.eta, samples.v)):
            xs, ys = feat[touch], ref[touch]
            kn = np.unique(np.quantile(xs, np.linspace(0, 1, position_knots)))
            try:
                maps.append(fit_piecewise_linear(xs, ys, kn))
            except CalibrationError as e:
                raise CalibrationError(f"fit: pad {i} position map: {e}") from e
        gt = feats.g[load] - g0
        ft = samples.force_n[load]
        # knots at the median feature of each reference load (thinned to force_knots)
        levels = np.unique(ft)
        med = np.array([np.median(gt[ft == lv]) for lv in levels])
        if med.shape[0] > force_knots:
            med = np.quantile(med, np.linspace(0, 1, force_knots))
        kn = np.unique(np.concatenate([[0.0], med[med > 0]]))
        try:
            fmap = fit_piecewise_linear(
                np.concatenate([gt, [0.0, 0.0, 0.0]]), np.concatenate([ft, [0.0, 0.0, 0.0]]), kn
            )
        except CalibrationError as e:
            raise CalibrationError(f"fit: pad {i} force map: {e}") from e
        if np.any(np.diff(fmap.y) <= 0):
            raise CalibrationError(
                f"fit: pad {i} force map is not increasing (reference loads inconsistent)"
            )
        unl = touch & samples.unloading
        if unl.any():
            excess.append(fmap(feats.g[unl] - g0) / samples.force_n[unl] - 1.0)
        pads.append(PadCalibration(maps[0], maps[1], fmap, g0, ix0, iy0))
    h = float(np.median(np.concatenate(excess))) if excess else 0.0
    return SkinCalibration(tuple(pads), el, max(h, 0.0))


def write_samples_csv(samples: ReferenceSamples, path: str | Path) -> None:
    """Write reference samples as CSV with the header :data:`SAMPLE_COLUMNS`."""
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(SAMPLE_COLUMNS)
        for k in range(len(samples)):
            w.writerow(
                [
                    int(samples.pad[k]),
                    repr(float(samples.u[k])),
                    repr(float(samples.v[k])),
                    repr(float(samples.force_n[k])),
                    "unloading" if samples.unloading[k] else "loading",
                    *(repr(float(c)) for c in samples.channels[k]),
                ]
            )


def read_samples_csv(path: str | Path) -> ReferenceSamples:
    """Read reference samples written by :func:`write_samples_csv` (or by hand).

    Raises:
        CalibrationError: missing columns or a malformed row (names the line).
    """
    p = Path(path)
    try:
        fh = p.open(newline="")
    except OSError as e:
        raise CalibrationError(f"{p}: cannot read reference samples: {e}") from e
    with fh:
        reader = csv.DictReader(fh)
        missing = [c for c in SAMPLE_COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise CalibrationError(f"{p}: missing columns {missing}")
        pad, u, v, f, unl, ch = [], [], [], [], [], []
        for line, row in enumerate(reader, start=2):
            try:
                pad.append(int(row["pad"]))
                u.append(float(row["u"]))
                v.append(float(row["v"]))
                f.append(float(row["force_n"]))
                if row["branch"] not in ("loading", "unloading"):
                    raise ValueError(f"branch {row['branch']!r} is not loading/unloading")
                unl.append(row["branch"] == "unloading")
                ch.append([float(row[c]) for c in CHANNELS])
            except (TypeError, ValueError) as e:
                raise CalibrationError(f"{p}:{line}: {e}") from e
    if not pad:
        raise CalibrationError(f"{p}: no rows")
    if min(pad) < 0:
        raise CalibrationError(f"{p}: negative pad index")
    return ReferenceSamples(
        np.asarray(pad, dtype=np.int64),
        np.asarray(u),
        np.asarray(v),
        np.asarray(f),
        np.asarray(unl, dtype=bool),
        np.asarray(ch, dtype=np.float64),
    )


__all__ = [
    "DEFAULT_LOADS",
    "Features",
    "PadCalibration",
    "PiecewiseLinear",
    "ReferenceSamples",
    "SkinCalibration",
    "StackedCalibration",
    "eval_piecewise_linear",
    "fit_calibration",
    "fit_piecewise_linear",
    "raw_features",
    "read_samples_csv",
    "simulate_reference_samples",
    "write_samples_csv",
]
