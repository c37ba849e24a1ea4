r"""Errors of the study's region-mean checks and the three-state rule that reads them.

**Errors from independent quantities.** A check is a function :math:`g` of region means
:math:`\bar A_j` (e.g. :math:`(\langle P^k\rangle - \langle\gamma^k\rangle)/\langle P^k\rangle`
over the bulk). Its error is never built from the point errors of the profiles:

* one run: the per-snapshot series of every region mean
  (:func:`granflow.study.series.region_series`) is combined into the per-snapshot series of
  :math:`g`, linearised about the time means,
  :math:`g_s = g(\bar A) + \sum_j \partial_j g\,(A_{j,s} - \bar A_j)` (exactly, by a complex
  step, :func:`combine` with :func:`granflow._stats.complex_step`), and :math:`g_s` is blocked
  over snapshots (Flyvbjerg-Petersen, :func:`granflow.cg.blocking.block_se`): the snapshots of
  one run are correlated, blocks longer than the correlation time are not;
* a seed ensemble (:func:`seed_mean_error`): the seeds are independent runs, so two
  estimates of the seed mean's error exist: the seed scatter :math:`s/\sqrt{n}` (n - 1
  degrees of freedom: with 3 seeds it is itself uncertain by about 50 %, so it is read with
  Student's quantile, 4.30) and the runs' pooled blocking errors :math:`\sigma_b =
  \sqrt{\sum_i \sigma_i^2}/n` (many blocks each: read with k = 2). The pooled one is the
  better estimate when the seeds scatter as the blocking errors say they should: the scatter
  is not significantly larger, :math:`s^2/(n\sigma_b^2) \le \chi^2_{0.95}(n-1)/(n-1)` (a
  scatter larger than that means the blocking errors miss a slow fluctuation, e.g. what each
  preparation left, and the scatter is used). ``se_source`` says which.

**Three states** (:func:`status`), with :math:`k` standard errors (:func:`k_sigma`:
:data:`K_SIGMA` = 2 for a run, whose blocking error has many degrees of freedom; Student's
95 % quantile for n - 1 degrees of freedom for a mean over n seeds, 4.30 for 3 seeds, since
the scatter of 3 values is itself uncertain by about 50 %) and :math:`\delta = |value -
target|`:
``pass`` when :math:`\delta + k\sigma \le` tolerance (inside the tolerance, and the error small
enough to tell), ``fail`` when :math:`\delta - k\sigma >` tolerance (outside it by more than
:math:`k\sigma`), ``unresolved`` otherwise, and whenever value or error is not finite.
``unresolved`` is never counted as passing.

**How much more data would resolve it** (:func:`resolve_factor`): the error that would decide
is :math:`\sigma^* = |\text{tolerance} - \delta|/k`; seeds add independent data, so
:math:`n^*/n = (\sigma/\sigma^*)^2`; production time :math:`T` helps as
:math:`T^*/T = (\sigma/\sigma^*)^{1/\alpha}` with :math:`\sigma \propto T^{-\alpha}` measured on
the run (:func:`series_error`: the blocking errors of the two halves of the series against the
whole, :math:`\alpha = \log_2(\sigma_{1/2}/\sigma)`; :math:`\alpha = 1/2` once the blocks are
longer than the correlation time).
"""

import numpy as np

from granflow._stats import chi2_upper, complex_step, t_critical
from granflow.cg.blocking import block_se

#: standard errors a check must clear: pass if |value - target| + K sigma <= tolerance
K_SIGMA = 2.0
STATES = ("pass", "fail", "unresolved")


def seed_mean_error(sd, se_pooled, n_seeds):
    """Error of a mean over ``n_seeds`` seeds from their standard deviation ``sd`` and the
    pooled blocking error ``se_pooled`` (module doc): ``(se, source)`` arrays, source
    ``"blocking"`` or ``"scatter"``; NaN and ``"none"`` below 2 seeds."""
    sd = np.asarray(sd, dtype=float)
    pooled = np.asarray(se_pooled, dtype=float)
    n = np.asarray(n_seeds, dtype=float)
    scatter = sd / np.sqrt(n)
    limit = np.array([chi2_upper(int(m) - 1) / (int(m) - 1) if m >= 2 else np.nan for m in n])
    with np.errstate(invalid="ignore", divide="ignore"):
        agrees = np.isfinite(pooled) & (pooled > 0) & (scatter**2 <= limit * pooled**2)
    se = np.where(n >= 2, np.where(agrees, pooled, scatter), np.nan)
    source = np.where(n >= 2, np.where(agrees, "blocking", "scatter"), "none").astype(object)
    return se, source


def k_sigma(n_seeds, seed_scatter) -> np.ndarray:
    """Standard errors a check must clear, per row: Student's 95 % quantile for
    ``n_seeds - 1`` degrees of freedom where the error is a scatter over ``n_seeds`` seeds
    (``seed_scatter`` true), :data:`K_SIGMA` elsewhere; NaN for a scatter of one seed."""
    n = np.atleast_1d(np.asarray(n_seeds))
    scatter = np.broadcast_to(np.asarray(seed_scatter, dtype=bool), n.shape)
    t = np.array(
        [t_critical(int(m) - 1) if s else K_SIGMA for m, s in zip(n, scatter, strict=True)]
    )
    return t


def status(value, se, target, tolerance, k=K_SIGMA) -> np.ndarray:
    """``pass``, ``fail`` or ``unresolved`` for each element (see the module doc)."""
    value, se = np.asarray(value, dtype=float), np.asarray(se, dtype=float)
    dev = np.abs(value - np.asarray(target, dtype=float))
    tol = np.asarray(tolerance, dtype=float)
    k = np.asarray(k, dtype=float)
    ok = np.isfinite(value) & np.isfinite(se) & (se >= 0) & np.isfinite(k)
    with np.errstate(invalid="ignore"):
        out = np.where(ok & (dev + k * se <= tol), "pass", "unresolved")
        out = np.where(ok & (dev - k * se > tol), "fail", out)
    return out.astype(object)


def resolve_factor(value, se, target, tolerance, k=K_SIGMA) -> np.ndarray:
    """``(se / se_needed)^2``: how many times the independent data (seeds; production time
    when alpha = 1/2) must grow for the check to leave ``unresolved``; 1 or less where it is
    resolved, inf where the value sits on the tolerance."""
    value, se = np.asarray(value, dtype=float), np.asarray(se, dtype=float)
    dev = np.abs(value - np.asarray(target, dtype=float))
    need = np.abs(np.asarray(tolerance, dtype=float) - dev) / np.asarray(k, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(need > 0, (se / need) ** 2, np.inf)


def combine(fn, series: dict) -> tuple[float, np.ndarray]:
    """Value ``fn(means)`` and its linearised per-snapshot series (time mean = the value).

    ``series`` maps names to 1D arrays of equal length (one value per snapshot); ``fn`` takes a
    dict of scalars (real or complex) and returns a scalar.
    """
    means = {k: float(np.mean(v)) for k, v in series.items()}
    value = float(np.real(fn(means)))
    arrays = {k: np.asarray(v, float) for k, v in series.items()}
    return value, value + complex_step(fn, means, arrays)


def series_error(x) -> tuple[float, float]:
    """Blocking error of the mean of ``x`` and the exponent ``alpha`` of se ~ T^-alpha
    (from the two halves; NaN if the series is too short or has no scatter)."""
    x = np.asarray(x, dtype=float)
    se = float(block_se(x)[0]) if len(x) >= 2 else np.nan
    half = len(x) // 2
    if half < 16 or not np.isfinite(se) or se <= 0:
        return se, np.nan
    se_half = 0.5 * (float(block_se(x[:half])[0]) + float(block_se(x[half : 2 * half])[0]))
    return se, float(np.log2(se_half / se)) if se_half > 0 else np.nan
