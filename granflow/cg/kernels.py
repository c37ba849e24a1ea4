r"""Private numba kernels of the coarse graining (see :mod:`granflow.cg.fields` for the physics).

Every kernel takes the arrays of a run as one :class:`granflow.rundir.RunArrays` (contiguous
arrays of all snapshots concatenated, CSR offsets ``poff``/``coff``; a new per-disk or
per-contact quantity is a new field of it, not a new argument), loops in parallel over
snapshots and writes per-snapshot sums into a preallocated output ``out[s, k, j]`` (snapshot
``s``, grid point :math:`y_k = y_0 + k\,\Delta y`, quantity ``j``).
Each disk or contact visits only the grid points inside its support
(:math:`|y_k - y_p| \le W/2`, or the branch's y-range widened by :math:`W/2`), so the cost is
linear in (particles + contacts) x snapshots x (W / dy).

Both dimensions run through the same kernels: ``dim3`` adds the z terms (columns after the 2D
ones, :func:`columns`), a 2D run is the plane z = 0 and computes none of them; ``inv_a`` is
1/L_x in 2D, 1/(L_x L_z) in 3D.

Only flowing disks (``kind`` 0) enter the particle sums; contacts enter the contact sums unless
both disks are wall disks.
"""

import math

import numpy as np
from numba import prange

from granflow._numba import jit, pjit
from granflow.cg.weights import _branch, _phi

# column layout of the per-snapshot sums; a 3D run has the 2D columns at the same places and
# the z columns after them (a 2D run computes none of these)
P1 = ("m0", "area", "px", "py", "m1", "m2")  # particle sums, pass 1 ("area": 3D the volume)
C1 = ("Tc_xx", "Tc_xy", "Tc_yx", "Tc_yy", "Tcs_xx", "Tcs_xy", "Tcs_yx", "Tcs_yy")
P2 = ("Kxx", "Kxy", "Kyy", "qk_x", "qk_y")  # particle sums, pass 2
C2 = ("qc_x", "qc_y", "gamma_k")  # contact sums, pass 2
E1 = ("D_n", "D_t", "D_slip", "E_n", "E_t")  # contact energy sums (optional columns)
P1_Z = ("pz",)
C1_Z = ("Tc_xz", "Tc_yz", "Tc_zx", "Tc_zy", "Tc_zz", "Tcs_xz", "Tcs_yz", "Tcs_zx", "Tcs_zy",
        "Tcs_zz")  # fmt: skip
P2_Z = ("Kxz", "Kyz", "Kzz", "qk_z")
C2_Z = ("qc_z",)


def columns(dimension: int) -> tuple:
    """The column names (P1, C1, P2, C2) of the kernels' outputs for a run of ``dimension``."""
    if dimension == 3:
        return P1 + P1_Z, C1 + C1_Z, P2 + P2_Z, C2 + C2_Z
    return P1, C1, P2, C2


METHODS = {"babic": 0, "artoni": 1}


@jit
def _krange(lo, hi, y0, dy, ny):
    """Inclusive grid-index range covering [lo, hi], one point of margin, clipped."""
    k0 = int(math.floor((lo - y0) / dy)) - 1
    k1 = int(math.ceil((hi - y0) / dy)) + 1
    if k0 < 0:
        k0 = 0
    if k1 > ny - 1:
        k1 = ny - 1
    return k0, k1


@jit
def _interp(g, y0, dy, yp):
    """Linear interpolation of the grid profile g at yp, constant beyond the ends."""
    n = g.shape[0]
    u = (yp - y0) / dy
    if u <= 0.0:
        return g[0]
    if u >= n - 1:
        return g[n - 1]
    k = int(math.floor(u))
    a = u - k
    return (1.0 - a) * g[k] + a * g[k + 1]


@jit
def _disk_support(yp, y0, dy, ny, W, code, inv_a, kb, wb):
    """Grid points where w_p > 0: indices into kb[:n], weights w_p into wb[:n]; returns n."""
    h = 0.5 * W
    k0, k1 = _krange(yp - h, yp + h, y0, dy, ny)
    n = 0
    for k in range(k0, k1 + 1):
        w = _phi(yp - (y0 + k * dy), W, code) * inv_a
        if w != 0.0:
            kb[n] = k
            wb[n] = w
            n += 1
    return n


@jit
def _branch_support(ya, yb, y0, dy, ny, W, code, inv_a, kb, wfb, wsb):
    """Grid points where w^F or w^S of the branch [ya, yb] is > 0 (as _disk_support)."""
    h = 0.5 * W
    k0, k1 = _krange(min(ya, yb) - h, max(ya, yb) + h, y0, dy, ny)
    n = 0
    for k in range(k0, k1 + 1):
        yk = y0 + k * dy
        wf = _branch(ya - yk, yb - yk, W, code) * inv_a
        ws = 0.5 * (_phi(ya - yk, W, code) + _phi(yb - yk, W, code)) * inv_a
        if wf != 0.0 or ws != 0.0:
            kb[n] = k
            wfb[n] = wf
            wsb[n] = ws
            n += 1
    return n


def buffer_size(ly, W: float, dy: float) -> int:
    """Length of the per-snapshot support buffers: the widest branch's support plus margin."""
    longest = float(abs(ly).max()) if len(ly) else 0.0
    return int(math.ceil((W + longest) / dy)) + 6


@pjit
def _pass1(arrays, energy, y0, dy, W, code, inv_a, nbuf, dim3, outp, outc, oute):
    """Pass 1: mass, area, momentum, first/second moments; contact stresses with w^F and w^S;
    the contacts' energy terms (``energy``, a :class:`granflow.rundir.ContactEnergy` aligned
    with the contact rows) with w^S into ``oute`` (columns :data:`E1`) unless it has no
    columns (a run without them). ``dim3``: spheres (volume 4/3 pi r^3) and the z columns."""
    a = arrays
    poff, kind, y, vx, vy, radius, mass = a.poff, a.kind, a.y, a.vx, a.vy, a.radius, a.mass
    coff, cp, cq, fx, fy, lx, ly = a.coff, a.cp, a.cq, a.fx, a.fy, a.lx, a.ly
    vz, fz, lz = a.vz, a.fz, a.lz
    S = poff.shape[0] - 1
    ny = outp.shape[1]
    for s in prange(S):
        kb = np.empty(nbuf, dtype=np.int64)
        wb = np.empty(nbuf)
        wsb = np.empty(nbuf)
        for i in range(poff[s], poff[s + 1]):
            if kind[i] != 0:
                continue
            m = mass[i]
            a = math.pi * radius[i] * radius[i]
            if dim3:
                a = 4.0 / 3.0 * a * radius[i]
            for j in range(_disk_support(y[i], y0, dy, ny, W, code, inv_a, kb, wb)):
                k = kb[j]
                u = y[i] - (y0 + k * dy)
                wm = wb[j] * m
                outp[s, k, 0] += wm
                outp[s, k, 1] += wb[j] * a
                outp[s, k, 2] += wm * vx[i]
                outp[s, k, 3] += wm * vy[i]
                outp[s, k, 4] += wm * u
                outp[s, k, 5] += wm * u * u
                if dim3:
                    outp[s, k, 6] += wm * vz[i]
        for c in range(coff[s], coff[s + 1]):
            if kind[cp[c]] != 0 and kind[cq[c]] != 0:
                continue
            ya = y[cp[c]]
            d = (lx[c] * fx[c], lx[c] * fy[c], ly[c] * fx[c], ly[c] * fy[c])
            n = _branch_support(ya, ya + ly[c], y0, dy, ny, W, code, inv_a, kb, wb, wsb)
            for j in range(n):
                k = kb[j]
                for r in range(4):
                    outc[s, k, r] += wb[j] * d[r]
                    outc[s, k, 4 + r] += wsb[j] * d[r]
            if dim3:
                d3 = (lx[c] * fz[c], ly[c] * fz[c], lz[c] * fx[c], lz[c] * fy[c], lz[c] * fz[c])
                for j in range(n):
                    k = kb[j]
                    for r in range(5):
                        outc[s, k, 8 + r] += wb[j] * d3[r]
                        outc[s, k, 13 + r] += wsb[j] * d3[r]
            if oute.shape[2] == 0:
                continue
            e = (energy.power_n[c], energy.power_t[c], energy.power_slip[c],
                 energy.energy_n[c], energy.energy_t[c])  # fmt: skip
            for j in range(n):
                for r in range(5):
                    oute[s, kb[j], r] += wsb[j] * e[r]


@pjit
def _pass2(arrays, y0, dy, W, code, inv_a, nbuf, vbx, vby, vbz, method, dim3, outp, outc):
    """Pass 2: fluctuation sums against the pass-1 profile (vbx, vby, vbz on the grid; vbz
    unused unless ``dim3``).

    method 0 (babic): v~ = v - vbar(y_k); method 1 (artoni): v~ = v - vbar(y_p) (interpolated).
    """
    a = arrays
    poff, kind, y, vx, vy, mass = a.poff, a.kind, a.y, a.vx, a.vy, a.mass
    coff, cp, cq, fx, fy, lx, ly = a.coff, a.cp, a.cq, a.fx, a.fy, a.lx, a.ly
    vz, fz, lz = a.vz, a.fz, a.lz
    S = poff.shape[0] - 1
    ny = outp.shape[1]
    for s in prange(S):
        kb = np.empty(nbuf, dtype=np.int64)
        wb = np.empty(nbuf)
        wsb = np.empty(nbuf)
        for i in range(poff[s], poff[s + 1]):
            if kind[i] != 0:
                continue
            ux = vx[i] - _interp(vbx, y0, dy, y[i])
            uy = vy[i] - _interp(vby, y0, dy, y[i])
            uz = vz[i] - _interp(vbz, y0, dy, y[i]) if dim3 else 0.0
            for j in range(_disk_support(y[i], y0, dy, ny, W, code, inv_a, kb, wb)):
                k = kb[j]
                if method == 0:
                    ux = vx[i] - vbx[k]
                    uy = vy[i] - vby[k]
                    if dim3:
                        uz = vz[i] - vbz[k]
                wm = wb[j] * mass[i]
                e = ux * ux + uy * uy
                if dim3:
                    e += uz * uz
                outp[s, k, 0] += wm * ux * ux
                outp[s, k, 1] += wm * ux * uy
                outp[s, k, 2] += wm * uy * uy
                outp[s, k, 3] -= 0.5 * wm * e * ux
                outp[s, k, 4] -= 0.5 * wm * e * uy
                if dim3:
                    outp[s, k, 5] += wm * ux * uz
                    outp[s, k, 6] += wm * uy * uz
                    outp[s, k, 7] += wm * uz * uz
                    outp[s, k, 8] -= 0.5 * wm * e * uz
        for c in range(coff[s], coff[s + 1]):
            p = cp[c]
            q = cq[c]
            if kind[p] != 0 and kind[q] != 0:
                continue
            upx = vx[p] - _interp(vbx, y0, dy, y[p])
            upy = vy[p] - _interp(vby, y0, dy, y[p])
            uqx = vx[q] - _interp(vbx, y0, dy, y[q])
            uqy = vy[q] - _interp(vby, y0, dy, y[q])
            upz = 0.0
            uqz = 0.0
            if dim3:
                upz = vz[p] - _interp(vbz, y0, dy, y[p])
                uqz = vz[q] - _interp(vbz, y0, dy, y[q])
            n = _branch_support(y[p], y[p] + ly[c], y0, dy, ny, W, code, inv_a, kb, wb, wsb)
            for j in range(n):
                k = kb[j]
                if method == 0:
                    upx = vx[p] - vbx[k]
                    upy = vy[p] - vby[k]
                    uqx = vx[q] - vbx[k]
                    uqy = vy[q] - vby[k]
                    if dim3:
                        upz = vz[p] - vbz[k]
                        uqz = vz[q] - vbz[k]
                fs = fx[c] * (upx + uqx) + fy[c] * (upy + uqy)
                fd = fx[c] * (upx - uqx) + fy[c] * (upy - uqy)
                if dim3:
                    fs += fz[c] * (upz + uqz)
                    fd += fz[c] * (upz - uqz)
                outc[s, k, 0] += 0.5 * wb[j] * fs * lx[c]
                outc[s, k, 1] += 0.5 * wb[j] * fs * ly[c]
                outc[s, k, 2] -= wsb[j] * fd
                if dim3:
                    outc[s, k, 3] += 0.5 * wb[j] * fs * lz[c]


@pjit
def _layering(arrays, y0, dy, ny, half, out):
    """Per snapshot: chord-length sum on lines (col 0), disk-slab area of width 2*half (col 1)."""
    poff, kind, y, radius = arrays.poff, arrays.kind, arrays.y, arrays.radius
    S = poff.shape[0] - 1
    for s in prange(S):
        for i in range(poff[s], poff[s + 1]):
            if kind[i] != 0:
                continue
            r = radius[i]
            yp = y[i]
            k0, k1 = _krange(yp - r - half, yp + r + half, y0, dy, ny)
            for k in range(k0, k1 + 1):
                u = y0 + k * dy - yp
                if abs(u) < r:
                    out[s, k, 0] += 2.0 * math.sqrt(r * r - u * u)
                a = _below(u + half, r) - _below(u - half, r)
                if a > 0.0:
                    out[s, k, 1] += a


@jit
def _below(u, r):
    """Area of the part of a disk of radius r below the line at height u above its centre."""
    if u <= -r:
        return 0.0
    if u >= r:
        return math.pi * r * r
    return r * r * math.acos(-u / r) + u * math.sqrt(r * r - u * u)


def zeros(S: int, ny: int, ncol: int) -> np.ndarray:
    """Preallocated, zeroed output array for a kernel."""
    return np.zeros((S, ny, ncol), dtype=np.float64)
