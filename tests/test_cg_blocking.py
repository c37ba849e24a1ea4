"""Flyvbjerg-Petersen blocking against the analytic standard error of AR(1) series."""

import numpy as np
import pytest

from granflow.cg.blocking import block_se, blocking_levels


def ar1(phi, n, rng):
    e = rng.normal(size=n)
    x = np.empty(n)
    x[0] = e[0] / np.sqrt(1 - phi**2)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def ar1_se(phi, n):
    """Analytic standard error of the mean of a long AR(1) series with unit innovations."""
    return np.sqrt(1.0 / (1 - phi**2) * (1 + phi) / (1 - phi) / n)


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.8, 0.9])
def test_ar1_standard_error_within_20_percent(phi):
    n = 2**14
    for seed in range(3):
        x = ar1(phi, n, np.random.default_rng(seed))
        se, level = block_se(x)
        assert se == pytest.approx(ar1_se(phi, n), rel=0.2), (seed, level)
        if phi >= 0.8:
            assert level >= 3  # correlated data need blocks longer than the correlation time


def test_columns_are_independent_and_nan_propagates():
    rng = np.random.default_rng(5)
    n = 4096
    X = np.column_stack([ar1(0.0, n, rng), ar1(0.8, n, rng), np.full(n, 3.0), np.zeros(n)])
    X[7, 3] = np.nan
    se, level = block_se(X)
    assert se[0] == pytest.approx(ar1_se(0.0, n), rel=0.2)
    assert se[1] == pytest.approx(ar1_se(0.8, n), rel=0.2)
    assert se[2] == 0.0
    assert np.isnan(se[3])
    assert level.shape == (4,)


def test_levels_halve_the_series():
    sigma, dsigma, nb = blocking_levels(np.arange(100.0))
    assert list(nb) == [100, 50, 25, 12, 6, 3]
    assert sigma.shape == (6, 1) and (dsigma > 0).all()
    assert np.isnan(block_se(np.ones(1))[0])
