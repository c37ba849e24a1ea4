"""The errors and the three-state rule of the study's checks against cases with known answers.

Independent and AR(1)-correlated samples of known variance: the blocking error of the mean and
of a ratio of means (linearised series) must match the exact standard error, and the 2-sigma
intervals must cover the true value about 95 % of the time; se ~ T^-alpha with alpha = 1/2.
"""

import numpy as np
import pytest

from granflow.study import stats


def _ar1(rng, n, phi, sigma_e=1.0):
    e = rng.normal(0.0, sigma_e, n)
    x = np.empty(n)
    x[0] = e[0] / np.sqrt(1 - phi * phi)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


@pytest.mark.parametrize("phi", [0.0, 0.8])
def test_series_error_matches_exact_error_of_the_mean(phi):
    """AR(1): var(mean) = sigma_x^2 / n * (1 + phi) / (1 - phi) for n >> correlation time."""
    rng = np.random.default_rng(42)
    n, reps, mu = 4096, 150, 3.0
    sigma_x = 1.0 / np.sqrt(1 - phi * phi)
    exact = sigma_x / np.sqrt(n) * np.sqrt((1 + phi) / (1 - phi))
    ses, alphas, covered = [], [], 0
    for _ in range(reps):
        x = mu + _ar1(rng, n, phi)
        se, alpha = stats.series_error(x)
        ses.append(se)
        alphas.append(alpha)
        covered += abs(x.mean() - mu) <= 2 * se
    assert np.mean(ses) == pytest.approx(exact, rel=0.12)
    assert 0.88 <= covered / reps <= 0.995
    assert np.nanmean(alphas) == pytest.approx(0.5, abs=0.1)


def test_naive_error_of_correlated_samples_is_too_small():
    """The guard the blocking exists for: std/sqrt(n) under-estimates a correlated mean."""
    rng = np.random.default_rng(3)
    x = _ar1(rng, 4096, 0.9)
    naive = x.std(ddof=1) / np.sqrt(len(x))
    assert stats.series_error(x)[0] > 3 * naive


def test_combine_ratio_of_means_has_the_delta_method_error():
    """g = <a>/<b> - 1 with independent Gaussian a, b: se^2 = (s_a^2/b^2 + a^2 s_b^2/b^4)/n."""
    rng = np.random.default_rng(7)
    n, reps = 2048, 120
    a0, b0, sa, sb = 2.0, 4.0, 0.3, 0.5
    exact = np.sqrt(sa**2 / b0**2 + a0**2 * sb**2 / b0**4) / np.sqrt(n)
    ses, vals = [], []
    for _ in range(reps):
        a, b = rng.normal(a0, sa, n), rng.normal(b0, sb, n)
        value, x = stats.combine(lambda m: m["a"] / m["b"] - 1.0, {"a": a, "b": b})
        assert value == pytest.approx(a.mean() / b.mean() - 1.0, rel=1e-12)
        assert x.mean() == pytest.approx(value, abs=1e-12)
        ses.append(stats.series_error(x)[0])
        vals.append(value)
    assert np.mean(ses) == pytest.approx(exact, rel=0.1)
    assert np.std(vals, ddof=1) == pytest.approx(exact, rel=0.2)  # the scatter of replicas


def test_combine_of_correlated_numerator_and_denominator():
    """a = b (1 + eps): the ratio's series keeps only eps, its error is that of <eps>."""
    rng = np.random.default_rng(11)
    b = 5.0 + _ar1(rng, 4096, 0.5)
    eps = rng.normal(0.0, 0.01, 4096)
    _, x = stats.combine(lambda m: m["a"] / m["b"], {"a": b * (1 + eps), "b": b})
    assert stats.series_error(x)[0] == pytest.approx(0.01 / np.sqrt(4096), rel=0.15)


@pytest.mark.parametrize(
    ("value", "se", "target", "tol", "expected"),
    [
        (0.02, 0.01, 0.0, 0.05, "pass"),  # 0.02 + 2*0.01 <= 0.05
        (-0.02, 0.01, 0.0, 0.05, "pass"),
        (0.04, 0.01, 0.0, 0.05, "unresolved"),  # inside, but the error cannot tell
        (0.0, 0.03, 0.0, 0.05, "unresolved"),  # tolerance < 2 standard errors
        (0.08, 0.01, 0.0, 0.05, "fail"),  # 0.08 - 2*0.01 > 0.05
        (0.06, 0.01, 0.0, 0.05, "unresolved"),  # outside, not by 2 standard errors
        (1.16, 0.01, 1.0, 0.05, "fail"),
        (0.75, 0.5, 0.0, 0.10, "unresolved"),  # a 75 % mismatch with a 50 % error
        (0.01, np.nan, 0.0, 0.05, "unresolved"),
        (np.nan, 0.01, 0.0, 0.05, "unresolved"),
    ],
)
def test_three_states(value, se, target, tol, expected):
    assert stats.status([value], [se], target, tol)[0] == expected


def test_status_is_never_pass_when_the_interval_crosses_the_tolerance():
    rng = np.random.default_rng(5)
    v, se = rng.uniform(-0.2, 0.2, 2000), rng.uniform(0, 0.1, 2000)
    st = stats.status(v, se, 0.0, 0.05)
    assert set(st) <= set(stats.STATES)
    assert (np.abs(v[st == "pass"]) + 2 * se[st == "pass"] <= 0.05).all()
    assert (np.abs(v[st == "fail"]) - 2 * se[st == "fail"] > 0.05).all()
    rest = st == "unresolved"
    assert (
        (np.abs(v[rest]) + 2 * se[rest] > 0.05) & (np.abs(v[rest]) - 2 * se[rest] <= 0.05)
    ).all()


def test_resolve_factor():
    # inside the tolerance by 0.05: se must fall to 0.025, i.e. 4 times the data
    assert stats.resolve_factor([0.05], [0.05], 0.0, 0.10)[0] == pytest.approx(4.0)
    # outside by 0.1: se must fall below 0.05
    assert stats.resolve_factor([0.2], [0.1], 0.0, 0.10)[0] == pytest.approx(4.0)
    assert stats.resolve_factor([0.01], [0.001], 0.0, 0.10)[0] < 1  # already resolved
    assert np.isinf(stats.resolve_factor([0.1], [0.01], 0.0, 0.10)[0])
