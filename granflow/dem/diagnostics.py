"""What the DEM reports of its state: timeseries rows and the contact table.

Contract: :func:`_sample` writes one timeseries row (columns :data:`TS_COLUMNS`) of the
current state; :func:`_contacts` writes the contacts (overlap > 0) of the current state, each
once, from the forces of the last force evaluation, with each contact's energy terms
(:func:`granflow.dem.contact._energy_terms`; computed here, at snapshots, never in the step).
Both read the structures of
:mod:`granflow.dem.state` and change nothing.
"""

import math

from granflow._numba import jit
from granflow.dem.contact import _energy_terms
from granflow.dem.geometry import _min_image
from granflow.dem.state import FX, FY, GAMMA_N, HIST, II, IM, OM, TQ, VX, VY, R, X, Y
from granflow.dem.wall import _wall_forces, _wall_interval_work

#: columns of the float output of :func:`_contacts`
CONTACT_FLOAT_COLUMNS = ("fx", "fy", "lx", "ly", "fn", "ft", "overlap", "power_n", "power_t",
                         "power_slip", "energy_n", "energy_t")  # fmt: skip

#: the energy ledger's timeseries columns (granflow.schema.TIMESERIES_COLUMNS says what they
#: are): cumulative wall work and dissipation by channel, instantaneous elastic energy
LEDGER_COLUMNS = ("work_top_shear", "work_top_normal", "work_bottom", "diss_normal",
                  "diss_tangential", "diss_slip", "diss_open", "elastic_normal",
                  "elastic_tangential")  # fmt: skip

#: the timeseries columns without the energy ledger (what the LAMMPS engine writes)
TS_STATE_COLUMNS = (
    "step",
    "t",
    "H",
    "P_w",
    "ke_trans",
    "ke_rot",
    "n_contacts",
    "F_shear_top",
    "F_shear_bottom",
)
#: timeseries columns written by _sample
TS_COLUMNS = (*TS_STATE_COLUMNS, *LEDGER_COLUMNS)


@jit(inline="always")
def _separation(P, i, j, L, half):
    """Branch x_j - x_i (minimum image), r_i + r_j and the squared distance."""
    dx = _min_image(P[j, X] - P[i, X], L, half)
    dy = P[j, Y] - P[i, Y]
    return dx, dy, P[i, R] + P[j, R], dx * dx + dy * dy


@jit
def _count_contacts(P, par, nl):
    """Number of list entries with positive overlap."""
    n = P.shape[0]
    L = par[0].L_x
    half = 0.5 * L
    rstart = nl.rstart
    nbr = nl.nbr
    nc = 0
    for i in range(n):
        for k in range(rstart[i], rstart[i + 1]):
            _dx, _dy, rs, r2 = _separation(P, i, nbr[k], L, half)
            nc += 1 if r2 < rs * rs else 0
    return nc


@jit
def _sample(row, disks, par, wall, nl, ctr):
    """One timeseries row: step, t, H, P_w (the y force of the grains on the top-wall disks per
    length), kinetic energies of the flowing disks (translation, rotation with I = m r^2 / 2),
    contacts, the x force of the grains on the top-wall disks and on the bottom-wall disks
    (in a steady state their sum vanishes on average: the grains' x momentum is constant).

    P_w and the two x forces are means over the steps since the last row (the wall record's
    sums, :func:`granflow.dem.wall._wall_update`, then reset): at V_top = 100 the wall force
    is non-zero in a sixth of the steps, so a sample at the row would see it poorly; the
    others are the state at the row. Before any step has been summed (the first row of a
    fresh system) the instantaneous values of the record stand in."""
    P = disks.P
    mass = disks.mass
    ket = 0.0
    ker = 0.0
    for i in range(disks.nf):
        ket += 0.5 * mass[i] * (P[i, VX] * P[i, VX] + P[i, VY] * P[i, VY])
        ker += 0.25 * mass[i] * P[i, R] * P[i, R] * P[i, OM] * P[i, OM]
    top = wall[0]
    if top.n_sum > 0:
        pw = top.P_w_sum / top.n_sum
        ftop = top.F_top_sum / top.n_sum
        fbot = top.F_bottom_sum / top.n_sum
    else:
        pw = top.P_w
        ftop = top.F_shear
        fbot = 0.0
    top.P_w_sum = 0.0
    top.F_top_sum = 0.0
    top.F_bottom_sum = 0.0
    top.n_sum = 0.0
    step = ctr[0].step
    row[0] = step
    row[1] = step * par[0].dt
    row[2] = top.H
    row[3] = pw
    row[4] = ket
    row[5] = ker
    row[6] = _count_contacts(P, par, nl)
    row[7] = ftop
    row[8] = fbot
    # the ledger: the wall work up to the last moved interval plus the interval ending now
    fxw, fyw = _wall_forces(disks.it0, P.shape[0], nl)
    wx, wy = _wall_interval_work(fxw, fyw, top, par[0].dt)
    c = ctr[0]
    row[9] = top.work_x + wx
    row[10] = top.work_y + wy
    row[11] = 0.0  # the bottom wall does not move
    row[12] = c.diss_n
    row[13] = c.diss_t
    row[14] = c.diss_slip
    row[15] = c.diss_open
    row[16], row[17] = _elastic_energy(P, par, nl)


@jit
def _elastic_energy(P, par, nl):
    """Energy stored in the springs of the list entries: (sum k_n delta^2 / 2 over the
    overlapping pairs, sum k_t xi^2 / 2 over the stored springs)."""
    n = P.shape[0]
    L = par[0].L_x
    half = 0.5 * L
    kn = par[0].k_n
    kt = par[0].k_t
    rstart = nl.rstart
    nbr = nl.nbr
    EH = nl.EH
    en = 0.0
    et = 0.0
    for i in range(n):
        for k in range(rstart[i], rstart[i + 1]):
            _dx, _dy, rs, r2 = _separation(P, i, nbr[k], L, half)
            if r2 < rs * rs:
                d = rs - math.sqrt(r2)
                en += 0.5 * kn * d * d
            et += 0.5 * kt * EH[HIST, k] * EH[HIST, k]
    return en, et


@jit
def _contacts(P, F, par, nl, out_i, out_f):
    """Contacts (overlap > 0) of the current state, each once.

    ``out_i[c] = (p, q)`` (slots), ``out_f[c]`` = :data:`CONTACT_FLOAT_COLUMNS`: force on p
    by q, branch x_q - x_p (minimum image), normal force (repulsive positive), tangential force
    along t = (-n_y, n_x), overlap, then the energy terms ``D_n, D_t, D_slip, E_n, E_t``
    (:func:`granflow.dem.contact._energy_terms`, from the current velocities). Returns the
    count (the outputs must hold every entry).
    """
    n = P.shape[0]
    L = par[0].L_x
    half = 0.5 * L
    rstart = nl.rstart
    nbr = nl.nbr
    PF = nl.PF
    EH = nl.EH
    c = 0
    for i in range(n):
        for k in range(rstart[i], rstart[i + 1]):
            j = nbr[k]
            dx, dy, rs, r2 = _separation(P, i, j, L, half)
            if r2 >= rs * rs:
                continue
            dist = math.sqrt(r2)
            nx = dx / dist
            ny = dy / dist
            out_i[c, 0] = i
            out_i[c, 1] = j
            out_f[c, 0] = PF[0, k]
            out_f[c, 1] = PF[1, k]
            out_f[c, 2] = dx
            out_f[c, 3] = dy
            fn = -(PF[0, k] * nx + PF[1, k] * ny)
            ft = PF[2, k]
            out_f[c, 4] = fn
            out_f[c, 5] = ft
            out_f[c, 6] = rs - dist
            # accelerations of the last force evaluation (1/m = 1/I = 0 for wall disks)
            dax = F[i, FX] * P[i, IM] - F[j, FX] * P[j, IM]
            day = F[i, FY] * P[i, IM] - F[j, FY] * P[j, IM]
            dalpha = F[i, TQ] * P[i, II] * P[i, R] + F[j, TQ] * P[j, II] * P[j, R]
            dn, dtn, ds, en, et = _energy_terms(
                dx, dy, rs, P[i, VX] - P[j, VX], P[i, VY] - P[j, VY],
                P[i, OM] * P[i, R] + P[j, OM] * P[j, R], dax, day, dalpha, EH[GAMMA_N, k],
                EH[HIST, k], fn, ft, par,
            )  # fmt: skip
            out_f[c, 7] = dn
            out_f[c, 8] = dtn
            out_f[c, 9] = ds
            out_f[c, 10] = en
            out_f[c, 11] = et
            c += 1
    return c
