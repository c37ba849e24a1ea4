r"""Standard error of a time mean of correlated data: the blocking method of Flyvbjerg &
Petersen, J. Chem. Phys. 91, 461 (1989).

For a series :math:`x_1..x_n` define at level 0 :math:`x^{(0)} = x` and at level :math:`k+1`
the pair means :math:`x^{(k+1)}_i = (x^{(k)}_{2i-1} + x^{(k)}_{2i})/2` (a trailing odd element is
dropped), :math:`n_{k+1} = \lfloor n_k/2 \rfloor`. At every level

.. math::

    \sigma_k^2 = \frac{c_0^{(k)}}{n_k - 1}, \qquad
    c_0^{(k)} = \frac{1}{n_k}\sum_i \big(x^{(k)}_i - \bar x\big)^2, \qquad
    \delta\sigma_k = \frac{\sigma_k}{\sqrt{2(n_k - 1)}}

is a lower bound of the variance of the mean that grows with :math:`k` until the blocks are longer
than the correlation time, where it stays on a plateau (FP89 Eqs. 26-28).

**Level choice** (``choose_level``): the first level :math:`k` at which the estimate stops
growing within its own error, :math:`\sigma_{k+1} \le \sigma_k + \delta\sigma_k`, among the
levels that keep at least :data:`MIN_BLOCKS` blocks; when the estimate grows at every such level
(too short a series) the last of them is used, which then under-estimates the error. The level
is chosen independently for every series.

PyPI's ``pyblock`` 0.6 (2020) was checked: its pandas interface fails on pandas 3
(``TypeError`` in ``pd_utils.reblock``), so the method is implemented here (vectorised over
columns, NumPy only).
"""

import numpy as np

#: fewest blocks a level may keep to be eligible
MIN_BLOCKS = 8


def blocking_levels(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocking estimates of the standard error of the mean of each column of ``x``.

    ``x`` has shape ``(n,)`` or ``(n, m)``. Returns ``(sigma, dsigma, nblocks)`` with shapes
    ``(L, m)``, ``(L, m)`` and ``(L,)``, one row per level ``0..L-1`` (levels with ``n_k >= 2``).
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    mean = x.mean(axis=0)
    sig, dsig, nb = [], [], []
    cur = x
    while cur.shape[0] >= 2:
        n = cur.shape[0]
        c0 = np.mean((cur - mean) ** 2, axis=0)
        s = np.sqrt(c0 / (n - 1))
        sig.append(s)
        dsig.append(s / np.sqrt(2.0 * (n - 1)))
        nb.append(n)
        m = n // 2
        cur = 0.5 * (cur[0 : 2 * m : 2] + cur[1 : 2 * m : 2])
    if not sig:
        nan = np.full((1, x.shape[1]), np.nan)
        return nan, nan, np.array([x.shape[0]])
    return np.array(sig), np.array(dsig), np.array(nb)


def choose_level(sigma: np.ndarray, dsigma: np.ndarray, nblocks: np.ndarray) -> np.ndarray:
    """Per column, the first eligible level where ``sigma[k+1] <= sigma[k] + dsigma[k]``."""
    eligible = np.flatnonzero(nblocks >= MIN_BLOCKS)
    if len(eligible) == 0:
        eligible = np.array([0])
    last = int(eligible[-1])
    m = sigma.shape[1]
    level = np.full(m, last, dtype=np.int64)
    done = np.zeros(m, dtype=bool)
    for k in eligible:
        if k + 1 >= sigma.shape[0]:
            break
        stop = ~done & (sigma[k + 1] <= sigma[k] + dsigma[k])
        level[stop] = k
        done |= stop
    return level


def block_se(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blocking standard error of the mean of each column of ``x``; returns ``(se, level)``.

    A column holding a NaN gets a NaN error; a series of one value gets NaN.
    """
    x = np.asarray(x, dtype=np.float64)
    squeeze = x.ndim == 1
    if squeeze:
        x = x[:, None]
    sigma, dsigma, nb = blocking_levels(x)
    level = choose_level(sigma, dsigma, nb)
    se = sigma[level, np.arange(x.shape[1])]
    if squeeze:
        return se[0], level[0]
    return se, level
