"""Exact binomial bounds: the one-sided Clopper–Pearson upper bound of a failure rate."""

from __future__ import annotations

import math

from safetouch.errors import SweepError


def binomial_cdf(k: int, n: int, p: float) -> float:
    """P(X ≤ k) for X ~ Binomial(n, p), summed exactly in log space (k, n integers)."""
    if k < 0:
        return 0.0
    if k >= n or p <= 0.0:
        return 1.0
    if p >= 1.0:
        return 0.0
    lp, lq = math.log(p), math.log1p(-p)
    logs = [
        math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) + i * lp + (n - i) * lq
        for i in range(k + 1)
    ]
    top = max(logs)
    return min(1.0, math.exp(top) * math.fsum(math.exp(x - top) for x in logs))


def clopper_pearson_upper(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper–Pearson upper bound of a rate with ``k`` events in ``n`` trials.

    The p_u with P(X ≤ k | n, p_u) = 1 − confidence (1 for k = n; 1 − (1 − c)^{1/n} for
    k = 0): with ``confidence`` the true rate is at most p_u. Found by bisection on the
    exact binomial tail (:func:`binomial_cdf`, decreasing in p) to 1e-12.

    Raises:
        SweepError: n < 1, k outside 0…n or a confidence outside (0, 1).
    """
    if n < 1 or not 0 <= k <= n:
        raise SweepError(f"clopper_pearson_upper: k = {k}, n = {n}: need 0 ≤ k ≤ n, n ≥ 1")
    if not 0.0 < confidence < 1.0:
        raise SweepError(f"clopper_pearson_upper: confidence {confidence}: need (0, 1)")
    if k == n:
        return 1.0
    alpha = 1.0 - confidence
    lo, hi = k / n, 1.0
    while hi - lo > 1e-12:
        mid = 0.5 * (lo + hi)
        if binomial_cdf(k, n, mid) > alpha:
            lo = mid
        else:
            hi = mid
    return hi
