"""Reference samples (the calibration procedure) and the fit of a :class:`SkinCalibration`.

**Reference samples** are rows ``(pad, u, v, force_n, branch, x, y, z1, z2, ix, iy)``: the
raw counts (averaged over a hold) measured while a known load presses a known spot;
``force_n = 0`` rows are untouched; ``branch`` is ``loading`` or ``unloading``. They are
read from / written to CSV with that header (:func:`read_samples_csv`).
:func:`simulate_reference_samples` runs the procedure on a simulated board;
:func:`fit_calibration` fits every pad's maps from the samples. All names are also
importable from :mod:`safetouch.skin.calibration`.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from safetouch.errors import CalibrationError
from safetouch.skin.calibration import (
    PadCalibration,
    SkinCalibration,
    fit_piecewise_linear,
    raw_features,
)
from safetouch.skin.pad_model import CHANNELS, ElectricalParameters
from safetouch.skin.simulated_skin import SimulatedSkin

FloatArray = npt.NDArray[np.float64]
SAMPLE_COLUMNS = ("pad", "u", "v", "force_n", "branch", *CHANNELS)
"""The CSV header of reference samples."""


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
    ramp = max(hold // 2, 1)
    # The procedure's samples in order, as runs of frames at one spot: (u, v, forces),
    # then sampled in one :meth:`~SimulatedSkin.step_many` call (the same counts, noise
    # and state as one step per frame). ``holds`` are the runs whose last half is a row.
    runs: list[tuple[FloatArray | float, FloatArray | float, list[float]]] = []
    holds: list[tuple[FloatArray, FloatArray, float, bool, int]] = []

    def press(u: FloatArray, v: FloatArray, load: float, start: float, unloading: bool) -> None:
        ramp_up = [start + (load - start) * (k + 1) / ramp for k in range(ramp)]
        runs.append((u, v, ramp_up))
        holds.append((u, v, load, unloading, len(runs)))
        runs.append((u, v, [load] * hold))
        runs.append((u, v, [0.0] * ramp))

    runs.append((0.5, 0.5, [0.0] * (10 * hold)))
    grid = (np.arange(positions) + 0.5) / positions
    for gu in grid:
        for gv in grid:
            press(np.full(p, gu), np.full(p, gv), position_load, 0.0, False)
    for load in loads:
        for _ in range(repeats):
            u = rng.uniform(0.1, 0.9, p)
            v = rng.uniform(0.1, 0.9, p)
            press(u, v, float(load), 0.0, False)
        u = rng.uniform(0.1, 0.9, p)
        v = rng.uniform(0.1, 0.9, p)
        # climb to 1.5·load, then come down to the load and hold
        runs.append((u, v, [1.5 * load * (k + 1) / ramp for k in range(ramp)]))
        press(u, v, float(load), 1.5 * load, True)
    sizes = [len(f) for _, _, f in runs]
    first = np.concatenate([[0], np.cumsum(sizes)])
    U, V = (
        np.concatenate([np.broadcast_to(r[i], (n, p)) for r, n in zip(runs, sizes, strict=True)])
        for i in (0, 1)
    )
    F = np.repeat(np.concatenate([f for _, _, f in runs]), p).reshape(-1, p)
    counts = skin.step_many(U, V, F).astype(np.float64)  # (frames, P, 6)
    nan = np.full(p, np.nan)
    rows: list[tuple[FloatArray, FloatArray, float, bool, FloatArray]] = [
        (nan, nan, 0.0, False, counts[: first[1]].sum(axis=0) / (10 * hold))
    ]
    for u, v, load, unloading, k in holds:  # the hold's last half, averaged
        rows.append((u, v, load, unloading, counts[first[k] + hold // 2 : first[k + 1]].mean(0)))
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
                    raise CalibrationError(
                        f"{p}:{line}: branch {row['branch']!r} is not loading/unloading"
                    )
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
    "SAMPLE_COLUMNS",
    "ReferenceSamples",
    "fit_calibration",
    "read_samples_csv",
    "simulate_reference_samples",
    "write_samples_csv",
]
