"""Numba kernels of the DEM: neighbour list, contact forces, velocity Verlet, wall, diagnostics.

All kernels are private (``_name``), take contiguous float64/int32 arrays and scalars, and write
into preallocated outputs; :mod:`granflow.dem.state` allocates and calls them.

Data layout
-----------
Disks are stored in one set of arrays, flowing disks first (``0 <= i < nf``), then the bottom
wall (``nf <= i < it0``), then the top wall (``it0 <= i < n``). The index is the disk id.

Neighbour list: a Verlet half list in CSR form: the entries ``k`` of row ``i`` are
``rstart[i] <= k < rstart[i+1]``, with ``nbr[k] = j > i`` a disk whose centre is closer than
``r_i + r_j + skin`` (wall-wall pairs are left out; at most ``W`` per row); entry ``k`` carries
the tangential spring ``hist[k]``, the normal damping ``gn[k]`` of the pair and, after each
force evaluation, the force on ``i`` by ``j`` (``pfx[k], pfy[k]``) and its tangential component
``pft[k]``. The transposed incidence ``tidx[a], tstart[j] <= a < tstart[j+1]`` lists the
entries where ``j`` is the second disk, in increasing ``k``. The list is rebuilt from a cell list
when any disk moved more than ``skin/2`` since the last build; the tangential history is carried
over by looking the pair up in the old row.

Forces are computed per entry in a ``prange`` over rows, then gathered per disk in a ``prange``
over disks in the fixed order (own row, then transposed list): no races, and the floating-point
sums do not depend on the number of threads, so runs are bit-identical for any ``threads``.

One step (velocity Verlet, forces from positions and half-step velocities, as in LAMMPS):
``v += F dt/2m; x += v dt`` (walls moved), list rebuilt if needed, pair forces, gather,
``v += F dt/2m``. Between kernel calls the state is ``x_n, v_n, F_n``. The final half kick of a
step and the first half kick and drift of the next are fused into one pass over the disks when
no diagnostics are due in between; the floating-point operations are the same either way, so the
result does not depend on how the steps are split into calls.
"""

import math

import numpy as np
from numba import prange

from granflow._numba import jit, pjit

# status codes returned by _advance
OK = 0
ERR_NAN = 1
ERR_OVERLAP = 2
ERR_ROW_OVERFLOW = 3
ERR_EXTENT = 4

# indices into the float64 parameter vector ``par``
P_DT = 0
P_LX = 1
P_KN = 2
P_KT = 3
P_GT = 4
P_MU = 5
P_P0 = 6
P_KH = 7  # L_x / g_p
P_VTOP = 8
P_SKIN = 9
P_VCOMP = 10  # prescribed dH/dt (mode 1)
P_CELL = 11  # cell size >= 2 r_max + skin
P_GNC = 12  # gamma_n = GNC * sqrt(k_n m_eff)
P_OVLIM = 13  # blow-up: overlap > OVLIM * min(r_i, r_j)
P_GP = 14  # g_p (mode 2)
P_STAB = 15  # mode 2: g_eff >= STAB k_n dt <n_c> - <Gamma>
P_NAVGR = 16  # mode 2: relaxation factor of the running average of n_c per step
NPAR = 17

# indices into the float64 wall state ``wall``
W_H = 0
W_SHIFT = 1
W_VH = 2
W_PW = 3
W_FSHEAR = 4
W_NAVG = 5  # running average of the number of top-wall contacts
W_GAVG = 6  # running average of Gamma (summed gamma_n n_y^2 of the top-wall contacts)
NWALL = 7

# indices into the int64 counters ``ctr``
C_STEP = 0
C_BUILDS = 1
C_ERRSTEP = 2
NCTR = 3

# timeseries columns written by _sample
TS_COLUMNS = ("step", "t", "H", "P_w", "ke_trans", "ke_rot", "n_contacts", "F_shear_top")


def damping_coefficient_factor(e_n: float) -> float:
    """``c`` in ``gamma_n = c sqrt(k_n m_eff)`` giving restitution ``e_n`` (0 for ``e_n = 1``)."""
    if e_n >= 1.0:
        return 0.0
    le = math.log(e_n)
    return -2.0 * le / math.sqrt(math.pi**2 + le * le)


# ----------------------------------------------------------------------------- neighbour list


@jit(inline="always")
def _min_image(dx, L, half):
    """Minimum image of a separation along the periodic x axis (|dx| < L assumed)."""
    if dx > half:
        return dx - L
    if dx < -half:
        return dx + L
    return dx


@jit
def _cell_list(x, y, par, n):
    """Counting sort of disks into cells; returns (cstart, citems, ncx, ncy, wx, ymin, ok)."""
    L = par[P_LX]
    c = par[P_CELL]
    ymin = 1e300
    ymax = -1e300
    for i in range(n):
        if y[i] < ymin:
            ymin = y[i]
        if y[i] > ymax:
            ymax = y[i]
    ok = True
    if not (ymax - ymin < 1e6):
        ok = False
        ymin = 0.0
        ymax = 1.0
    ncx = max(1, int(L / c))
    wx = L / ncx
    ncy = int((ymax - ymin) / c) + 1
    ncell = ncx * ncy
    cell = np.empty(n, np.int64)
    cstart = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        cx = int(x[i] / wx)
        if cx >= ncx:
            cx = ncx - 1
        elif cx < 0:
            cx = 0
        cy = int((y[i] - ymin) / c)
        if cy >= ncy:
            cy = ncy - 1
        elif cy < 0:
            cy = 0
        k = cy * ncx + cx
        cell[i] = k
        cstart[k + 1] += 1
    for k in range(ncell):
        cstart[k + 1] += cstart[k]
    fill = cstart[:-1].copy()
    citems = np.empty(n, np.int64)
    for i in range(n):
        k = cell[i]
        citems[fill[k]] = i
        fill[k] += 1
    return cstart, citems, cell, ncx, ncy, wx, ymin, ok


@pjit
def _rebuild(x, y, rad, mass, nf, par, W, rstart, nbr, hist, gn, tstart, tidx, xref, yref):
    """Rebuild the half list (history carried over) and its transpose; return a status code."""
    n = x.shape[0]
    cap = nbr.shape[0]
    L = par[P_LX]
    half = 0.5 * L
    skin = par[P_SKIN]
    gnc = par[P_GNC]
    kn = par[P_KN]
    cstart, citems, cell, ncx, ncy, wx, ymin, ok = _cell_list(x, y, par, n)
    if not ok:
        return ERR_EXTENT
    tmp = np.empty(n * W, np.int32)
    tc = np.empty(n, np.int64)
    nover = 0
    for i in prange(n):
        c = 0
        if i < nf:
            k0 = cell[i]
            cy0 = k0 // ncx
            cx0 = k0 - cy0 * ncx
            xi = x[i]
            yi = y[i]
            ri = rad[i]
            for ddy in range(-1, 2):
                cy = cy0 + ddy
                if cy < 0 or cy >= ncy:
                    continue
                for ddx in range(-1, 2):
                    cx = cx0 + ddx
                    if cx < 0:
                        cx += ncx
                    elif cx >= ncx:
                        cx -= ncx
                    kc = cy * ncx + cx
                    for a in range(cstart[kc], cstart[kc + 1]):
                        j = citems[a]
                        if j <= i:
                            continue
                        dx = _min_image(x[j] - xi, L, half)
                        dy = y[j] - yi
                        rc = ri + rad[j] + skin
                        if dx * dx + dy * dy < rc * rc:
                            if c < W:
                                tmp[i * W + c] = j
                            c += 1
        if c > W:
            nover += 1
            c = W
        tc[i] = c
    if nover > 0:
        return ERR_ROW_OVERFLOW
    m = 0
    for i in range(n):
        m += tc[i]
    if m > cap:
        return ERR_ROW_OVERFLOW
    old_start = rstart.copy()
    old_m = old_start[n]
    old_nbr = nbr[:old_m].copy()
    old_hist = hist[:old_m].copy()
    rstart[0] = 0
    for i in range(n):
        rstart[i + 1] = rstart[i] + tc[i]
    for i in prange(n):
        mi = mass[i]
        o0 = old_start[i]
        o1 = old_start[i + 1]
        for s in range(tc[i]):
            k = rstart[i] + s
            j = tmp[i * W + s]
            nbr[k] = j
            h = 0.0
            for ko in range(o0, o1):
                if old_nbr[ko] == j:
                    h = old_hist[ko]
                    break
            hist[k] = h
            if j >= nf:
                meff = mi
            else:
                mj = mass[j]
                meff = mi * mj / (mi + mj)
            gn[k] = gnc * math.sqrt(kn * meff)
    # transpose: counting sort of the entries by their second disk, in increasing k
    for i in range(n + 1):
        tstart[i] = 0
    for k in range(m):
        tstart[nbr[k] + 1] += 1
    for i in range(n):
        tstart[i + 1] += tstart[i]
    fill = tstart[:n].copy()
    for k in range(m):
        j = nbr[k]
        tidx[fill[j]] = k
        fill[j] += 1
    for i in range(n):
        xref[i] = x[i]
        yref[i] = y[i]
    return OK


# ----------------------------------------------------------------------------- forces


@pjit
def _pair_forces(x, y, vx, vy, om, rad, par, rstart, nbr, hist, gn, pfx, pfy, pft):
    """Contact force of every list entry (force ON i BY j); updates the tangential history.

    Returns the number of contacts whose overlap exceeds ``OVLIM * min(r_i, r_j)``.
    """
    n = x.shape[0]
    L = par[P_LX]
    half = 0.5 * L
    dt = par[P_DT]
    kn = par[P_KN]
    kt = par[P_KT]
    gt = par[P_GT]
    mu = par[P_MU]
    ovlim = par[P_OVLIM]
    nbad = 0
    for i in prange(n):
        xi = x[i]
        yi = y[i]
        vxi = vx[i]
        vyi = vy[i]
        ri = rad[i]
        wri = om[i] * ri
        for k in range(rstart[i], rstart[i + 1]):
            j = nbr[k]
            dx = _min_image(x[j] - xi, L, half)
            dy = y[j] - yi
            rj = rad[j]
            rs = ri + rj
            r2 = dx * dx + dy * dy
            if r2 >= rs * rs:
                pfx[k] = 0.0
                pfy[k] = 0.0
                pft[k] = 0.0
                hist[k] = 0.0
                continue
            d = math.sqrt(r2)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            delta = rs - d
            if delta > ovlim * min(ri, rj):
                nbad += 1
            vrx = vxi - vx[j]
            vry = vyi - vy[j]
            vn = vrx * nx + vry * ny
            vt = vry * nx - vrx * ny + wri + om[j] * rj
            fn = kn * delta + gn[k] * vn
            xi_t = hist[k] + vt * dt
            ft = -kt * xi_t - gt * vt
            lim = mu * abs(fn)
            if abs(ft) > lim:
                ft = math.copysign(lim, ft)
                if kt > 0.0:
                    xi_t = -(ft + gt * vt) / kt
                else:
                    xi_t = 0.0
            hist[k] = xi_t
            pfx[k] = -fn * nx - ft * ny
            pfy[k] = -fn * ny + ft * nx
            pft[k] = ft
    return nbad


@jit(inline="always")
def _gather_one(i, rstart, tstart, tidx, pfx, pfy, pft):
    """Total force and tangential-force sum on disk ``i`` (fixed summation order)."""
    sx = 0.0
    sy = 0.0
    st = 0.0
    for k in range(rstart[i], rstart[i + 1]):
        sx += pfx[k]
        sy += pfy[k]
        st += pft[k]
    for a in range(tstart[i], tstart[i + 1]):
        k = tidx[a]
        sx -= pfx[k]
        sy -= pfy[k]
        st += pft[k]
    return sx, sy, st


@jit
def _top_forces(it0, n, rstart, tstart, tidx, gn, pfx, pfy, pft):
    """Force by the grains ON the top wall (sum over its disks), its number of contacts, and
    ``Gamma``, the sum over them of ``gamma_n n_y^2`` (``n_y^2`` from the force direction)."""
    sx = 0.0
    sy = 0.0
    nc = 0
    gam = 0.0
    for i in range(it0, n):
        fx, fy, _st = _gather_one(i, rstart, tstart, tidx, pfx, pfy, pft)
        sx += fx
        sy += fy
        for a in range(tstart[i], tstart[i + 1]):
            k = tidx[a]
            f2 = pfx[k] * pfx[k] + pfy[k] * pfy[k]
            if f2 > 0.0:
                nc += 1
                gam += gn[k] * pfy[k] * pfy[k] / f2
    return sx, sy, nc, gam


@jit
def _wall_update(fxw, fyw, nc, gam, wall, par, mode):
    """Record P_w and the shear force, then move the top wall over one step.

    ``mode`` 0: the paper's law ``dH/dt = (P_w - P0) L_x / g_p`` (explicit Euler; stable for
    the paper's g_p).
    ``mode`` 1: prescribed ``dH/dt = VCOMP``.
    ``mode`` 2 (preparation, small g_p): the same law, stabilised in two ways that keep the
    time-averaged fixed point <P_w> = P0. (a) P_w contains the dashpots of the wall contacts,
    ``-Gamma v_H / L_x``; explicitly that feedback diverges once ``Gamma > g_p`` (already for a
    few contacts when g_p ~ 100), so it is taken implicitly, as an increment:
    ``v_H' (g + Gamma) = (P_w - P0) L_x + Gamma v_H`` (the Gamma terms sum to a boundary term
    over time). (b) Explicit Euler for H against the wall-contact stiffness ``n_c k_n / L_x`` is
    stable while ``n_c k_n dt < 2 (g + Gamma)``, so ``g = max(g_p, STAB k_n dt <n_c> -
    <Gamma>)`` with running averages ``<.>`` (factor NAVGR per step). For e_n = 0.5,
    gamma_n ~ 100 >> k_n dt = 10 and the bound never binds; it matters for e_n close to 1.
    """
    L = par[P_LX]
    dt = par[P_DT]
    pw = fyw / L
    wall[W_PW] = pw
    wall[W_FSHEAR] = fxw
    navg = wall[W_NAVG] + (nc - wall[W_NAVG]) * par[P_NAVGR]
    wall[W_NAVG] = navg
    gavg = wall[W_GAVG] + (gam - wall[W_GAVG]) * par[P_NAVGR]
    wall[W_GAVG] = gavg
    if mode == 0:
        vh = (pw - par[P_P0]) * par[P_KH]
    elif mode == 1:
        vh = par[P_VCOMP]
    else:
        g = max(par[P_GP], par[P_STAB] * par[P_KN] * dt * navg - gavg)
        vh = ((pw - par[P_P0]) * L + gam * wall[W_VH]) / (g + gam)
    wall[W_VH] = vh
    wall[W_H] = wall[W_H] + vh * dt
    sh = wall[W_SHIFT] + par[P_VTOP] * dt
    if sh >= L:
        sh -= L
    elif sh < 0.0:
        sh += L
    wall[W_SHIFT] = sh


@jit(inline="always")
def _kick_drift_one(i, nf, it0, x, y, vx, vy, om, fx, fy, tq, inv_m, inv_I, x0top, wall, par):
    """First half kick and drift of disk ``i`` (walls: prescribed); 1 if it needs a rebuild."""
    dt = par[P_DT]
    h = 0.5 * dt
    L = par[P_LX]
    if i < nf:
        vx[i] = vx[i] + h * inv_m[i] * fx[i]
        vy[i] = vy[i] + h * inv_m[i] * fy[i]
        om[i] = om[i] + h * inv_I[i] * tq[i]
        xn = x[i] + dt * vx[i]
        if xn >= L:
            xn -= L
        elif xn < 0.0:
            xn += L
        x[i] = xn
        y[i] = y[i] + dt * vy[i]
    elif i >= it0:
        xn = x0top[i - it0] + wall[W_SHIFT]
        if xn >= L:
            xn -= L
        x[i] = xn
        y[i] = wall[W_H]
        vx[i] = par[P_VTOP]
        vy[i] = wall[W_VH]
        om[i] = 0.0
    return 0


@jit(inline="always")
def _moved(i, x, y, xref, yref, par):
    """1 if disk ``i`` moved more than skin/2 since the last build, 2 if not finite."""
    L = par[P_LX]
    if not (abs(x[i]) < 1e12 and abs(y[i]) < 1e12):
        return 2
    dx = x[i] - xref[i]
    if dx > 0.5 * L:
        dx -= L
    elif dx < -0.5 * L:
        dx += L
    dy = y[i] - yref[i]
    lim = 0.5 * par[P_SKIN]
    if dx * dx + dy * dy > lim * lim:
        return 1
    return 0


@pjit
def _kick_drift(nf, it0, x, y, vx, vy, om, fx, fy, tq, inv_m, inv_I, x0top, wall, par, xref, yref):
    """Half kick + drift of every disk; returns (disks beyond skin/2, non-finite disks)."""
    n = x.shape[0]
    nmove = 0
    nnan = 0
    for i in prange(n):
        _kick_drift_one(i, nf, it0, x, y, vx, vy, om, fx, fy, tq, inv_m, inv_I, x0top, wall, par)
        m = _moved(i, x, y, xref, yref, par)
        if m == 1:
            nmove += 1
        elif m == 2:
            nnan += 1
    return nmove, nnan


@pjit
def _gather_kick(
    nf, vx, vy, om, fx, fy, tq, rad, inv_m, inv_I, par, rstart, tstart, tidx, pfx, pfy, pft
):
    """Gather the forces on every disk and apply the second half kick to the flowing ones."""
    n = vx.shape[0]
    h = 0.5 * par[P_DT]
    for i in prange(n):
        sx, sy, st = _gather_one(i, rstart, tstart, tidx, pfx, pfy, pft)
        fx[i] = sx
        fy[i] = sy
        tq[i] = rad[i] * st
        if i < nf:
            vx[i] = vx[i] + h * inv_m[i] * fx[i]
            vy[i] = vy[i] + h * inv_m[i] * fy[i]
            om[i] = om[i] + h * inv_I[i] * tq[i]


@pjit
def _gather_kick_drift(
    nf, it0, x, y, vx, vy, om, fx, fy, tq, rad, inv_m, inv_I, x0top, wall, par,
    rstart, tstart, tidx, pfx, pfy, pft, xref, yref,
):  # fmt: skip
    """Fused second half kick of one step with first half kick and drift of the next."""
    n = vx.shape[0]
    h = 0.5 * par[P_DT]
    nmove = 0
    nnan = 0
    for i in prange(n):
        sx, sy, st = _gather_one(i, rstart, tstart, tidx, pfx, pfy, pft)
        fx[i] = sx
        fy[i] = sy
        tq[i] = rad[i] * st
        if i < nf:
            vx[i] = vx[i] + h * inv_m[i] * fx[i]
            vy[i] = vy[i] + h * inv_m[i] * fy[i]
            om[i] = om[i] + h * inv_I[i] * tq[i]
        _kick_drift_one(i, nf, it0, x, y, vx, vy, om, fx, fy, tq, inv_m, inv_I, x0top, wall, par)
        m = _moved(i, x, y, xref, yref, par)
        if m == 1:
            nmove += 1
        elif m == 2:
            nnan += 1
    return nmove, nnan


# ----------------------------------------------------------------------------- diagnostics


@jit
def _count_contacts(x, y, rad, par, rstart, nbr):
    """Number of list entries with positive overlap."""
    n = x.shape[0]
    L = par[P_LX]
    half = 0.5 * L
    nc = 0
    for i in range(n):
        for k in range(rstart[i], rstart[i + 1]):
            j = nbr[k]
            dx = _min_image(x[j] - x[i], L, half)
            dy = y[j] - y[i]
            rs = rad[i] + rad[j]
            if dx * dx + dy * dy < rs * rs:
                nc += 1
    return nc


@jit
def _sample(row, nf, it0, x, y, vx, vy, om, fx, fy, rad, mass, inv_I, par, wall, rstart, nbr, ctr):
    """Write one timeseries row (columns TS_COLUMNS) for the current state."""
    n = x.shape[0]
    ket = 0.0
    ker = 0.0
    for i in range(nf):
        ket += 0.5 * mass[i] * (vx[i] * vx[i] + vy[i] * vy[i])
        if inv_I[i] > 0.0:
            ker += 0.5 * om[i] * om[i] / inv_I[i]
    sx = 0.0
    sy = 0.0
    for i in range(it0, n):
        sx += fx[i]
        sy += fy[i]
    row[0] = ctr[C_STEP]
    row[1] = ctr[C_STEP] * par[P_DT]
    row[2] = wall[W_H]
    row[3] = sy / par[P_LX]
    row[4] = ket
    row[5] = ker
    row[6] = _count_contacts(x, y, rad, par, rstart, nbr)
    row[7] = sx


@jit
def _contacts(x, y, rad, par, rstart, nbr, pfx, pfy, pft, out_i, out_f):
    """Contacts (overlap > 0) of the current state, each once.

    ``out_i[c] = (p, q)``, ``out_f[c] = (fx, fy, lx, ly, fn, ft, overlap)``; returns the count
    (the outputs must hold every list entry).
    """
    n = x.shape[0]
    L = par[P_LX]
    half = 0.5 * L
    c = 0
    for i in range(n):
        for k in range(rstart[i], rstart[i + 1]):
            j = nbr[k]
            dx = _min_image(x[j] - x[i], L, half)
            dy = y[j] - y[i]
            rs = rad[i] + rad[j]
            r2 = dx * dx + dy * dy
            if r2 >= rs * rs:
                continue
            d = math.sqrt(r2)
            nx = dx / d
            ny = dy / d
            out_i[c, 0] = i
            out_i[c, 1] = j
            out_f[c, 0] = pfx[k]
            out_f[c, 1] = pfy[k]
            out_f[c, 2] = dx
            out_f[c, 3] = dy
            out_f[c, 4] = -(pfx[k] * nx + pfy[k] * ny)
            out_f[c, 5] = pft[k]
            out_f[c, 6] = rs - d
            c += 1
    return c


# ----------------------------------------------------------------------------- stepping


@jit
def _advance(
    nsteps, mode, nf, it0, x, y, vx, vy, om, fx, fy, tq, rad, mass, inv_m, inv_I, x0top,
    wall, par, ctr, W, rstart, nbr, hist, gn, pfx, pfy, pft, tstart, tidx, xref, yref,
    ts_every, ts, nts,
):  # fmt: skip
    """Advance up to ``nsteps`` steps; return (status, steps done, timeseries rows written).

    Starts from ``x_n, v_n, F_n`` and leaves ``x_{n+k}, v_{n+k}, F_{n+k}``. Every step whose
    number is a multiple of ``ts_every`` appends a row to ``ts`` (at most ``nts`` rows; the
    caller sizes the call). ``mode``: wall law of :func:`_wall_update`. On an error
    ``ctr[C_ERRSTEP]`` holds the step at which it was detected.
    """
    n = x.shape[0]
    done = 0
    rows = 0
    need_kd = True
    nmove = 0
    nnan = 0
    while done < nsteps:
        if need_kd:
            sx, sy, nc, gam = _top_forces(it0, n, rstart, tstart, tidx, gn, pfx, pfy, pft)
            _wall_update(sx, sy, nc, gam, wall, par, mode)
            nmove, nnan = _kick_drift(
                nf, it0, x, y, vx, vy, om, fx, fy, tq, inv_m, inv_I, x0top, wall, par, xref, yref
            )
        step = ctr[C_STEP] + 1
        if nnan > 0:
            ctr[C_ERRSTEP] = step
            return ERR_NAN, done, rows
        if nmove > 0:
            st = _rebuild(
                x, y, rad, mass, nf, par, W, rstart, nbr, hist, gn, tstart, tidx, xref, yref
            )
            ctr[C_BUILDS] += 1
            if st != OK:
                ctr[C_ERRSTEP] = step
                return st, done, rows
        nbad = _pair_forces(x, y, vx, vy, om, rad, par, rstart, nbr, hist, gn, pfx, pfy, pft)
        if nbad > 0:
            ctr[C_ERRSTEP] = step
            return ERR_OVERLAP, done, rows
        ctr[C_STEP] = step
        done += 1
        sample = ts_every > 0 and step % ts_every == 0
        if done < nsteps and not sample:
            sx, sy, nc, gam = _top_forces(it0, n, rstart, tstart, tidx, gn, pfx, pfy, pft)
            _wall_update(sx, sy, nc, gam, wall, par, mode)
            nmove, nnan = _gather_kick_drift(
                nf, it0, x, y, vx, vy, om, fx, fy, tq, rad, inv_m, inv_I, x0top, wall, par,
                rstart, tstart, tidx, pfx, pfy, pft, xref, yref,
            )  # fmt: skip
            need_kd = False
        else:
            _gather_kick(
                nf, vx, vy, om, fx, fy, tq, rad, inv_m, inv_I, par, rstart, tstart, tidx,
                pfx, pfy, pft,
            )  # fmt: skip
            need_kd = True
            if sample and rows < nts:
                _sample(
                    ts[rows], nf, it0, x, y, vx, vy, om, fx, fy, rad, mass, inv_I, par, wall,
                    rstart, nbr, ctr,
                )  # fmt: skip
                rows += 1
    return OK, done, rows


@jit
def _init_forces(
    nf, x, y, vx, vy, om, fx, fy, tq, rad, mass, par, W, rstart, nbr, hist, gn, pfx, pfy, pft,
    tstart, tidx, xref, yref,
):  # fmt: skip
    """Build the list and compute F_0 (no kick); return a status code."""
    st = _rebuild(x, y, rad, mass, nf, par, W, rstart, nbr, hist, gn, tstart, tidx, xref, yref)
    if st != OK:
        return st
    nbad = _pair_forces(x, y, vx, vy, om, rad, par, rstart, nbr, hist, gn, pfx, pfy, pft)
    n = x.shape[0]
    for i in range(n):
        sx, sy, s_t = _gather_one(i, rstart, tstart, tidx, pfx, pfy, pft)
        fx[i] = sx
        fy[i] = sy
        tq[i] = rad[i] * s_t
    if nbad > 0:
        return ERR_OVERLAP
    return OK
