"""Numba kernels of the DEM: neighbour list, contact forces, velocity Verlet, wall, diagnostics.

All kernels are private (``_name``), take contiguous float64/int32/int64 arrays and scalars,
and write into preallocated outputs; :class:`granflow.dem.system.System` allocates and calls
them. Every kernel that does per-disk or per-entry work has a serial body over an index range
(``_name_range``/``_name_block``, plain loops LLVM compiles well) and, when ``nth > 1``, runs
that body on fixed ranges in a ``prange`` (``_name_par``); with ``nth = 1`` no parallel region is
entered. The ranges and the order of every floating-point sum do not depend on ``nth``, so
runs are bit-identical for any number of threads.

Data layout
-----------
Disks: flowing first (``0 <= i < nf``), then the bottom wall (``nf <= i < it0``), then the top
wall (``it0 <= i < n``). The index is a slot: the flowing disks are re-sorted by cell at every
list build (:func:`_rebuild`), ``ids[slot]`` is the disk id. Per-disk data are rows (one cache
line each, for the random accesses of the pair loop): ``P[i] = (x, y, vx, vy, omega, r, 1/m,
1/I)`` (``1/m = 1/I = 0`` for wall disks), ``F[i] = (fx, fy, torque, 0)``; ``mass`` separately.

Neighbour list: a Verlet half list in CSR form: the entries ``k`` of row ``i`` are
``rstart[i] <= k < rstart[i+1]``, with ``nbi[k] = i`` and ``nbr[k] = j > i`` a disk whose centre
is closer than ``r_i + r_j + skin`` (wall-wall pairs are left out; at most ``W`` per row).
Per-entry data are columns (contiguous in ``k``, so the contact law vectorises):
``EH[0, k]`` the tangential spring, ``EH[1, k]`` gamma_n of the pair; after each force
evaluation ``PF[:, k] = (fx, fy, ft)``, the force on ``i`` by ``j`` and its tangential
component. The transposed incidence ``tidx[a], tstart[j] <= a < tstart[j+1]`` lists the entries
where ``j`` is the second disk, in increasing ``k`` (used for the force on the top wall). The
list is rebuilt from a cell list when any disk moved more than ``skin/2`` since the last build;
the tangential history is carried over by looking the pair up in the old row.

Force sums: every disk's force is the sum of its entries in increasing ``k``. With one thread
the pair kernel adds each entry to both disks as it goes. With more, the disks are split into
one force range per thread, ``frng[r] <= i < frng[r+1]`` (about equal cost of entries and disks,
set at each build), each adding only to its own disks; the disks that receive an entry from an
earlier range (``bnd[bstart[r]:bstart[r+1]]``, a few per cent) get their sums redone from the
list in the per-disk pass, in increasing ``k``. The same additions in the same order either
way: runs are bit-identical for any number of threads, and ranges never write each other's
disks.

Forces: the pair kernel works on blocks of ``PAIR_BLOCK`` entries: a gather pass copies the
geometry and velocities of the two disks into block buffers, and the contact law runs on the
buffers (branch-free, so LLVM vectorises it); the block's forces are then added to the disks.

One step (velocity Verlet, forces from positions and half-step velocities, as in LAMMPS):
``v += F dt/2m; x += v dt`` (walls moved), list rebuilt if needed, pair forces (within-range
sums), boundary re-sums, ``v += F dt/2m``. Between kernel calls the state is ``x_n, v_n, F_n``.
The final half kick of a step and the first half kick and drift of the next are fused into
one pass over the disks when no diagnostics are due in between; the floating-point operations
are the same either way, so the result does not depend on how the steps are split into calls.

Drivers: :func:`_advance` (one thread, or one parallel region per phase) and, for several
threads, :func:`_advance_par`: one parallel region for the whole call, its threads meeting at
spin barriers (:mod:`granflow.dem._sync`) once per step; a thread that waits takes blocks of
contact-law work from the back of a late range. Both give the 1-thread result bit for bit.
"""

import math

import numpy as np
from numba import prange

from granflow._numba import jit, pjit
from granflow.dem._sync import (
    CHECKIN_SPINS,
    S_STATUS,
    _atomic_load,
    _atomic_store,
    _barrier,
    _check_in,
    _compare_and_swap,
    _cpu_relax,
    _publish,
    _wait_for,
)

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

# columns of P and F, rows of EH
X, Y, VX, VY, OM, R, IM, II = 0, 1, 2, 3, 4, 5, 6, 7
FX, FY, TQ = 0, 1, 2
EHIST, EGN = 0, 1

#: entries per block of the vectorised contact law (block buffers stay in L1)
PAIR_BLOCK = 256
#: ranges per thread of the parallel list build (numba's scheduler balances 2 threads poorly
#: with one range each: 111 -> 85 us for a pair pass, vs 61 us with 4 each)
CHUNKS_PER_THREAD = 4
#: relative cost of a list entry (force pass) and of a disk (force completion, kicks, drift)
#: when the disks are split into force ranges, one per thread (measured on the benchmark cell:
#: 12.6 ns per entry, 8.8 ns per disk)
RANGE_ENTRY_COST = 4
RANGE_DISK_COST = 3
#: and of a boundary disk (a disk with entries from an earlier range's rows: its sums are redone
#: after that range's forces, from entries the other thread wrote; measured: the 114 boundary
#: disks of the 2-thread split cost range 1 about 9 us per step, spent while range 0 waits)
RANGE_BOUNDARY_COST = 12

# timeseries columns written by _sample
TS_COLUMNS = ("step", "t", "H", "P_w", "ke_trans", "ke_rot", "n_contacts", "F_shear_top")


def damping_coefficient_factor(e_n: float) -> float:
    """``c`` in ``gamma_n = c sqrt(k_n m_eff)`` giving restitution ``e_n`` (0 for ``e_n = 1``)."""
    if e_n >= 1.0:
        return 0.0
    le = math.log(e_n)
    return -2.0 * le / math.sqrt(math.pi**2 + le * le)


# ----------------------------------------------------------------------------- ranges


@jit(inline="always")
def _chunk(c, nch, total):
    """Bounds of chunk ``c`` of ``nch`` equal chunks of ``range(total)``."""
    return total * c // nch, total * (c + 1) // nch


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


@jit
def _rows_range(c0, c1, nf, P, par, cstart, citems, ncx, ncy, W, tmp, tc):
    """Rows of the disks in cells c0 <= c < c1: the disks j > i within r_i + r_j + skin of each
    flowing disk i into ``tmp[i*W:(i+1)*W]`` (count in ``tc[i]``, capped at W; wall disks get
    empty rows); returns the number of rows over W.

    The candidates of a cell (its 3 x 3 neighbourhood, at most 256) are copied once into a buffer
    shared by the disks of the cell, and the test is branch-free: short loops over single cells
    and unpredictable branches cost more than the distance tests.
    """
    L = par[P_LX]
    half = 0.5 * L
    skin = par[P_SKIN]
    ncap = 256
    cj = np.empty(ncap, np.int64)
    cx_ = np.empty(ncap)
    cy_ = np.empty(ncap)
    cr_ = np.empty(ncap)
    nover = 0
    for kc in range(c0, c1):
        if cstart[kc] == cstart[kc + 1]:
            continue
        cy0 = kc // ncx
        cx0 = kc - cy0 * ncx
        nc = 0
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
                k2 = cy * ncx + cx
                for a in range(cstart[k2], cstart[k2 + 1]):
                    if nc == ncap:  # impossible without huge overlaps: report as overflow
                        return 1
                    j = citems[a]
                    cj[nc] = j
                    cx_[nc] = P[j, X]
                    cy_[nc] = P[j, Y]
                    cr_[nc] = P[j, R] + skin
                    nc += 1
        for a in range(cstart[kc], cstart[kc + 1]):
            i = citems[a]
            c = 0
            if i < nf:
                xi = P[i, X]
                yi = P[i, Y]
                ri = P[i, R]
                base = i * W
                last = W - 1
                for q in range(nc):
                    j = cj[q]
                    dx = _min_image(cx_[q] - xi, L, half)
                    dy = cy_[q] - yi
                    rc = ri + cr_[q]
                    tmp[base + min(c, last)] = j
                    c += 1 if (j > i) & (dx * dx + dy * dy < rc * rc) else 0
            if c > W:
                nover += 1
                c = W
            tc[i] = c
    return nover


@pjit
def _rows_par(nch, nf, P, par, cstart, citems, ncx, ncy, W, tmp, tc):
    """:func:`_rows_range` on ``nch`` chunks of the cells in parallel."""
    ncell = cstart.shape[0] - 1
    nover = 0
    for c in prange(nch):
        c0, c1 = _chunk(c, nch, ncell)
        nover += _rows_range(c0, c1, nf, P, par, cstart, citems, ncx, ncy, W, tmp, tc)
    return nover


@jit
def _fill_range(i0, i1, nf, mass, par, W, tmp, rstart, nbr, nbi, EH, perm, old_start, old_nbr,
                old_hist):  # fmt: skip
    """Entries of rows i0 <= i < i1 from ``tmp``: j, i, the carried-over spring and gamma_n.

    The old list is in the slots before the re-sort (``perm[new slot] = old slot``): the pair's
    old entry is in the old row of the smaller old slot."""
    gnc = par[P_GNC]
    kn = par[P_KN]
    for i in range(i0, i1):
        mi = mass[i]
        oi = perm[i]
        r0 = rstart[i]
        for s in range(rstart[i + 1] - r0):
            k = r0 + s
            j = tmp[i * W + s]
            nbr[k] = j
            nbi[k] = i
            oj = perm[j]
            orow = min(oi, oj)
            ocol = max(oi, oj)
            h = 0.0
            for ko in range(old_start[orow], old_start[orow + 1]):
                if old_nbr[ko] == ocol:
                    h = old_hist[ko]
                    break
            EH[EHIST, k] = h
            if j >= nf:
                meff = mi
            else:
                mj = mass[j]
                meff = mi * mj / (mi + mj)
            EH[EGN, k] = gnc * math.sqrt(kn * meff)


@pjit
def _fill_par(nch, nf, mass, par, W, tmp, rstart, nbr, nbi, EH, perm, old_start, old_nbr,
              old_hist):  # fmt: skip
    """:func:`_fill_range` on ``nch`` chunks of the disks in parallel."""
    n = mass.shape[0]
    for c in prange(nch):
        i0, i1 = _chunk(c, nch, n)
        _fill_range(i0, i1, nf, mass, par, W, tmp, rstart, nbr, nbi, EH, perm, old_start,
                    old_nbr, old_hist)  # fmt: skip


@jit
def _set_ranges(nf, rstart, nbi, tstart, tidx, frng, bnd, bstart):
    """Split the disks into ``frng.shape[0] - 1`` force ranges of about equal cost (``frng``)
    and list each range's boundary disks, those with an entry from a row of an earlier range
    (``bnd[bstart[r]:bstart[r+1]]``, increasing). Depends on the list only, so the range count
    can change between list builds (one range per thread).

    Cost: ``RANGE_ENTRY_COST`` per list entry of the range's rows, ``RANGE_DISK_COST`` per disk
    (the wall disks, whose rows are empty, all in the last range) and ``RANGE_BOUNDARY_COST``
    per boundary disk: a first split gives the boundary disks, a second one moves their cost.
    """
    n = rstart.shape[0] - 1
    m = rstart[n]
    nr = frng.shape[0] - 1
    ce = RANGE_ENTRY_COST
    cd = RANGE_DISK_COST
    total = ce * m + cd * n
    for sweep in range(2):
        cb = RANGE_BOUNDARY_COST * sweep  # the first sweep finds the boundary disks
        grand = total + cb * bstart[nr]
        extra = 0  # boundary cost of the ranges before the split being placed
        frng[0] = 0
        i = 0
        for r in range(1, nr):
            extra += cb * (bstart[r] - bstart[r - 1])
            while i < nf and (ce * rstart[i] + cd * i + extra) * nr < r * grand:
                i += 1
            frng[r] = i
        frng[nr] = n
        nb = 0
        for r in range(nr):
            bstart[r] = nb
            for j in range(frng[r], frng[r + 1]):
                if tstart[j + 1] > tstart[j] and nbi[tidx[tstart[j]]] < frng[r]:
                    bnd[nb] = j
                    nb += 1
        bstart[nr] = nb


@jit
def _rebuild_begin(P, F, mass, ids, nf, par, rstart, nbr, EH, citems, perm, old_start, old_nbr,
                   old_hist):  # fmt: skip
    """First phase of a list build (serial): cell list, re-sort of the flowing disks by cell
    (``perm[new slot] = old slot``; ``citems`` the cells' disks in new slots) and a copy of the
    old list (``old_start``, ``old_nbr``, ``old_hist``: the rows, partners and springs).
    Returns (status, cstart, ncx, ncy)."""
    n = P.shape[0]
    cstart, cit, cell, ncx, ncy, ok = _cell_list(P, par, n)
    if not ok:
        return ERR_EXTENT, cstart, ncx, ncy
    c = 0
    for a in range(n):
        if cit[a] < nf:
            perm[c] = cit[a]
            c += 1
    for i in range(nf, n):
        perm[i] = i
    inv = np.empty(n, np.int64)
    for i in range(n):
        inv[perm[i]] = i
    P_old = P[:nf].copy()
    F_old = F[:nf].copy()
    m_old = mass[:nf].copy()
    id_old = ids[:nf].copy()
    for i in range(nf):
        o = perm[i]
        for q in range(P.shape[1]):
            P[i, q] = P_old[o, q]
        for q in range(F.shape[1]):
            F[i, q] = F_old[o, q]
        mass[i] = m_old[o]
        ids[i] = id_old[o]
    for a in range(n):
        citems[a] = inv[cit[a]]
    for i in range(n + 1):
        old_start[i] = rstart[i]
    for k in range(rstart[n]):
        old_nbr[k] = nbr[k]
        old_hist[k] = EH[EHIST, k]
    return OK, cstart, ncx, ncy


@jit
def _rebuild_starts(tc, rstart, cap):
    """Row starts from the row lengths ``tc``; ERR_ROW_OVERFLOW if the list exceeds ``cap``."""
    n = tc.shape[0]
    m = 0
    for i in range(n):
        m += tc[i]
    if m > cap:
        return ERR_ROW_OVERFLOW
    rstart[0] = 0
    for i in range(n):
        rstart[i + 1] = rstart[i] + tc[i]
    return OK


@jit
def _rebuild_end(nf, P, rstart, nbr, nbi, tstart, tidx, frng, bnd, bstart, xref, yref):
    """Last phase of a list build (serial): the transpose, the force ranges and the reference
    positions of the skin test."""
    n = P.shape[0]
    m = rstart[n]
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
    _set_ranges(nf, rstart, nbi, tstart, tidx, frng, bnd, bstart)
    for i in range(n):
        xref[i] = P[i, X]
        yref[i] = P[i, Y]


@jit
def _rebuild(nth, P, F, mass, ids, nf, par, W, rstart, nbr, nbi, EH, tstart, tidx, frng, bnd,
             bstart, xref, yref):  # fmt: skip
    """Re-sort the flowing disks by cell, rebuild the half list (history carried over), its
    transpose, the force ranges and their boundary disks (:func:`_rebuild_begin`, rows,
    :func:`_rebuild_starts`, :func:`_fill_range`, :func:`_rebuild_end`); return a status code.

    The sort keeps the slots of neighbours close (cells in rows of constant y), whatever the
    mixing of the flow: locality for the pair loop and few boundary disks between force ranges.
    ``ids[slot]`` follows the disks; wall disks keep their slots.
    """
    n = P.shape[0]
    cap = nbr.shape[0]
    citems = np.empty(n, np.int64)
    perm = np.empty(n, np.int64)
    old_start = np.empty(n + 1, np.int64)
    old_nbr = np.empty(rstart[n], np.int32)
    old_hist = np.empty(rstart[n])
    st, cstart, ncx, ncy = _rebuild_begin(P, F, mass, ids, nf, par, rstart, nbr, EH, citems, perm,
                                          old_start, old_nbr, old_hist)  # fmt: skip
    if st != OK:
        return st
    tmp = np.empty(n * W, np.int32)
    tc = np.empty(n, np.int64)
    if nth > 1:
        nover = _rows_par(CHUNKS_PER_THREAD * nth, nf, P, par, cstart, citems, ncx, ncy, W, tmp, tc)
    else:
        ncell = cstart.shape[0] - 1
        nover = _rows_range(0, ncell, nf, P, par, cstart, citems, ncx, ncy, W, tmp, tc)
    if nover > 0:
        return ERR_ROW_OVERFLOW
    st = _rebuild_starts(tc, rstart, cap)
    if st != OK:
        return st
    if nth > 1:
        _fill_par(CHUNKS_PER_THREAD * nth, nf, mass, par, W, tmp, rstart, nbr, nbi, EH, perm,
                  old_start, old_nbr, old_hist)  # fmt: skip
    else:
        _fill_range(0, n, nf, mass, par, W, tmp, rstart, nbr, nbi, EH, perm, old_start, old_nbr,
                    old_hist)  # fmt: skip
    _rebuild_end(nf, P, rstart, nbr, nbi, tstart, tidx, frng, bnd, bstart, xref, yref)
    return OK


# ----------------------------------------------------------------------------- forces


@jit
def _contact_law(dx, dy, rs, rmin, dvx, dvy, wsum, hist, gn, fx, fy, ft, par):
    r"""Linear spring-dashpot normal force and Coulomb-truncated tangential spring of a block.

    Inputs per entry (1D, equal length): branch ``dx, dy`` (x_j - x_i), ``rs = r_i + r_j``,
    ``rmin = min(r_i, r_j)``, relative velocity ``dvx, dvy`` (v_i - v_j), ``wsum = omega_i r_i +
    omega_j r_j``, ``gn`` (gamma_n); ``hist`` (tangential spring) is updated in place (0 out of
    contact); outputs ``fx, fy`` (force on i by j) and ``ft`` (its tangential component, 0 out of
    contact). Branch-free so that LLVM vectorises the loop. Returns the number of contacts whose
    overlap exceeds ``OVLIM * rmin``.

    .. math::

        f_n = k_n \delta + \gamma_n v_n, \quad
        \xi_t \leftarrow \xi_t + v_t\,dt, \quad
        f_t = -k_t \xi_t - \gamma_t v_t, \quad |f_t| \le \mu |f_n|

    with ``v_n = (v_i - v_j) . n``, ``v_t = (v_i - v_j) . t + omega_i r_i + omega_j r_j``,
    ``n`` from i to j, ``t = (-n_y, n_x)``; force on i ``-f_n n + f_t t``.
    """
    dt = par[P_DT]
    kn = par[P_KN]
    kt = par[P_KT]
    gt = par[P_GT]
    mu = par[P_MU]
    ovlim = par[P_OVLIM]
    ikt = 1.0 / kt if kt > 0.0 else 0.0
    nbad = 0
    for c in range(dx.shape[0]):
        ex = dx[c]
        ey = dy[c]
        r2 = ex * ex + ey * ey
        on = 1.0 if r2 < rs[c] * rs[c] else 0.0
        d = math.sqrt(r2)
        inv = 1.0 / d
        nx = ex * inv
        ny = ey * inv
        delta = rs[c] - d
        nbad += 1 if delta > ovlim * rmin[c] else 0
        vn = dvx[c] * nx + dvy[c] * ny
        vt = dvy[c] * nx - dvx[c] * ny + wsum[c]
        fn = (kn * delta + gn[c] * vn) * on
        xi = (hist[c] + vt * dt) * on
        ftrial = -kt * xi - gt * vt * on
        lim = mu * abs(fn)
        f = min(max(ftrial, -lim), lim)
        hist[c] = xi if f == ftrial else -(f + gt * vt) * ikt
        fx[c] = -fn * nx - f * ny
        fy[c] = -fn * ny + f * nx
        ft[c] = f
    return nbad


@jit
def _law_block(b0, b1, P, par, nbi, nbr, EH, PF, buf):
    """Contact law of the list entries b0 <= k < b1 (at most ``PAIR_BLOCK``): the two disks'
    geometry and velocities gathered into the rows of ``buf`` (shape (7, PAIR_BLOCK)), then
    :func:`_contact_law` on them, writing ``EH`` and ``PF``. Returns the number of overlaps
    above the limit. Called once per block: the call's reference counting is amortised over
    the block."""
    L = par[P_LX]
    half = 0.5 * L
    bdx = buf[0]
    bdy = buf[1]
    brs = buf[2]
    brm = buf[3]
    bvx = buf[4]
    bvy = buf[5]
    bw = buf[6]
    bi = nbi[b0:b1]
    bj = nbr[b0:b1]
    nk = b1 - b0
    for c in range(nk):
        # unsigned disk indices and a loop from 0: numba emits no negative-index wraparound
        i = np.uint32(bi[c])
        j = np.uint32(bj[c])
        bdx[c] = _min_image(P[j, X] - P[i, X], L, half)
        bdy[c] = P[j, Y] - P[i, Y]
        ri = P[i, R]
        rj = P[j, R]
        brs[c] = ri + rj
        brm[c] = min(ri, rj)
        bvx[c] = P[i, VX] - P[j, VX]
        bvy[c] = P[i, VY] - P[j, VY]
        bw[c] = P[i, OM] * ri + P[j, OM] * rj
    return _contact_law(
        bdx[:nk], bdy[:nk], brs[:nk], brm[:nk], bvx[:nk], bvy[:nk], bw[:nk],
        EH[EHIST, b0:b1], EH[EGN, b0:b1], PF[0, b0:b1], PF[1, b0:b1], PF[2, b0:b1], par,
    )  # fmt: skip


@jit
def _scatter_block(b0, b1, rend, F, nbi, nbr, PF):
    """Add the forces of the entries b0 <= k < b1 to ``F`` in increasing ``k``: to the first
    disk always, to the second when it is below ``rend`` (Newton's third law; ``F[:, TQ]``
    receives the tangential-force sum, not yet the torque)."""
    bi = nbi[b0:b1]
    bj = nbr[b0:b1]
    px = PF[0, b0:b1]
    py = PF[1, b0:b1]
    pt = PF[2, b0:b1]
    for c in range(b1 - b0):
        i = np.uint32(bi[c])
        j = np.uint32(bj[c])
        fx = px[c]
        fy = py[c]
        ft = pt[c]
        F[i, FX] += fx
        F[i, FY] += fy
        F[i, TQ] += ft
        if j < rend:
            F[j, FX] -= fx
            F[j, FY] -= fy
            F[j, TQ] += ft


@jit
def _pair_block(k0, k1, rend, P, F, par, nbi, nbr, EH, PF):
    """Contact forces of the list entries k0 <= k < k1 (:func:`_law_block` on blocks of
    ``PAIR_BLOCK``), added to ``F`` in increasing ``k`` (:func:`_scatter_block`). Returns the
    number of overlaps above the limit."""
    nb = PAIR_BLOCK
    buf = np.empty((7, nb))
    nbad = 0
    for b0 in range(k0, k1, nb):
        b1 = min(b0 + nb, k1)
        nbad += _law_block(b0, b1, P, par, nbi, nbr, EH, PF, buf)
        _scatter_block(b0, b1, rend, F, nbi, nbr, PF)
    return nbad


@jit
def _zero_forces(i0, i1, F):
    """F[i] = 0 for the disks i0 <= i < i1 (before a range's force pass)."""
    for i in range(i0, i1):
        F[i, FX] = 0.0
        F[i, FY] = 0.0
        F[i, TQ] = 0.0


@jit
def _force_range(r, P, F, par, rstart, nbi, nbr, EH, PF, frng):
    """Forces of force range ``r`` (disks ``frng[r] <= i < frng[r+1]`` and their rows): zeroes
    ``F`` of its disks, computes the entries of its rows and adds every contribution that falls
    on its own disks (:func:`_pair_block`). A range writes only its own disks and entries, so
    ranges run in parallel without races."""
    i0 = frng[r]
    i1 = frng[r + 1]
    _zero_forces(i0, i1, F)
    return _pair_block(rstart[i0], rstart[i1], i1, P, F, par, nbi, nbr, EH, PF)


# claim word of a force range in the one-region driver: blocks [front, back) not yet taken,
# tagged with the step (a thief never takes a block of another step's word)
CLAIM_BITS = 20
CLAIM_MASK = (1 << CLAIM_BITS) - 1
TAG_SHIFT = 2 * CLAIM_BITS
TAG_MASK = (1 << 23) - 1


@jit(inline="always")
def _claim_word(step, front, back):
    return ((step & TAG_MASK) << TAG_SHIFT) | (back << CLAIM_BITS) | front


@jit
def _force_owner(r, step, P, F, par, rstart, nbi, nbr, EH, PF, frng, red, widx, bdone, boff,
                 init):  # fmt: skip
    """Forces of force range ``r`` by its owner thread, as :func:`_force_range`, but block by
    block with claims: the owner takes blocks of ``PAIR_BLOCK`` entries from the front of the
    claim word ``red[widx]``, other threads may take them from the back
    (:func:`_force_steal`). The owner adds the stolen blocks' forces (once their flags
    ``bdone[boff + b]`` show ``step``) after its own, so every disk still receives its entries
    in increasing ``k``. ``init``: open the claim word for ``step`` with every block (False
    only in tests that take blocks before the owner starts). Returns the number of overlaps
    above the limit in the owner's blocks."""
    i0 = frng[r]
    i1 = frng[r + 1]
    _zero_forces(i0, i1, F)
    e0 = rstart[i0]
    e1 = rstart[i1]
    nb = PAIR_BLOCK
    nblk = (e1 - e0 + nb - 1) // nb
    if init:
        _atomic_store(red, widx, _claim_word(step, 0, nblk))
    buf = np.empty((7, nb))
    nbad = 0
    own = 0
    while True:
        v = _atomic_load(red, widx)
        front = v & CLAIM_MASK
        if front >= (v >> CLAIM_BITS) & CLAIM_MASK:
            break
        if not _compare_and_swap(red, widx, v, v + 1):
            continue
        own = front + 1
        b0 = e0 + front * nb
        b1 = min(b0 + nb, e1)
        nbad += _law_block(b0, b1, P, par, nbi, nbr, EH, PF, buf)
        _scatter_block(b0, b1, i1, F, nbi, nbr, PF)
    for blk in range(own, nblk):  # stolen: computed elsewhere, added here in order
        _wait_for(bdone, boff + blk, step)
        b0 = e0 + blk * nb
        _scatter_block(b0, min(b0 + nb, e1), i1, F, nbi, nbr, PF)
    return nbad


@jit
def _force_steal(r, step, P, par, rstart, nbi, nbr, EH, PF, frng, red, widx, bdone, boff):
    """Take blocks of force range ``r`` from the back of its claim word while there are any
    (see :func:`_force_owner`): contact law only (``PF``, ``EH``), then the block's flag
    ``bdone[boff + b] = step``. Returns (blocks taken, overlaps above the limit)."""
    v = _atomic_load(red, widx)
    if (v >> TAG_SHIFT) != (step & TAG_MASK) or (v & CLAIM_MASK) >= (v >> CLAIM_BITS) & CLAIM_MASK:
        return 0, 0
    e0 = rstart[frng[r]]
    e1 = rstart[frng[r + 1]]
    nb = PAIR_BLOCK
    buf = np.empty((7, nb))
    taken = 0
    nbad = 0
    while True:
        v = _atomic_load(red, widx)
        back = (v >> CLAIM_BITS) & CLAIM_MASK
        if (v >> TAG_SHIFT) != (step & TAG_MASK) or (v & CLAIM_MASK) >= back:
            break
        if not _compare_and_swap(red, widx, v, v - (1 << CLAIM_BITS)):
            continue
        blk = back - 1
        b0 = e0 + blk * nb
        nbad += _law_block(b0, min(b0 + nb, e1), P, par, nbi, nbr, EH, PF, buf)
        _publish(bdone, boff + blk, step)
        taken += 1
    return taken, nbad


@pjit
def _force_par(P, F, par, rstart, nbi, nbr, EH, PF, frng):
    """:func:`_force_range` for every force range, in parallel."""
    nbad = 0
    for r in prange(frng.shape[0] - 1):
        nbad += _force_range(r, P, F, par, rstart, nbi, nbr, EH, PF, frng)
    return nbad


@jit
def _pair_forces(nth, P, F, par, rstart, nbi, nbr, EH, PF, frng):
    """Contact force of every list entry (force ON i BY j; updates the tangential history) and
    its sums into ``F``.

    One thread: every contribution added in increasing ``k`` (Newton's third law on the way).
    More: the force ranges in parallel (:func:`_force_range`); the disks that receive entries
    from an earlier range get their sums redone in :func:`_step_range`. Returns the number of
    contacts whose overlap exceeds ``OVLIM * min(r_i, r_j)``.
    """
    n = P.shape[0]
    if nth > 1:
        return _force_par(P, F, par, rstart, nbi, nbr, EH, PF, frng)
    _zero_forces(0, n, F)
    return _pair_block(0, rstart[n], n, P, F, par, nbi, nbr, EH, PF)


@jit
def _top_forces(it0, n, rstart, tstart, tidx, PF):
    """Force by the grains ON the top wall: the sum over its disks of the forces gathered as in
    :func:`_step_range` (the same per-disk values, summed in disk order)."""
    # the per-disk sum is written out here and in _step_range rather than shared through a
    # helper: numba reference-counts the array arguments of every call made inside a loop
    sx = 0.0
    sy = 0.0
    for i in range(it0, n):
        fx = 0.0
        fy = 0.0
        for a in range(tstart[i], tstart[i + 1]):
            k = tidx[a]
            fx -= PF[0, k]
            fy -= PF[1, k]
        for k in range(rstart[i], rstart[i + 1]):
            fx += PF[0, k]
            fy += PF[1, k]
        sx += fx
        sy += fy
    return sx, sy


@jit
def _wall_update(fxw, fyw, wall, par, mode):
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


@jit
def _step_range(i0, i1, gather, drift, nf, it0, P, F, x0top, wall, par, rstart, tstart, tidx, PF,
                bnd, b0, b1, xref, yref):  # fmt: skip
    """Disks i0 <= i < i1: with ``gather``, complete their forces (the disks ``bnd[b0:b1]``,
    which receive entries of rows outside the range, get their sums redone from the list in
    increasing ``k``: transposed entries, then their own row, the order of the 1-thread
    scatter), form the torque and apply the second half kick; then (``drift``) the first half
    kick and drift of the next step, wall disks moved as prescribed. Returns (disks that moved
    more than skin/2 since the last build, disks with a non-finite position).

    Plain loops without helper calls (numba reference-counts the array arguments of calls made
    inside a serial loop, which costs more than the loop body), flowing and wall disks apart,
    branch-free updates.
    """
    dt = par[P_DT]
    h = 0.5 * dt
    L = par[P_LX]
    half = 0.5 * L
    lim = 0.5 * par[P_SKIN]
    lim2 = lim * lim
    nmove = 0
    nnan = 0
    if gather:
        for b in range(b0, b1):
            j = bnd[b]
            sx = 0.0
            sy = 0.0
            st = 0.0
            for a in range(tstart[j], tstart[j + 1]):
                k = tidx[a]
                sx -= PF[0, k]
                sy -= PF[1, k]
                st += PF[2, k]
            for k in range(rstart[j], rstart[j + 1]):
                sx += PF[0, k]
                sy += PF[1, k]
                st += PF[2, k]
            F[j, FX] = sx
            F[j, FY] = sy
            F[j, TQ] = st
    # the disk loops run over slices from 0, so that LLVM sees non-negative indices and drops
    # numba's negative-index wraparound from every access
    i2 = max(i0, min(i1, nf))
    Pd = P[i0:i2]
    Fd = F[i0:i2]
    xr = xref[i0:i2]
    yr = yref[i0:i2]
    nd = i2 - i0
    if gather:
        Fg = F[i0:i1]
        Pg = P[i0:i1]
        for c in range(i1 - i0):
            Fg[c, TQ] = Pg[c, R] * Fg[c, TQ]
    # one branch-free loop for every combination: a half kick times 0 adds exactly 0, and so
    # does a drift over 0 * dt
    c2 = 1.0 if gather else 0.0
    c1 = 1.0 if drift else 0.0
    dt1 = c1 * dt
    for c in range(nd):
        ax = h * Pd[c, IM] * Fd[c, FX]
        ay = h * Pd[c, IM] * Fd[c, FY]
        aw = h * Pd[c, II] * Fd[c, TQ]
        vx = (Pd[c, VX] + c2 * ax) + c1 * ax
        vy = (Pd[c, VY] + c2 * ay) + c1 * ay
        Pd[c, OM] = (Pd[c, OM] + c2 * aw) + c1 * aw
        xn = Pd[c, X] + dt1 * vx
        xn = xn - L if xn >= L else xn
        xn = xn + L if xn < 0.0 else xn
        yn = Pd[c, Y] + dt1 * vy
        Pd[c, VX] = vx
        Pd[c, VY] = vy
        Pd[c, X] = xn
        Pd[c, Y] = yn
        nnan += 0 if (abs(xn) < 1e12) & (abs(yn) < 1e12) else 1
        dx = _min_image(xn - xr[c], L, half)
        dy = yn - yr[c]
        nmove += 1 if dx * dx + dy * dy > lim2 else 0
    if not drift:
        return 0, 0
    shift = wall[W_SHIFT]
    for i in range(max(i0, it0), i1):
        xn = x0top[i - it0] + shift
        xn = xn - L if xn >= L else xn
        P[i, X] = xn
        P[i, Y] = wall[W_H]
        P[i, VX] = par[P_VTOP]
        P[i, VY] = wall[W_VH]
        P[i, OM] = 0.0
        nnan += 0 if (abs(xn) < 1e12) & (abs(wall[W_H]) < 1e12) else 1
        dx = _min_image(xn - xref[i], L, half)
        dy = P[i, Y] - yref[i]
        nmove += 1 if dx * dx + dy * dy > lim2 else 0
    return nmove, nnan


@pjit
def _step_par(gather, drift, nf, it0, P, F, x0top, wall, par, rstart, tstart, tidx, PF, frng,
              bnd, bstart, xref, yref):  # fmt: skip
    """:func:`_step_range` for every force range, in parallel."""
    nmove = 0
    nnan = 0
    for r in prange(frng.shape[0] - 1):
        a, b = _step_range(frng[r], frng[r + 1], gather, drift, nf, it0, P, F, x0top, wall, par,
                           rstart, tstart, tidx, PF, bnd, bstart[r], bstart[r + 1], xref,
                           yref)  # fmt: skip
        nmove += a
        nnan += b
    return nmove, nnan


@jit
def _step_disks(nth, gather, drift, nf, it0, P, F, x0top, wall, par, rstart, tstart, tidx, PF,
                frng, bnd, bstart, xref, yref):  # fmt: skip
    """The per-disk part of a step (:func:`_step_range`): all disks at once with one thread, the
    force ranges in parallel with more."""
    if nth > 1:
        return _step_par(gather, drift, nf, it0, P, F, x0top, wall, par, rstart, tstart, tidx,
                         PF, frng, bnd, bstart, xref, yref)  # fmt: skip
    return _step_range(0, P.shape[0], gather, drift, nf, it0, P, F, x0top, wall, par, rstart,
                       tstart, tidx, PF, bnd, 0, 0, xref, yref)  # fmt: skip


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
            j = nbr[k]
            dx = _min_image(P[j, X] - P[i, X], L, half)
            dy = P[j, Y] - P[i, Y]
            rs = P[i, R] + P[j, R]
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
            dx = _min_image(P[j, X] - P[i, X], L, half)
            dy = P[j, Y] - P[i, Y]
            rs = P[i, R] + P[j, R]
            r2 = dx * dx + dy * dy
            if r2 >= rs * rs:
                continue
            d = math.sqrt(r2)
            nx = dx / d
            ny = dy / d
            out_i[c, 0] = i
            out_i[c, 1] = j
            out_f[c, 0] = PF[0, k]
            out_f[c, 1] = PF[1, k]
            out_f[c, 2] = dx
            out_f[c, 3] = dy
            out_f[c, 4] = -(PF[0, k] * nx + PF[1, k] * ny)
            out_f[c, 5] = PF[2, k]
            out_f[c, 6] = rs - d
            c += 1
    return c


# ----------------------------------------------------------------------------- stepping


@jit
def _advance(
    nsteps, mode, nth, nf, it0, P, F, mass, ids, x0top, wall, par, ctr, W, rstart, nbr, nbi, EH,
    PF, tstart, tidx, frng, bnd, bstart, xref, yref, ts_every, ts, nts,
):  # fmt: skip
    """Advance up to ``nsteps`` steps; return (status, steps done, timeseries rows written).

    Starts from ``x_n, v_n, F_n`` and leaves ``x_{n+k}, v_{n+k}, F_{n+k}``. Every step whose
    number is a multiple of ``ts_every`` appends a row to ``ts`` (at most ``nts`` rows; the
    caller sizes the call). ``mode``: wall law of :func:`_wall_update`; ``nth``: threads (1:
    serial kernels). On an error ``ctr[C_ERRSTEP]`` holds the step at which it was detected.
    """
    n = P.shape[0]
    done = 0
    rows = 0
    need_kd = True
    nmove = 0
    nnan = 0
    while done < nsteps:
        if need_kd:
            sx, sy = _top_forces(it0, n, rstart, tstart, tidx, PF)
            _wall_update(sx, sy, wall, par, mode)
            nmove, nnan = _step_disks(nth, False, True, nf, it0, P, F, x0top, wall, par, rstart,
                                      tstart, tidx, PF, frng, bnd, bstart, xref,
                                      yref)  # fmt: skip
        step = ctr[C_STEP] + 1
        if nnan > 0:
            ctr[C_ERRSTEP] = step
            return ERR_NAN, done, rows
        if nmove > 0:
            st = _rebuild(nth, P, F, mass, ids, nf, par, W, rstart, nbr, nbi, EH, tstart, tidx,
                          frng, bnd, bstart, xref, yref)  # fmt: skip
            ctr[C_BUILDS] += 1
            if st != OK:
                ctr[C_ERRSTEP] = step
                return st, done, rows
        nbad = _pair_forces(nth, P, F, par, rstart, nbi, nbr, EH, PF, frng)
        if nbad > 0:
            ctr[C_ERRSTEP] = step
            return ERR_OVERLAP, done, rows
        ctr[C_STEP] = step
        done += 1
        sample = ts_every > 0 and step % ts_every == 0
        if done < nsteps and not sample:
            sx, sy = _top_forces(it0, n, rstart, tstart, tidx, PF)
            _wall_update(sx, sy, wall, par, mode)
            nmove, nnan = _step_disks(nth, True, True, nf, it0, P, F, x0top, wall, par, rstart,
                                      tstart, tidx, PF, frng, bnd, bstart, xref,
                                      yref)  # fmt: skip
            need_kd = False
        else:
            _step_disks(nth, True, False, nf, it0, P, F, x0top, wall, par, rstart, tstart, tidx,
                        PF, frng, bnd, bstart, xref, yref)  # fmt: skip
            need_kd = True
            if sample and rows < nts:
                _sample(ts[rows], nf, it0, P, F, mass, par, wall, rstart, nbr, ctr)
                rows += 1
    return OK, done, rows


#: int64 words per thread in the reduction buffer of :func:`_advance_par` (own cache lines:
#: two sets of reduction slots, used alternately, and the force-done signal)
RED_STRIDE = 16
R_FLAG = 8  # word of a thread's slots holding the last step whose forces it has finished
R_CLAIM = 9  # the claim word of the thread's force range (_force_owner)
# status of _advance_par when its threads could not all run at once (nothing was changed)
NOT_RUN = -1


@jit
def _advance_thread(
    t, nth, nsteps, mode, nf, it0, P, F, mass, ids, x0top, wall, par, ctr, W, rstart, nbr, nbi,
    EH, PF, tstart, tidx, frng, bnd, bstart, xref, yref, ts_every, ts, nts, sync, red, bdone,
    out, wcs, wci, wperm, wtc, wtmp, wos, won, woh, winfo,
):  # fmt: skip
    """Thread ``t`` of :func:`_advance_par`: the steps of :func:`_advance` on force range ``t``
    (``frng`` holds ``nth`` ranges).

    Per step: forces of the range's rows; force completion, kicks and drift of the range's
    flowing disks past its last boundary disk (their forces are complete); then, once every
    earlier range has signalled its forces done (their rows hold the other entries on this
    range's boundary disks), the same for the boundary disks and those before them, and the
    wall disks; then one barrier, where the sums of the moved, non-finite and overlapping
    counts are reduced. Waiting only for the boundary part absorbs most of the step-to-step
    jitter of the two threads' force passes, and a thread that waits takes blocks of force
    work from the back of the range it waits for (:func:`_force_steal`); before the barrier,
    a thread that is done helps the later ranges the same way. The list build, when due, runs
    in phases between barriers: sort and old-list copy by thread 0, rows and entries by all
    threads, transpose and ranges by thread 0. The top wall is moved by thread ``nth - 1``,
    whose range holds the wall disks. Every decision (rebuild, blow-up, end) comes from sums read
    after a barrier, so all threads take the same path. The reduction slots alternate between
    two sets, so a thread that runs ahead never overwrites sums another is still reading.
    Thread 0 writes ``ctr``, the timeseries and ``out = (status, steps done, rows)``.
    """
    if not _check_in(sync, nth, CHECKIN_SPINS):
        return
    n = P.shape[0]
    cap = nbr.shape[0]
    mover = nth - 1
    rb = t * RED_STRIDE
    maxb = bdone.shape[0] // nth
    step0 = ctr[C_STEP]
    step = step0
    done = 0
    rows = 0
    phase = 0  # reductions so far: slot set phase & 1
    need_kd = True
    nmove = 0
    nnan = 0
    status = OK
    while done < nsteps:
        step = step0 + done + 1
        if need_kd:
            if t == mover:
                sx, sy = _top_forces(it0, n, rstart, tstart, tidx, PF)
                _wall_update(sx, sy, wall, par, mode)
            a, b = _step_range(frng[t], frng[t + 1], False, True, nf, it0, P, F, x0top, wall, par,
                               rstart, tstart, tidx, PF, bnd, bstart[t], bstart[t + 1], xref,
                               yref)  # fmt: skip
            q0 = 4 * (phase & 1)
            red[rb + q0] = a
            red[rb + q0 + 1] = b
            red[rb + q0 + 2] = 0
            _barrier(sync, nth)
            nmove = 0
            nnan = 0
            for q in range(nth):
                nmove += red[q * RED_STRIDE + q0]
                nnan += red[q * RED_STRIDE + q0 + 1]
            phase += 1
        if nnan > 0:
            status = ERR_NAN
            break
        if nmove > 0:
            # the list build: sort and old-list copy by thread 0, rows and entries by all
            # threads (cells and disks split in nth chunks), transpose and ranges by thread 0
            if t == 0:
                st, cst, ncx, ncy = _rebuild_begin(P, F, mass, ids, nf, par, rstart, nbr, EH,
                                                   wci, wperm, wos, won, woh)  # fmt: skip
                ncell = cst.shape[0] - 1
                winfo[0] = ncx
                winfo[1] = ncy
                winfo[2] = ncell
                winfo[3] = 1 if ncell < wcs.shape[0] else 0
                if st == OK and winfo[3] == 1:
                    for c in range(ncell + 1):
                        wcs[c] = cst[c]
                elif st == OK:  # more cells than the shared buffer holds: finish alone
                    nover = _rows_range(0, ncell, nf, P, par, cst, wci, ncx, ncy, W, wtmp, wtc)
                    st = ERR_ROW_OVERFLOW if nover > 0 else _rebuild_starts(wtc, rstart, cap)
                    if st == OK:
                        _fill_range(0, n, nf, mass, par, W, wtmp, rstart, nbr, nbi, EH, wperm,
                                    wos, won, woh)  # fmt: skip
                        _rebuild_end(nf, P, rstart, nbr, nbi, tstart, tidx, frng, bnd, bstart,
                                     xref, yref)  # fmt: skip
                sync[S_STATUS] = st
                ctr[C_BUILDS] += 1
            _barrier(sync, nth)
            if sync[S_STATUS] != OK:
                status = sync[S_STATUS]
                break
            if winfo[3] == 1:
                c0, c1 = _chunk(t, nth, winfo[2])
                q0 = 4 * (phase & 1)
                red[rb + q0 + 3] = _rows_range(c0, c1, nf, P, par, wcs, wci, winfo[0], winfo[1],
                                               W, wtmp, wtc)  # fmt: skip
                _barrier(sync, nth)
                nover = 0
                for q in range(nth):
                    nover += red[q * RED_STRIDE + q0 + 3]
                phase += 1
                if t == 0:
                    sync[S_STATUS] = (ERR_ROW_OVERFLOW if nover > 0
                                      else _rebuild_starts(wtc, rstart, cap))  # fmt: skip
                _barrier(sync, nth)
                if sync[S_STATUS] != OK:
                    status = sync[S_STATUS]
                    break
                d0, d1 = _chunk(t, nth, n)
                _fill_range(d0, d1, nf, mass, par, W, wtmp, rstart, nbr, nbi, EH, wperm, wos, won,
                            woh)  # fmt: skip
                _barrier(sync, nth)
                if t == 0:
                    _rebuild_end(nf, P, rstart, nbr, nbi, tstart, tidx, frng, bnd, bstart, xref,
                                 yref)  # fmt: skip
                _barrier(sync, nth)
        nbad = _force_owner(t, step, P, F, par, rstart, nbi, nbr, EH, PF, frng, red, rb + R_CLAIM,
                            bdone, t * maxb, True)  # fmt: skip
        _publish(red, rb + R_FLAG, step)
        sample = ts_every > 0 and step % ts_every == 0
        drift = done + 1 < nsteps and not sample
        # flowing disks past the last boundary disk first: their forces are complete
        i0 = frng[t]
        i1 = frng[t + 1]
        b0 = bstart[t]
        b1 = bstart[t + 1]
        bf = b0
        while bf < b1 and bnd[bf] < nf:
            bf += 1
        kb = bnd[bf - 1] + 1 if bf > b0 else i0
        a, b = _step_range(kb, min(i1, nf), True, drift, nf, it0, P, F, x0top, wall, par,
                           rstart, tstart, tidx, PF, bnd, bf, bf, xref, yref)  # fmt: skip
        # then, once the earlier ranges' forces are done, the boundary disks before them
        for q in range(t):  # while waiting, take blocks of that range
            while _atomic_load(red, q * RED_STRIDE + R_FLAG) < step:
                taken, nb2 = _force_steal(q, step, P, par, rstart, nbi, nbr, EH, PF, frng, red,
                                          q * RED_STRIDE + R_CLAIM, bdone, q * maxb)  # fmt: skip
                nbad += nb2
                if taken == 0:
                    _cpu_relax()
        a2, b2 = _step_range(i0, kb, True, drift, nf, it0, P, F, x0top, wall, par, rstart,
                             tstart, tidx, PF, bnd, b0, bf, xref, yref)  # fmt: skip
        a += a2
        b += b2
        if drift and t == mover:
            sx, sy = _top_forces(it0, n, rstart, tstart, tidx, PF)
            _wall_update(sx, sy, wall, par, mode)
        if i1 > nf:  # the last range: the walls
            a2, b2 = _step_range(nf, i1, True, drift, nf, it0, P, F, x0top, wall, par, rstart,
                                 tstart, tidx, PF, bnd, bf, b1, xref, yref)  # fmt: skip
            a += a2
            b += b2
        for q in range(t + 1, nth):  # help the later ranges still in their force pass
            taken, nb2 = _force_steal(q, step, P, par, rstart, nbi, nbr, EH, PF, frng, red,
                                      q * RED_STRIDE + R_CLAIM, bdone, q * maxb)  # fmt: skip
            nbad += nb2
        q0 = 4 * (phase & 1)
        red[rb + q0] = a
        red[rb + q0 + 1] = b
        red[rb + q0 + 2] = nbad
        _barrier(sync, nth)
        nmove = 0
        nnan = 0
        nbad = 0
        for q in range(nth):
            nmove += red[q * RED_STRIDE + q0]
            nnan += red[q * RED_STRIDE + q0 + 1]
            nbad += red[q * RED_STRIDE + q0 + 2]
        phase += 1
        if nbad > 0:
            status = ERR_OVERLAP
            break
        done += 1
        if t == 0:
            ctr[C_STEP] = step
        need_kd = not drift
        if sample and rows < nts:
            if t == 0:
                _sample(ts[rows], nf, it0, P, F, mass, par, wall, rstart, nbr, ctr)
            rows += 1
            _barrier(sync, nth)  # the row is read before the wall moves on
    if t == 0:
        if status != OK:
            ctr[C_ERRSTEP] = step
        out[0] = status
        out[1] = done
        out[2] = rows


@pjit
def _advance_par(
    nsteps, mode, nth, nf, it0, P, F, mass, ids, x0top, wall, par, ctr, W, rstart, nbr, nbi, EH,
    PF, tstart, tidx, frng, bnd, bstart, xref, yref, ts_every, ts, nts, sync, red, bdone, out,
    wcs, wci, wperm, wtc, wtmp, wos, won, woh, winfo,
):  # fmt: skip
    """:func:`_advance` with ``nth`` threads in one parallel region (:func:`_advance_thread`
    each, one force range per thread, spin barriers between the phases) instead of two regions
    per step. Same operations in the same order: the result is bit-identical to
    :func:`_advance`. Needs ``numba.get_num_threads() == nth``, ``frng.shape[0] == nth + 1``,
    ``sync`` zeros of :data:`granflow.dem._sync.SYNC_SIZE`, ``red`` of ``nth * RED_STRIDE`` and
    ``out[0] = NOT_RUN``; ``out`` is left at ``NOT_RUN`` (and nothing changed) when the threads
    could not all run at once."""
    for t in prange(nth):
        _advance_thread(t, nth, nsteps, mode, nf, it0, P, F, mass, ids, x0top, wall, par, ctr, W,
                        rstart, nbr, nbi, EH, PF, tstart, tidx, frng, bnd, bstart, xref, yref,
                        ts_every, ts, nts, sync, red, bdone, out, wcs, wci, wperm, wtc, wtmp,
                        wos, won, woh, winfo)  # fmt: skip


@jit
def _init_forces(nf, it0, P, F, mass, ids, x0top, wall, par, W, rstart, nbr, nbi, EH, PF, tstart,
                 tidx, frng, bnd, bstart, xref, yref):  # fmt: skip
    """Build the list and compute F_0 (no kick); return a status code."""
    st = _rebuild(1, P, F, mass, ids, nf, par, W, rstart, nbr, nbi, EH, tstart, tidx, frng, bnd,
                  bstart, xref, yref)  # fmt: skip
    if st != OK:
        return st
    nbad = _pair_forces(1, P, F, par, rstart, nbi, nbr, EH, PF, frng)
    # the force part of a step; nf = 0: no disk is kicked
    _step_disks(1, True, False, 0, it0, P, F, x0top, wall, par, rstart, tstart, tidx, PF, frng,
                bnd, bstart, xref, yref)  # fmt: skip
    if nbad > 0:
        return ERR_OVERLAP
    return OK
