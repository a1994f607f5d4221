"""Compiled closed-form IK of the SRS arm: one pose (:func:`ik_one`) and batches.

THE implementation of ``Robot.ik`` and ``Robot.ik_batch`` (numba); the per-pose
geometry and joint angles come from :mod:`safetouch.model.circle_kernels` (equations in
its docstring and in :mod:`safetouch.model.srs`). The numpy batch solver and the
pure-Python scalar solver are the oracle in ``tests/model/reference_srs.py``.

Joint limits are separable by joint group (shoulder triple, elbow, wrist triple), so
each group is tested once for the 8 branches; an angle outside a limit whose range
reaches beyond ±π is shifted by ±2π, and one within ``LIMIT_TOL`` of a limit is clamped
onto it. The kernels return status codes (:mod:`safetouch.model.circle_kernels`) that
the caller turns into exceptions without solving twice.
"""

from __future__ import annotations

import itertools
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from safetouch.jit import kernel, warm_up_hook
from safetouch.model.circle_kernels import (
    Q_SIZE,
    TWO_PI,
    angles,
    geometry_value,
    pose_status,
    prefix_of,
    setup,
    trunk_rule,
)
from safetouch.model.lie import FloatArray
from safetouch.model.srs import BAD_NEAR, LIMIT_TOL, NO_BRANCH, OK, ArmParams

# Arm joint of each entry of the ``angles`` layout Q[0:13].
_Q_JOINT = np.array([0, 1, 2, 0, 1, 2, 4, 5, 6, 4, 5, 6, 3])


@kernel
def _group(
    P: ArmParams, Q: FloatArray, q0: int, j0: int, out: FloatArray
) -> bool:  # pragma: no cover - compiled
    """The joint triple Q[q0:q0+3] of joints j0.. (full-chain index) shifted by ±2π into
    the limits where possible (or clamped within LIMIT_TOL) into out[0:3]; whether all
    three fit."""
    lo, hi = P.lower, P.upper
    a, b, c = Q[q0], Q[q0 + 1], Q[q0 + 2]
    out[0], out[1], out[2] = a, b, c
    if not P.shift[j0]:
        l0, l1, l2 = lo[j0], lo[j0 + 1], lo[j0 + 2]
        h0, h1, h2 = hi[j0], hi[j0 + 1], hi[j0 + 2]
        if l0 <= a <= h0 and l1 <= b <= h1 and l2 <= c <= h2:
            return True
        t = LIMIT_TOL
        if l0 - t <= a <= h0 + t and l1 - t <= b <= h1 + t and l2 - t <= c <= h2 + t:
            out[0] = min(max(a, l0), h0)
            out[1] = min(max(b, l1), h1)
            out[2] = min(max(c, l2), h2)
            return True
        return False
    ok = True
    for k in range(3):
        j = j0 + k
        x = out[k]
        if x < lo[j]:
            if x + TWO_PI <= hi[j]:
                out[k] = x + TWO_PI
            elif x >= lo[j] - LIMIT_TOL:
                out[k] = lo[j]
            else:
                ok = False
        elif x > hi[j]:
            if x - TWO_PI >= lo[j]:
                out[k] = x - TWO_PI
            elif x <= hi[j] + LIMIT_TOL:
                out[k] = hi[j]
            else:
                ok = False
    return ok


@kernel
def ik_one(
    T: FloatArray,
    alpha: float,
    prefix: FloatArray,
    prefix_mode: int,
    near: FloatArray,
    P: ArmParams,
    within_limits: bool,
    out: FloatArray,
) -> tuple[int, float, float]:  # pragma: no cover - compiled
    """Closed-form IK of one pose at arm angle α: the branches in branch-index order
    into ``out`` (8, n), or with ``near`` (n,) non-empty the closest one into ``out[0]``.

    With ``near``: exact branch and bound — the squared joint distance over the arm
    joints (the prefix is fixed); the other elbow sign is skipped when its elbow term
    alone costs more than the best branch found.

    Args:
        prefix_mode: 0 ``prefix`` given, 1 the trunk rule, 2 ``near``'s prefix.

    Returns:
        (count, value, value2): count ≥ 0 configurations written, or a negative status
        code of :mod:`~safetouch.model.circle_kernels` (``NO_BRANCH`` when ``near`` is
        given and no branch is within the limits) with its measured value(s).
    """
    p = P.n_prefix
    n = p + 7
    st, val = pose_status(T)
    if st != OK:
        return st, val, 0.0
    has_near = near.shape[0] > 0
    if has_near:
        for i in range(n):
            if not math.isfinite(near[i]):
                return BAD_NEAR, float(i), near[i]
    pre = np.empty(p)
    st = prefix_of(P, T, prefix, prefix_mode, near, pre)
    if st != OK:
        return st, 0.0, 0.0
    g = setup(P, T, pre)
    if g.status != OK:
        return g.status, geometry_value(g), g.d
    sa = math.sin(alpha)
    ca = math.cos(alpha)
    lo4, hi4 = P.lower[p + 3], P.upper[p + 3]
    Q = np.empty(Q_SIZE)
    gr = np.empty(3)
    if not has_near:
        # Per elbow sign: shoulder σ± and wrist σ± triples, shifted / clamped, and fits.
        sv = np.empty((2, 2, 3))
        sok = np.empty((2, 2), dtype=np.bool_)
        wv = np.empty((2, 2, 3))
        wok = np.empty((2, 2), dtype=np.bool_)
        t4s = np.empty(2)
        eok = np.empty(2, dtype=np.bool_)
        for ei in range(2):
            angles(g.K, g.th4, P.phi_s, P.phi_w, ei, sa, ca, Q)
            t4 = Q[12]
            e_ok = lo4 - LIMIT_TOL <= t4 <= hi4 + LIMIT_TOL
            t4s[ei] = min(max(t4, lo4), hi4) if e_ok else t4
            eok[ei] = e_ok
            for si in range(2):
                sok[ei, si] = _group(P, Q, 3 * si, p, gr)
                sv[ei, si, 0], sv[ei, si, 1], sv[ei, si, 2] = gr[0], gr[1], gr[2]
                wok[ei, si] = _group(P, Q, 6 + 3 * si, p + 4, gr)
                wv[ei, si, 0], wv[ei, si, 1], wv[ei, si, 2] = gr[0], gr[1], gr[2]
        cnt = 0
        for si in range(2):
            for ei in range(2):
                for wi in range(2):
                    if within_limits and not (sok[ei, si] and eok[ei] and wok[ei, wi]):
                        continue
                    for i in range(p):
                        out[cnt, i] = pre[i]
                    for k in range(3):
                        out[cnt, p + k] = sv[ei, si, k]
                        out[cnt, p + 4 + k] = wv[ei, wi, k]
                    out[cnt, p + 3] = t4s[ei]
                    cnt += 1
        return cnt, 0.0, 0.0
    n4 = near[p + 3]
    best_cost = math.inf
    found = False
    bs = np.empty(3)
    bw = np.empty(3)
    for k in range(2):
        ei = k if n4 >= 0.0 else 1 - k
        t4 = g.th4 if ei == 0 else -g.th4
        ce = (t4 - n4) * (t4 - n4)
        if ce >= best_cost or (within_limits and not lo4 - LIMIT_TOL <= t4 <= hi4 + LIMIT_TOL):
            continue
        if within_limits:
            t4 = min(max(t4, lo4), hi4)
        angles(g.K, g.th4, P.phi_s, P.phi_w, ei, sa, ca, Q)
        bc = math.inf
        s_found = False
        for si in range(2):
            ok = _group(P, Q, 3 * si, p, gr)
            if within_limits and not ok:
                continue
            c = (gr[0] - near[p]) ** 2 + (gr[1] - near[p + 1]) ** 2 + (gr[2] - near[p + 2]) ** 2
            if c < bc:
                bc = c
                bs[0], bs[1], bs[2] = gr[0], gr[1], gr[2]
                s_found = True
        bwc = math.inf
        w_found = False
        for wi in range(2):
            ok = _group(P, Q, 6 + 3 * wi, p + 4, gr)
            if within_limits and not ok:
                continue
            c = (gr[0] - near[p + 4]) ** 2 + (gr[1] - near[p + 5]) ** 2 + (gr[2] - near[p + 6]) ** 2
            if c < bwc:
                bwc = c
                bw[0], bw[1], bw[2] = gr[0], gr[1], gr[2]
                w_found = True
        if s_found and w_found and ce + bc + bwc < best_cost:
            best_cost = ce + bc + bwc
            found = True
            for i in range(p):
                out[0, i] = pre[i]
            for j in range(3):
                out[0, p + j] = bs[j]
                out[0, p + 4 + j] = bw[j]
            out[0, p + 3] = t4
    return (1, 0.0, 0.0) if found else (NO_BRANCH, 0.0, 0.0)


@kernel
def ik_many(
    T: FloatArray,
    alpha: FloatArray,
    prefix: FloatArray,
    trunk: bool,
    P: ArmParams,
    q: FloatArray,
    reachable: np.ndarray,
    within: np.ndarray,
) -> tuple[int, int, float]:  # pragma: no cover - compiled
    """IK of N poses, all 8 branches into q (N, 8, n), flags into reachable (N,) and
    within (N, 8). Angles are fitted by ±2π where a limit reaches beyond ±π, clamped
    onto a limit within LIMIT_TOL, zero where not reachable.

    ``prefix`` (N, p) is used as given, or overwritten by the trunk rule (``trunk``).

    Returns:
        (status, pose index, value): OK, or the pose or prefix error of the first bad
        pose (unreachable and singular poses are flagged, not errors).
    """
    N = T.shape[0]
    p = P.n_prefix
    n = p + 7
    for i in range(N):
        st, val = pose_status(T[i])
        if st != OK:
            return st, i, val
        if not trunk:
            st = prefix_of(P, T[i], prefix[i], 0, prefix[i], prefix[i].copy())
            if st != OK:
                return st, i, 0.0
    Q = np.empty(Q_SIZE)
    fit = np.empty(13, dtype=np.bool_)
    pre = np.empty(p)
    lo = P.lower[p:].copy()
    hi = P.upper[p:].copy()
    qf = q.reshape(N * 8, n)
    for i in range(N):
        if trunk:
            trunk_rule(P, T[i], pre)
            for k in range(p):
                prefix[i, k] = pre[k]
        else:
            for k in range(p):
                pre[k] = prefix[i, k]
        pre_ok = True
        for k in range(p):
            if not P.lower[k] <= pre[k] <= P.upper[k]:
                pre_ok = False
        for b in range(8):
            for k in range(p):
                qf[8 * i + b, k] = pre[k]
        g = setup(P, T[i], pre)
        ok = g.status == OK
        reachable[i] = ok
        if not ok:
            for b in range(8):
                within[i, b] = False
                for k in range(7):
                    qf[8 * i + b, p + k] = 0.0
            continue
        sa = math.sin(alpha[i])
        ca = math.cos(alpha[i])
        for ei in range(2):
            angles(g.K, g.th4, P.phi_s, P.phi_w, ei, sa, ca, Q)
            # Fit (±2π where a limit reaches beyond ±π) and clamp (within LIMIT_TOL) each
            # of the 13 angles once (Q layout of ``angles``); then assemble the 4 branches.
            for k in range(13):
                j = _Q_JOINT[k]
                x = Q[k]
                if P.any_shift:
                    if x < lo[j] and x + TWO_PI <= hi[j]:
                        x += TWO_PI
                    elif x > hi[j] and x - TWO_PI >= lo[j]:
                        x -= TWO_PI
                fit[k] = lo[j] - LIMIT_TOL <= x <= hi[j] + LIMIT_TOL
                Q[k] = min(max(x, lo[j]), hi[j]) if fit[k] else x
            for si in range(2):
                s_ok = pre_ok and fit[3 * si] and fit[3 * si + 1] and fit[3 * si + 2] and fit[12]
                for wi in range(2):
                    b = 4 * si + 2 * ei + wi
                    r = 8 * i + b
                    qf[r, p], qf[r, p + 1], qf[r, p + 2] = Q[3 * si], Q[3 * si + 1], Q[3 * si + 2]
                    qf[r, p + 3] = Q[12]
                    qf[r, p + 4], qf[r, p + 5] = Q[6 + 3 * wi], Q[7 + 3 * wi]
                    qf[r, p + 6] = Q[8 + 3 * wi]
                    within[i, b] = s_ok and fit[6 + 3 * wi] and fit[7 + 3 * wi] and fit[8 + 3 * wi]
    return OK, 0, 0.0


PARALLEL_MIN = 4096
"""Batches at least this large are split over the CPU cores (Python threads; the
kernels release the GIL)."""
_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def _workers() -> int:
    try:
        return min(len(os.sched_getaffinity(0)), 8)
    except AttributeError:  # pragma: no cover - not Linux
        return min(os.cpu_count() or 1, 8)


class PoseBatch(NamedTuple):
    """The arrays of :func:`ik_many` that run along the poses (first axis N): a slice of
    poses is a slice of each."""

    T: FloatArray
    alpha: FloatArray
    prefix: FloatArray
    q: FloatArray
    reachable: np.ndarray
    within: np.ndarray

    def rows(self, a: int, b: int) -> PoseBatch:
        """Poses a … b − 1 (views)."""
        return PoseBatch(*(x[a:b] for x in self))


def ik_many_threaded(batch: PoseBatch, trunk: bool, P: ArmParams) -> tuple[int, int, float]:
    """:func:`ik_many` of ``batch``, split into one contiguous slice of poses per core for
    large batches (each slice is independent; the results are identical). The error of
    the lowest bad pose index wins."""
    global _pool

    def run(b: PoseBatch) -> tuple[int, int, float]:
        st, i, v = ik_many(b.T, b.alpha, b.prefix, trunk, P, b.q, b.reachable, b.within)
        return int(st), int(i), float(v)

    N = batch.T.shape[0]
    workers = _workers()
    if N < PARALLEL_MIN or workers < 2:
        return run(batch)
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(workers, thread_name_prefix="safetouch-ik")
        pool = _pool
    bounds = np.linspace(0, N, workers + 1).astype(int)
    futures = [(a, pool.submit(run, batch.rows(a, b))) for a, b in itertools.pairwise(bounds)]
    for a, f in futures:
        st, i, v = f.result()
        if st != OK:
            return st, a + i, v
    return OK, 0, 0.0


@warm_up_hook
def warm_up() -> None:
    """Compile ``ik_one`` (all branches and ``near``) and ``ik_many`` for the argument
    types ``Robot`` passes."""
    from safetouch.model.srs import example_params

    P = example_params()
    n = P.n_prefix + 7
    T = np.eye(4)
    T[:3, 3] = (0.2, 0.3, 0.1)
    pre = np.zeros(P.n_prefix)
    none = np.zeros(0)
    ik_one(T, 0.1, pre, 0, none, P, True, np.empty((8, n)))
    ik_one(T, 0.1, none, 2, np.zeros(n), P, True, np.empty((1, n)))
    ik_many(
        T[None].copy(),
        np.zeros(1),
        pre[None].copy(),
        False,
        P,
        np.empty((1, 8, n)),
        np.empty(1, dtype=np.bool_),
        np.empty((1, 8), dtype=np.bool_),
    )
