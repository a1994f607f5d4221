"""The one-sided Clopper–Pearson upper bound, against closed forms, a table value and an
independent computation (the Beta distribution's CDF by numerical integration)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safetouch.errors import SweepError
from safetouch.sweep.stats import binomial_cdf, clopper_pearson_upper


def _beta_cdf(x: float, a: int, b: int, points: int = 20001) -> float:
    """I_x(a, b) by Simpson's rule on the Beta(a, b) density (a, b ≥ 1 integers)."""
    t = np.linspace(0.0, x, points)
    log_norm = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
    f = np.empty(points)
    f[0] = math.exp(log_norm) if a == 1 else 0.0  # the density at 0
    f[1:] = np.exp(log_norm + (a - 1) * np.log(t[1:]) + (b - 1) * np.log1p(-t[1:]))
    h = x / (points - 1)
    return float(h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum()))


@pytest.mark.parametrize("n", [1, 10, 200, 1000])
def test_closed_forms(n: int) -> None:
    """k = 0: 1 − 0.05^{1/n} (the 'rule of three' ≈ 3/n); k = n − 1: 0.95^{1/n}; k = n: 1."""
    assert clopper_pearson_upper(0, n) == pytest.approx(1 - 0.05 ** (1 / n), abs=1e-10)
    if n > 1:
        assert clopper_pearson_upper(n - 1, n) == pytest.approx(0.95 ** (1 / n), abs=1e-10)
    assert clopper_pearson_upper(n, n) == 1.0


def test_table_values() -> None:
    """Published one-sided 95 % exact upper limits: 1/10 → 0.3942, 0/1000 → 0.002991."""
    assert clopper_pearson_upper(1, 10) == pytest.approx(0.3942, abs=1e-4)
    assert clopper_pearson_upper(0, 1000) == pytest.approx(0.002991, abs=1e-6)
    assert clopper_pearson_upper(0, 3) == pytest.approx(0.6316, abs=1e-4)


@settings(max_examples=25)
@given(n=st.integers(2, 300), data=st.data())
def test_bound_is_the_beta_quantile(n: int, data: st.DataObject) -> None:
    """p_u is the 95 % quantile of Beta(k + 1, n − k): I_{p_u}(k + 1, n − k) = 0.95."""
    k = data.draw(st.integers(0, n - 1))
    p = clopper_pearson_upper(k, n)
    assert k / n <= p <= 1
    assert _beta_cdf(p, k + 1, n - k) == pytest.approx(0.95, abs=2e-4)
    assert binomial_cdf(k, n, p) == pytest.approx(0.05, abs=1e-9)


def test_refuses_nonsense() -> None:
    with pytest.raises(SweepError, match="k = 5, n = 3"):
        clopper_pearson_upper(5, 3)
    with pytest.raises(SweepError, match="confidence"):
        clopper_pearson_upper(0, 3, 1.5)
