"""Geometry of the periodic cell: the minimum image along x.

Contract: :func:`_min_image` maps a separation ``dx`` along the periodic x axis (period ``L``,
``half = L / 2``, ``|dx| < L``) to the one of smallest magnitude; inlined into the kernels of
:mod:`granflow.dem.contact`, :mod:`granflow.dem.neighbours`, :mod:`granflow.dem.wall`,
:mod:`granflow.dem.integrate` and :mod:`granflow.dem.diagnostics`. Nothing else lives here.
"""

from granflow._numba import jit


@jit(inline="always")
def _min_image(dx, L, half):
    """Minimum image of a separation along the periodic x axis (|dx| < L assumed)."""
    if dx > half:
        return dx - L
    if dx < -half:
        return dx + L
    return dx
