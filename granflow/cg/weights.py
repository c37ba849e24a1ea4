r"""Coarse-graining weighting functions: Heaviside step (default), Lucy and Gaussian.

The weighting function of the paper, :math:`w(\vec x_p - \vec x)`, spans the whole periodic
length :math:`L_x` and depends on :math:`y` only:

.. math::

    w(\vec x_p - \vec x) = \frac{\phi_W(y_p - y)}{L_x}, \qquad \int \phi_W(u)\,du = 1,

so that :math:`\int w\,dA = 1` and :math:`\rho = \sum_p w_p m_p` is a mass per unit area.

**Meaning of W.** For every kernel ``W`` is the *full width of the support*: :math:`\phi_W(u) = 0`
for :math:`|u| > W/2`. With :math:`h = W/2` and :math:`s = |u|/h`:

``heaviside``
    :math:`\phi = 1/W` for :math:`|u| < h` (half of it at :math:`|u| = h`, so that the grid
    sum of a window that is a multiple of the grid spacing is exactly one);
    second moment :math:`\int u^2\phi\,du = W^2/12` (appendix B, :math:`D_y = W/\sqrt{12}`).
``lucy``
    Lucy's polynomial (Weinhart et al. 2012) with cutoff :math:`c = h`:
    :math:`\phi = \frac{5}{4h}(1 - 6s^2 + 8s^3 - 3s^4)`; second moment :math:`W^2/42`.
``gaussian``
    Gaussian of standard deviation :math:`\sigma = W/6`, truncated at :math:`3\sigma = h` (the
    cutoff of Weinhart et al. 2012) and renormalised by :math:`Z = \mathrm{erf}(3/\sqrt 2)`;
    second moment :math:`\sigma^2\,[1 - 6\,\varphi(3)/Z]` with :math:`\varphi` the standard normal
    density, i.e. :math:`\approx 0.9733\,\sigma^2`.

**Branch weight.** The contact weight of the paper's appendix A,

.. math::

    w^F_{pq} = \int_0^1 w(\vec x_p + s\,\vec l_{pq} - \vec x)\,ds
             = \frac{\Phi_W(y_q - y) - \Phi_W(y_p - y)}{L_x\,(y_q - y_p)},

is evaluated exactly through the kernel's cumulative distribution :math:`\Phi_W`; for the step it
is the fraction of the branch length inside the window divided by :math:`W L_x`. For a branch
with :math:`|l_y| < 10^{-9} W` (horizontal) the midpoint value :math:`\phi_W(\bar y - y)/L_x` is
used. :math:`w^S_{pq} = (w_p + w_q)/2`.

The scalar functions below are numba-compiled and are inlined into the kernels of
:mod:`granflow.cg.kernels`; the NumPy-facing helpers are for tests and documentation.
"""

import math

import numpy as np

from granflow._numba import jit

KERNELS = {"heaviside": 0, "lucy": 1, "gaussian": 2}

_SQRT2 = math.sqrt(2.0)
_ZG = math.erf(3.0 / _SQRT2)  # mass of the standard normal inside +-3 sigma
#: relative |l_y| / W below which a branch is treated as horizontal (midpoint rule)
FLAT_BRANCH = 1e-9


def kernel_code(kernel: str) -> int:
    """Integer code of a kernel name; raises ``ValueError`` naming the accepted names."""
    try:
        return KERNELS[kernel]
    except KeyError:
        raise ValueError(f"unknown kernel {kernel!r}: expected one of {sorted(KERNELS)}") from None


def second_moment(kernel: str, W: float) -> float:
    r"""Analytic :math:`\int u^2 \phi_W(u)\,du` (appendix B: :math:`D_y^2` of a uniform packing)."""
    code = kernel_code(kernel)
    if code == 0:
        return W * W / 12.0
    if code == 1:
        return W * W / 42.0
    sigma = W / 6.0
    dens3 = math.exp(-4.5) / math.sqrt(2.0 * math.pi)
    return sigma * sigma * (1.0 - 6.0 * dens3 / _ZG)


@jit
def _phi(u, W, code):
    """Normalised 1-D kernel of full support width W at offset u."""
    h = 0.5 * W
    a = abs(u)
    if a > h:
        return 0.0
    if code == 0:
        if a == h:
            return 0.5 / W
        return 1.0 / W
    if code == 1:
        s = a / h
        return 1.25 / h * (1.0 - s * s * (6.0 - s * (8.0 - 3.0 * s)))
    sigma = W / 6.0
    z = u / sigma
    return math.exp(-0.5 * z * z) / (sigma * math.sqrt(2.0 * math.pi) * _ZG)


@jit
def _cdf(u, W, code):
    """Cumulative distribution of :func:`_phi`: integral from -inf to u."""
    h = 0.5 * W
    if u <= -h:
        return 0.0
    if u >= h:
        return 1.0
    if code == 0:
        return (u + h) / W
    if code == 1:
        s = u / h
        a = abs(s)
        # integral_0^a (1 - 6 s^2 + 8 s^3 - 3 s^4) ds times 5/4, odd in s
        g = 1.25 * a * (1.0 - a * a * (2.0 - a * (2.0 - 0.6 * a)))
        return 0.5 + g if s >= 0.0 else 0.5 - g
    sigma = W / 6.0
    return 0.5 + 0.5 * math.erf(u / (sigma * _SQRT2)) / _ZG


@jit
def _branch(ua, ub, W, code):
    """Mean of the kernel along the segment of offsets [ua, ub] (exact, via the CDF)."""
    d = ub - ua
    if abs(d) < FLAT_BRANCH * W:
        return _phi(0.5 * (ua + ub), W, code)
    return (_cdf(ub, W, code) - _cdf(ua, W, code)) / d


def phi(u, W: float, kernel: str = "heaviside") -> np.ndarray:
    """The kernel :math:`\\phi_W(u)` on an array of offsets (NumPy helper)."""
    code = kernel_code(kernel)
    return np.array([_phi(float(x), float(W), code) for x in np.ravel(u)]).reshape(np.shape(u))


def branch_weight(ya: float, yb: float, y: float, W: float, kernel: str = "heaviside") -> float:
    """:math:`L_x w^F` of a branch from height ``ya`` to ``yb`` for the window centred at ``y``."""
    return float(_branch(ya - y, yb - y, float(W), kernel_code(kernel)))
