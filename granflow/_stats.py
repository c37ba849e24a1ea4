"""Quantiles shared by the simulator's tests of a stage and the study's checks (no scipy).

One definition each: :func:`t_critical`, the two-sided 95 % quantile of Student's t;
:func:`chi2_upper`, the upper 95 % quantile of chi-square.
"""

import math

#: two-sided 95 % quantiles of Student's t for 1..30 degrees of freedom (then 1.96)
_T975 = (12.71, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)  # fmt: skip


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
