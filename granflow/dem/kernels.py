"""Numba kernels of the DEM: neighbour list, contact forces, velocity Verlet, wall, diagnostics.

All kernels are private (``_name``), take contiguous float64/int32/int64 arrays and scalars,
and write into preallocated outputs; :class:`granflow.dem.system.System` allocates and calls
them.

Data layout
-----------
Disks: flowing first (``0 <= i < nf``), then the bottom wall (``nf <= i < it0``), then the top
wall (``it0 <= i < n``); the index is the disk id. Per-disk data are rows (one cache line each,
for the random accesses of the pair loop): ``P[i] = (x, y, vx, vy, omega, r, 1/m, 1/I)``
(``1/m = 1/I = 0`` for wall disks), ``F[i] = (fx, fy, torque, 0)``; ``mass`` separately.

Neighbour list: a Verlet half list in CSR form: the entries ``k`` of row ``i`` are
``rstart[i] <= k < rstart[i+1]``, with ``nbr[k] = j > i`` a disk whose centre is closer than
``r_i + r_j + skin`` (wall-wall pairs are left out; at most ``W`` per row); entry ``k`` carries
``EH[k] = (tangential spring, gamma_n of the pair)`` and, after each force evaluation,
``PF[k] = (fx, fy, ft, 0)``: the force on ``i`` by ``j`` and its tangential component. The
transposed incidence ``tidx[a], tstart[j] <= a < tstart[j+1]`` lists the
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
P_GP = 14  # g_p
P_KHF = 15  # mode 2: L_x / g_p of the fast part (the paper's g_p)
P_FILT = 16  # mode 2: dt / tau of the running mean of P_w
NPAR = 17

# indices into the float64 wall state ``wall``
W_H = 0
W_SHIFT = 1
W_VH = 2
W_PW = 3
W_FSHEAR = 4
W_PBAR = 5  # mode 2: running mean of P_w
NWALL = 6

# indices into the int64 counters ``ctr``
C_STEP = 0
C_BUILDS = 1
C_ERRSTEP = 2
NCTR = 3

# columns of P, F, EH, PF
X, Y, VX, VY, OM, R, IM, II = 0, 1, 2, 3, 4, 5, 6, 7
FX, FY, TQ = 0, 1, 2
EHIST, EGN = 0, 1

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


@jit(inline="always")
def _branch(P, i, j, L, half):
    """Branch x_j - x_i (minimum image in x) and the contact distance r_i + r_j."""
    return _min_image(P[j, X] - P[i, X], L, half), P[j, Y] - P[i, Y], P[i, R] + P[j, R]


@jit
def _cell_list(P, par, n):
    """Counting sort of disks into cells; returns (cstart, citems, cell, ncx, ncy, ok)."""
    L = par[P_LX]
    c = par[P_CELL]
    ymin = 1e300
    ymax = -1e300
    for i in range(n):
        yi = P[i, Y]
        if yi < ymin:
            ymin = yi
        if yi > ymax:
            ymax = yi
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
        cx = int(P[i, X] / wx)
        if cx >= ncx:
            cx = ncx - 1
        elif cx < 0:
            cx = 0
        cy = int((P[i, Y] - ymin) / c)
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
    return cstart, citems, cell, ncx, ncy, ok


@pjit
def _rebuild(P, mass, nf, par, W, rstart, nbr, EH, tstart, tidx, xref, yref):
    """Rebuild the half list (history carried over) and its transpose; return a status code."""
    n = P.shape[0]
    cap = nbr.shape[0]
    L = par[P_LX]
    half = 0.5 * L
    skin = par[P_SKIN]
    gnc = par[P_GNC]
    kn = par[P_KN]
    cstart, citems, cell, ncx, ncy, ok = _cell_list(P, par, n)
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
            xi = P[i, X]
            yi = P[i, Y]
            ri = P[i, R]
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
                        dx = _min_image(P[j, X] - xi, L, half)
                        dy = P[j, Y] - yi
                        rc = ri + P[j, R] + skin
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
    old_hist = EH[:old_m, EHIST].copy()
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
            EH[k, EHIST] = h
            if j >= nf:
                meff = mi
            else:
                mj = mass[j]
                meff = mi * mj / (mi + mj)
            EH[k, EGN] = gnc * math.sqrt(kn * meff)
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
        xref[i] = P[i, X]
        yref[i] = P[i, Y]
    return OK


# ----------------------------------------------------------------------------- forces


@pjit
def _pair_forces(P, par, rstart, nbr, EH, PF):
    """Contact force of every list entry (force ON i BY j); updates the tangential history.

    Returns the number of contacts whose overlap exceeds ``OVLIM * min(r_i, r_j)``.
    """
    n = P.shape[0]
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
        xi = P[i, X]
        yi = P[i, Y]
        vxi = P[i, VX]
        vyi = P[i, VY]
        ri = P[i, R]
        wri = P[i, OM] * ri
        for k in range(rstart[i], rstart[i + 1]):
            j = nbr[k]
            dx = _min_image(P[j, X] - xi, L, half)
            dy = P[j, Y] - yi
            rj = P[j, R]
            rs = ri + rj
            r2 = dx * dx + dy * dy
            if r2 >= rs * rs:
                PF[k, 0] = 0.0
                PF[k, 1] = 0.0
                PF[k, 2] = 0.0
                EH[k, EHIST] = 0.0
                continue
            d = math.sqrt(r2)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            delta = rs - d
            if delta > ovlim * min(ri, rj):
                nbad += 1
            vrx = vxi - P[j, VX]
            vry = vyi - P[j, VY]
            vn = vrx * nx + vry * ny
            vt = vry * nx - vrx * ny + wri + P[j, OM] * rj
            fn = kn * delta + EH[k, EGN] * vn
            xi_t = EH[k, EHIST] + vt * dt
            ft = -kt * xi_t - gt * vt
            lim = mu * abs(fn)
            if abs(ft) > lim:
                ft = math.copysign(lim, ft)
                if kt > 0.0:
                    xi_t = -(ft + gt * vt) / kt
                else:
                    xi_t = 0.0
            EH[k, EHIST] = xi_t
            PF[k, 0] = -fn * nx - ft * ny
            PF[k, 1] = -fn * ny + ft * nx
            PF[k, 2] = ft
    return nbad


@jit(inline="always")
def _gather_one(i, rstart, tstart, tidx, PF):
    """Total force and tangential-force sum on disk ``i`` (fixed summation order)."""
    sx = 0.0
    sy = 0.0
    st = 0.0
    for k in range(rstart[i], rstart[i + 1]):
        sx += PF[k, 0]
        sy += PF[k, 1]
        st += PF[k, 2]
    for a in range(tstart[i], tstart[i + 1]):
        k = tidx[a]
        sx -= PF[k, 0]
        sy -= PF[k, 1]
        st += PF[k, 2]
    return sx, sy, st


@jit
def _top_forces(it0, n, rstart, tstart, tidx, EH, PF):
    """Force by the grains ON the top wall (sum over its disks), its number of contacts, and
    ``Gamma``, the sum over them of ``gamma_n n_y^2`` (``n_y^2`` from the force direction)."""
    sx = 0.0
    sy = 0.0
    nc = 0
    gam = 0.0
    for i in range(it0, n):
        fx, fy, _st = _gather_one(i, rstart, tstart, tidx, PF)
        sx += fx
        sy += fy
        for a in range(tstart[i], tstart[i + 1]):
            k = tidx[a]
            f2 = PF[k, 0] * PF[k, 0] + PF[k, 1] * PF[k, 1]
            if f2 > 0.0:
                nc += 1
                gam += EH[k, EGN] * PF[k, 1] * PF[k, 1] / f2
    return sx, sy, nc, gam


@jit
def _wall_update(fxw, fyw, nc, gam, wall, par, mode):
    """Record P_w and the shear force, then move the top wall over one step.

    ``mode`` 0: the paper's law ``dH/dt = (P_w - P0) L_x / g_p`` (explicit Euler; stable for
    the paper's g_p: the wall-contact dashpots sum to Gamma ~ 0.2 g_p).
    ``mode`` 1: prescribed ``dH/dt = VCOMP``.
    ``mode`` 2 (preparation): the same law split by time scale,
    ``dH/dt = (Pbar - P0) L_x / g_soft + (P_w - Pbar) L_x / g_fast``, with ``Pbar`` the running
    mean of P_w over ``tau`` (``dPbar/dt = (P_w - Pbar) / tau``), ``g_soft = g_p`` (small) and
    ``g_fast`` the paper's g_p. Fluctuations (collisions, elastic waves) meet the paper's stiff
    wall, so the collisional momentum exchange with the wall is that of production; the mean
    moves the wall with the small g_soft. Both parts are stable (the fast one is the paper's
    law; the slow one is a filtered, first-order-damped loop), and since <Pbar> = <P_w> the
    fixed point is <P_w> = P0.
    ``nc`` (contacts on the wall) and ``gam`` (their summed gamma_n n_y^2) are diagnostics.
    """
    L = par[P_LX]
    dt = par[P_DT]
    pw = fyw / L
    wall[W_PW] = pw
    wall[W_FSHEAR] = fxw
    if mode == 0:
        vh = (pw - par[P_P0]) * par[P_KH]
    elif mode == 1:
        vh = par[P_VCOMP]
    else:
        pbar = wall[W_PBAR] + (pw - wall[W_PBAR]) * par[P_FILT]
        wall[W_PBAR] = pbar
        vh = (pbar - par[P_P0]) * par[P_KH] + (pw - pbar) * par[P_KHF]
    wall[W_VH] = vh
    wall[W_H] = wall[W_H] + vh * dt
    sh = wall[W_SHIFT] + par[P_VTOP] * dt
    if sh >= L:
        sh -= L
    elif sh < 0.0:
        sh += L
    wall[W_SHIFT] = sh


@jit(inline="always")
def _kick_drift_one(i, nf, it0, P, F, x0top, wall, par):
    """First half kick and drift of disk ``i`` (wall disks: prescribed motion)."""
    dt = par[P_DT]
    h = 0.5 * dt
    L = par[P_LX]
    if i < nf:
        P[i, VX] = P[i, VX] + h * P[i, IM] * F[i, FX]
        P[i, VY] = P[i, VY] + h * P[i, IM] * F[i, FY]
        P[i, OM] = P[i, OM] + h * P[i, II] * F[i, TQ]
        xn = P[i, X] + dt * P[i, VX]
        if xn >= L:
            xn -= L
        elif xn < 0.0:
            xn += L
        P[i, X] = xn
        P[i, Y] = P[i, Y] + dt * P[i, VY]
    elif i >= it0:
        xn = x0top[i - it0] + wall[W_SHIFT]
        if xn >= L:
            xn -= L
        P[i, X] = xn
        P[i, Y] = wall[W_H]
        P[i, VX] = par[P_VTOP]
        P[i, VY] = wall[W_VH]
        P[i, OM] = 0.0


@jit(inline="always")
def _moved(i, P, xref, yref, par):
    """1 if disk ``i`` moved more than skin/2 since the last build, 2 if not finite."""
    L = par[P_LX]
    x = P[i, X]
    y = P[i, Y]
    if not (abs(x) < 1e12 and abs(y) < 1e12):
        return 2
    dx = _min_image(x - xref[i], L, 0.5 * L)
    dy = y - yref[i]
    lim = 0.5 * par[P_SKIN]
    if dx * dx + dy * dy > lim * lim:
        return 1
    return 0


@pjit
def _kick_drift(nf, it0, P, F, x0top, wall, par, xref, yref):
    """Half kick + drift of every disk; returns (disks beyond skin/2, non-finite disks)."""
    n = P.shape[0]
    nmove = 0
    nnan = 0
    for i in prange(n):
        _kick_drift_one(i, nf, it0, P, F, x0top, wall, par)
        m = _moved(i, P, xref, yref, par)
        if m == 1:
            nmove += 1
        elif m == 2:
            nnan += 1
    return nmove, nnan


@jit(inline="always")
def _gather_kick_one(i, nf, P, F, par, rstart, tstart, tidx, PF):
    """Gather the forces on disk ``i``; second half kick if it is a flowing disk."""
    h = 0.5 * par[P_DT]
    sx, sy, st = _gather_one(i, rstart, tstart, tidx, PF)
    F[i, FX] = sx
    F[i, FY] = sy
    F[i, TQ] = P[i, R] * st
    if i < nf:
        P[i, VX] = P[i, VX] + h * P[i, IM] * F[i, FX]
        P[i, VY] = P[i, VY] + h * P[i, IM] * F[i, FY]
        P[i, OM] = P[i, OM] + h * P[i, II] * F[i, TQ]


@pjit
def _gather_kick(nf, P, F, par, rstart, tstart, tidx, PF):
    """Gather the forces on every disk and apply the second half kick to the flowing ones."""
    n = P.shape[0]
    for i in prange(n):
        _gather_kick_one(i, nf, P, F, par, rstart, tstart, tidx, PF)


@pjit
def _gather_kick_drift(nf, it0, P, F, x0top, wall, par, rstart, tstart, tidx, PF, xref, yref):
    """Fused second half kick of one step with first half kick and drift of the next."""
    n = P.shape[0]
    nmove = 0
    nnan = 0
    for i in prange(n):
        _gather_kick_one(i, nf, P, F, par, rstart, tstart, tidx, PF)
        _kick_drift_one(i, nf, it0, P, F, x0top, wall, par)
        m = _moved(i, P, xref, yref, par)
        if m == 1:
            nmove += 1
        elif m == 2:
            nnan += 1
    return nmove, nnan


# ----------------------------------------------------------------------------- diagnostics


@jit
def _count_contacts(P, par, rstart, nbr):
    """Number of list entries with positive overlap."""
    n = P.shape[0]
    L = par[P_LX]
    half = 0.5 * L
    nc = 0
    for i in range(n):
        for k in range(rstart[i], rstart[i + 1]):
            dx, dy, rs = _branch(P, i, nbr[k], L, half)
            if dx * dx + dy * dy < rs * rs:
                nc += 1
    return nc


@jit
def _sample(row, nf, it0, P, F, mass, par, wall, rstart, nbr, ctr):
    """Write one timeseries row (columns TS_COLUMNS) for the current state."""
    n = P.shape[0]
    ket = 0.0
    ker = 0.0
    for i in range(nf):
        ket += 0.5 * mass[i] * (P[i, VX] * P[i, VX] + P[i, VY] * P[i, VY])
        ker += 0.25 * mass[i] * P[i, R] * P[i, R] * P[i, OM] * P[i, OM]
    sx = 0.0
    sy = 0.0
    for i in range(it0, n):
        sx += F[i, FX]
        sy += F[i, FY]
    row[0] = ctr[C_STEP]
    row[1] = ctr[C_STEP] * par[P_DT]
    row[2] = wall[W_H]
    row[3] = sy / par[P_LX]
    row[4] = ket
    row[5] = ker
    row[6] = _count_contacts(P, par, rstart, nbr)
    row[7] = sx


@jit
def _contacts(P, par, rstart, nbr, PF, out_i, out_f):
    """Contacts (overlap > 0) of the current state, each once.

    ``out_i[c] = (p, q)``, ``out_f[c] = (fx, fy, lx, ly, fn, ft, overlap)``; returns the count
    (the outputs must hold every list entry).
    """
    n = P.shape[0]
    L = par[P_LX]
    half = 0.5 * L
    c = 0
    for i in range(n):
        for k in range(rstart[i], rstart[i + 1]):
            j = nbr[k]
            dx, dy, rs = _branch(P, i, j, L, half)
            r2 = dx * dx + dy * dy
            if r2 >= rs * rs:
                continue
            d = math.sqrt(r2)
            nx = dx / d
            ny = dy / d
            out_i[c, 0] = i
            out_i[c, 1] = j
            out_f[c, 0] = PF[k, 0]
            out_f[c, 1] = PF[k, 1]
            out_f[c, 2] = dx
            out_f[c, 3] = dy
            out_f[c, 4] = -(PF[k, 0] * nx + PF[k, 1] * ny)
            out_f[c, 5] = PF[k, 2]
            out_f[c, 6] = rs - d
            c += 1
    return c


# ----------------------------------------------------------------------------- stepping


@jit
def _advance(
    nsteps, mode, nf, it0, P, F, mass, x0top, wall, par, ctr, W, rstart, nbr, EH, PF, tstart,
    tidx, xref, yref, ts_every, ts, nts,
):  # fmt: skip
    """Advance up to ``nsteps`` steps; return (status, steps done, timeseries rows written).

    Starts from ``x_n, v_n, F_n`` and leaves ``x_{n+k}, v_{n+k}, F_{n+k}``. Every step whose
    number is a multiple of ``ts_every`` appends a row to ``ts`` (at most ``nts`` rows; the
    caller sizes the call). ``mode``: wall law of :func:`_wall_update`. On an error
    ``ctr[C_ERRSTEP]`` holds the step at which it was detected.
    """
    n = P.shape[0]
    done = 0
    rows = 0
    need_kd = True
    nmove = 0
    nnan = 0
    while done < nsteps:
        if need_kd:
            sx, sy, nc, gam = _top_forces(it0, n, rstart, tstart, tidx, EH, PF)
            _wall_update(sx, sy, nc, gam, wall, par, mode)
            nmove, nnan = _kick_drift(nf, it0, P, F, x0top, wall, par, xref, yref)
        step = ctr[C_STEP] + 1
        if nnan > 0:
            ctr[C_ERRSTEP] = step
            return ERR_NAN, done, rows
        if nmove > 0:
            st = _rebuild(P, mass, nf, par, W, rstart, nbr, EH, tstart, tidx, xref, yref)
            ctr[C_BUILDS] += 1
            if st != OK:
                ctr[C_ERRSTEP] = step
                return st, done, rows
        nbad = _pair_forces(P, par, rstart, nbr, EH, PF)
        if nbad > 0:
            ctr[C_ERRSTEP] = step
            return ERR_OVERLAP, done, rows
        ctr[C_STEP] = step
        done += 1
        sample = ts_every > 0 and step % ts_every == 0
        if done < nsteps and not sample:
            sx, sy, nc, gam = _top_forces(it0, n, rstart, tstart, tidx, EH, PF)
            _wall_update(sx, sy, nc, gam, wall, par, mode)
            nmove, nnan = _gather_kick_drift(
                nf, it0, P, F, x0top, wall, par, rstart, tstart, tidx, PF, xref, yref
            )
            need_kd = False
        else:
            _gather_kick(nf, P, F, par, rstart, tstart, tidx, PF)
            need_kd = True
            if sample and rows < nts:
                _sample(ts[rows], nf, it0, P, F, mass, par, wall, rstart, nbr, ctr)
                rows += 1
    return OK, done, rows


@jit
def _init_forces(nf, P, F, mass, par, W, rstart, nbr, EH, PF, tstart, tidx, xref, yref):
    """Build the list and compute F_0 (no kick); return a status code."""
    st = _rebuild(P, mass, nf, par, W, rstart, nbr, EH, tstart, tidx, xref, yref)
    if st != OK:
        return st
    nbad = _pair_forces(P, par, rstart, nbr, EH, PF)
    n = P.shape[0]
    for i in range(n):
        sx, sy, s_t = _gather_one(i, rstart, tstart, tidx, PF)
        F[i, FX] = sx
        F[i, FY] = sy
        F[i, TQ] = P[i, R] * s_t
    if nbad > 0:
        return ERR_OVERLAP
    return OK
