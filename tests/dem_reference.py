"""Slow, obvious references for the DEM tests (pure NumPy / Python, O(N^2))."""

import math

import numpy as np


def brute_force_pairs(x, y, radius, L_x, extra, n_flow):
    """All pairs i < j (not both wall disks) with centre distance < r_i + r_j + extra.

    Minimum image in x (period ``L_x``), no periodicity in y.
    """
    x = np.asarray(x)
    y = np.asarray(y)
    r = np.asarray(radius)
    n = len(x)
    out = set()
    for i in range(n):
        for j in range(i + 1, n):
            if i >= n_flow and j >= n_flow:
                continue
            dx = x[j] - x[i]
            dx -= L_x * round(dx / L_x)
            dy = y[j] - y[i]
            if math.hypot(dx, dy) < r[i] + r[j] + extra:
                out.add((i, j))
    return out


def restitution_theory(e_n):
    """Damping factor c with gamma_n = c sqrt(k_n m_eff), from the damped-oscillator solution."""
    le = math.log(e_n)
    return -2.0 * le / math.sqrt(math.pi**2 + le**2)
