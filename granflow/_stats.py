"""Statistics shared by the simulator's tests of a stage and the study's checks (no scipy).

One definition each: :func:`t_critical`, the two-sided 95 % quantile of Student's t;
:func:`chi2_upper`, the upper 95 % quantile of chi-square; :func:`drift_test`, a line
through block means with its AR(1)-corrected error; :func:`complex_step`, the linearised
series of a function of means (the error propagation of the profiles and of the study's
checks).
"""

import math

import numpy as np

#: two-sided 95 % quantiles of Student's t for 1..30 degrees of freedom (then 1.96)
_T975 = (12.71, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)  # fmt: skip


#: complex-step size h of :func:`complex_step` (any h this small is exact to rounding)
COMPLEX_STEP = 1e-30


def complex_step(fn, means: dict, series: dict):
    r"""The first-order change of ``fn`` about ``means`` at every sample of ``series``,
    :math:`\sum_j \partial_j f\,(A_{j,s} - \bar A_j)`, exactly by a complex step:
    :math:`\mathrm{Im}\,f(\bar A + i h (A_s - \bar A))/h`.

    ``means`` and ``series`` map the same names to the means and to the samples (arrays that
    broadcast against the means); ``fn`` takes such a dict (complex values) and returns a value
    or a dict of values, and the result has the same form.
    """
    pert = {k: means[k] + 1j * COMPLEX_STEP * (series[k] - means[k]) for k in series}
    out = fn(pert)
    if isinstance(out, dict):
        return {k: np.imag(v) / COMPLEX_STEP for k, v in out.items()}
    return np.imag(out) / COMPLEX_STEP


def t_critical(dof: int) -> float:
    """Two-sided 95 % quantile of Student's t with ``dof`` degrees of freedom (1.96 beyond
    30; NaN below 1, where no scatter can be estimated)."""
    dof = int(dof)
    if dof < 1:
        return float("nan")
    return _T975[dof - 1] if dof <= len(_T975) else 1.96


def chi2_upper(dof: int) -> float:
    """Upper 95 % quantile of chi-square with ``dof`` degrees of freedom (Wilson-Hilferty:
    within 1 % of the exact 5.991 at 2 degrees of freedom, better above; NaN below 1)."""
    k = int(dof)
    if k < 1:
        return float("nan")
    if k == 1:
        return 3.841  # exact; Wilson-Hilferty is 3 % off here
    c = 2.0 / (9.0 * k)
    return k * (1.0 - c + 1.6449 * math.sqrt(c)) ** 3


def drift_test(means: np.ndarray, centres: np.ndarray) -> dict:
    """Least-squares line through block means: the slope, its standard error and
    ``significant`` (|slope| / error above Student's 95 % quantile).

    The error comes from the scatter about the line (n - 2 degrees of freedom). Block means
    of a series whose correlation time is not short against the block are themselves
    correlated, which makes that error too small; the residuals' lag-1 correlation r (when
    positive) corrects for it as for an AR(1) series: the error is multiplied by
    sqrt((1 + r) / (1 - r)) and the degrees of freedom by (1 - r) / (1 + r) (the effective
    number of independent blocks)."""
    n = len(means)
    offset = centres - centres.mean()
    sxx = float((offset * offset).sum())
    slope = float((offset * (means - means.mean())).sum() / sxx)
    resid = means - means.mean() - slope * offset
    ss = float((resid * resid).sum())
    se = float(np.sqrt(ss / max(n - 2, 1) / sxx))
    r1 = float((resid[1:] * resid[:-1]).sum() / ss) if ss > 0 else 0.0
    r1 = min(max(r1, 0.0), 0.9)
    se *= np.sqrt((1.0 + r1) / (1.0 - r1))
    dof = max(1, int(round((n - 2) * (1.0 - r1) / (1.0 + r1))))
    z = slope / se if se > 0 else (0.0 if slope == 0 else float("inf"))
    return {"slope": slope, "slope_se": float(se), "z": float(z), "lag1": r1, "dof": dof,
            "significant": bool(abs(z) > t_critical(dof))}  # fmt: skip
