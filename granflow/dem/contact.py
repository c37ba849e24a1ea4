r"""The contact law: normal spring-dashpot, tangential spring with Coulomb truncation, torques.

Contract: this module holds the law and every rule it needs. :func:`_gamma_n` is the pair's
normal damping (the m_eff rule: a wall disk counts as infinite mass), which the list build
keeps per entry (:func:`granflow.dem.neighbours._fill_range` into ``EH[GAMMA_N]``);
:func:`_contact_law` evaluates the law on blocks of pairs held in plain 1D arrays;
:func:`_range_forces` computes every list entry of a range of rows (the force ON ``i`` BY
``j`` into ``PF``, the spring into ``EH``) and adds the forces that fall on the range's own
disks to ``F`` in increasing entry index ``k``; :func:`_disk_force_sum` is the sum of the list
forces on one disk in that same order (used to redo the sums of a range's boundary disks and
for the force on the wall disks, :func:`granflow.dem.wall._wall_forces`);
:func:`_complete_forces` redoes the sums of disks that also receive entries from other ranges,
and forms the torques. The state is that of :mod:`granflow.dem.state`.

The model (docs/dem.md; Artoni & Richard, PRE 91, 032202 (2015), section IV.A), for disks
``i``, ``j`` with overlap ``delta = r_i + r_j - |x_j - x_i|``, ``n`` the unit vector from ``i``
to ``j`` and ``t = (-n_y, n_x)``:

.. math::

    v_n = (v_i - v_j) \cdot n, \qquad v_t = (v_i - v_j) \cdot t + \omega_i r_i + \omega_j r_j,

    F_n = k_n \delta + \gamma_n v_n, \qquad
    \gamma_n = c(e_n) \sqrt{k_n m_{\rm eff}}, \quad c(e) = -2 \ln e / \sqrt{\pi^2 + \ln^2 e},

    \xi_t \leftarrow \xi_t + v_t\,dt, \qquad F_t = -k_t \xi_t - \gamma_t v_t,
    \quad |F_t| \le \mu |F_n|

(else ``F_t = ±mu |F_n|`` and ``xi_t = -(F_t + gamma_t v_t) / k_t``, the Coulomb truncation),

force on ``i``: ``-F_n n + F_t t`` (on ``j`` the opposite), torque ``r_i F_t`` on ``i`` and
``r_j F_t`` on ``j``. The dashpot is not clipped (the restitution is then exactly ``e_n``);
out of contact the force and the spring are 0.

Energy terms of a contact (:func:`_energy_terms`, written at snapshots only, never in the
step). The force on ``i`` is ``-F_n n + F_t t`` and on ``j`` the opposite, with torques
``r_i F_t``, ``r_j F_t``; the power the contact force puts into the kinetic energy of the pair
is therefore

.. math::

    -F_n n \cdot (v_i - v_j) + F_t [t \cdot (v_i - v_j) + \omega_i r_i + \omega_j r_j]
    = -F_n v_n + F_t v_t .

With :math:`\dot\delta = v_n` the normal part is :math:`-F_n v_n = -\frac{d}{dt}(k_n
\delta^2/2) - \gamma_n v_n^2`: the normal spring stores :math:`E_n = k_n \delta^2 / 2`
(``energy_n``) and the normal dashpot dissipates :math:`D_n = \gamma_n v_n^2` (``power_n``;
the paper's normal force, Artoni & Richard section IV.A, with the damping
:math:`\gamma_n = c(e_n)\sqrt{k_n m_{\rm eff}}` of the pair, i.e. LAMMPS' ``m_eff gamma_n
v_n^2`` with its per-mass gamma). Over a whole binary collision (no overlap before and after)
:math:`\int D_n dt` is the kinetic energy lost, :math:`\frac12 m_{\rm eff} v^2 (1 - e_n^2)`.
Split the tangential force as the law does, :math:`F_t = -k_t \xi - \gamma_t v_t` (also when
truncated: the law then sets :math:`\xi = -(F_t + \gamma_t v_t)/k_t`). Then

.. math::

    -F_t v_t = \gamma_t v_t^2 + k_t \xi v_t .

:math:`D_t = \gamma_t v_t^2` is the tangential dashpot (``power_t``, 0 for the default
:math:`\gamma_t = 0`) and :math:`k_t \xi v_t` the power the relative motion puts into the
tangential spring, whose energy is :math:`E_t = k_t \xi^2 / 2` (``energy_t``, the spring as
stored). While the contact sticks, :math:`\dot\xi = v_t` and :math:`k_t \xi v_t =
\dot E_t`: nothing is lost, the energy is stored and given back as the spring unloads. While
it slides (:math:`|F_t| = \mu |F_n|`) the law truncates the trial spring
:math:`\xi' = \xi_{\rm old} + v_t dt` to the limit :math:`\xi`, discarding
:math:`k_t (\xi'^2 - \xi^2) / 2 = (k_t \xi v_t - k_t \xi \dot\xi)\,dt + O(dt^2)` per step
(:math:`\dot\xi = (\xi - \xi_{\rm old})/dt`, the motion of the limit): the sliding power is
the spring input less the elastic rate of the spring at the limit,
:math:`D_{\rm slip} = k_t \xi v_t - \dot E_t`, and ``power_slip`` holds it:
:math:`k_t \xi (v_t - \dot\xi)` with :math:`\xi = -(F_t + \gamma_t v_t)/k_t` and the limit's
motion :math:`\dot\xi = -(s \mu\, d|F_n|/dt + \gamma_t \dot v_t)/k_t`
(:math:`F_t = s\mu|F_n|`), :math:`\dot F_n = k_n v_n + \gamma_n \dot v_n`, the relative
accelerations from the forces of the last evaluation (:func:`_energy_terms`). Without the
second part (:math:`\mu^2 F_n \dot F_n / k_t` for :math:`\gamma_t = 0`, which vanishes at constant
:math:`F_n`, steady sliding) the snapshots saw 54 % of the ledger's sliding loss in a sheared
cell at V_top = 10 (a falling :math:`F_n` unloads sliding springs); with it 98 ± 6 %
(the study's ``dissipation_ledger`` check). In the law's continuous form, for every contact,
:math:`-F_n v_n + F_t v_t = -\dot E_n - D_n - D_t - k_t \xi v_t`, with
:math:`k_t \xi v_t = \dot E_t` while sticking and :math:`= D_{\rm slip} + \dot E_t` while
sliding.

The snapshot evaluates :math:`v_n, v_t` from the snapshot's own positions and velocities (the
full-step velocities of the particle table, not the half-step ones the force was computed
with: the two differ by :math:`O(dt)`); :math:`F_n, F_t` are the table's, :math:`\xi` the
stored spring, :math:`\delta` the overlap, the accelerations those of the last force
evaluation. Not counted here (left for the energy ledger): the spring energy :math:`E_t` that
is discarded when a contact opens (the spring is reset to 0).

The energy ledger (every step; docs/dem.md, "The energy ledger"). Velocity Verlet gives
:math:`v_{n \pm 1/2} = v_n \pm F_n dt / 2m` and :math:`x_n = x_{n-1} + v_{n-1/2} dt`, so over
the step from :math:`n-1` to :math:`n`, exactly,

.. math::

    \tfrac12 m (v_n^2 - v_{n-1}^2) = dt\,\tfrac12 (F_{n-1} + F_n) \cdot v_{n-1/2}
    + \tfrac{dt^2}{8m} (|F_n|^2 - |F_{n-1}|^2),

the trapezoid of the force against the velocity the positions moved with (the last term does not
accumulate), and likewise for the rotation. Split over the contacts, contact ``c`` does the work
:math:`dt\,\frac12 (f_{c,n-1} + f_{c,n}) \cdot g_{n-1/2}` on its pair (``g`` = the relative
velocity with the rotations, whose normal and tangential parts are the ``v_n``, ``v_t`` the law
evaluates at step ``n``). Term by term, with :math:`\xi_{\rm old}` the stored spring before the
step, :math:`\xi' = \xi_{\rm old} + v_t dt` the trial and :math:`\xi` the spring after it:

* normal spring: :math:`dt\,k_n \frac12(\delta_{n-1} + \delta_n) v_n` is
  :math:`k_n (\delta_n^2 - \delta_{n-1}^2)/2` up to :math:`O(dt^3)` a step (the elastic energy
  at the rows);
* normal dashpot: :math:`D_n = dt\,v_n \frac12 (\gamma_n v_{n,{\rm old}} + \gamma_n v_n)`,
  the force of the last evaluation kept per entry (``EH[DASH]``; 0 on the first step of a
  contact); the power at the force's own half-step velocity, :math:`\gamma_n v_n^2`, would
  miss by :math:`\gamma_n dt / 2 m_{\rm eff}` of a collision's loss;
* tangential dashpot: :math:`D_t = dt\,\gamma_t v_t^2` (left point, first order; 0 for the
  default :math:`\gamma_t = 0`);
* tangential spring and truncation: :math:`dt\,k_t v_t \frac12 (\xi_{\rm old} + \xi)
  = k_t (\xi^2 - \xi_{\rm old}^2)/2 + D_{\rm slip}` with
  :math:`D_{\rm slip} = k_t (\xi' - \xi)(\xi + \xi_{\rm old}) / 2`, exactly: 0 while the contact
  sticks (:math:`\xi = \xi'`), :math:`\mu F_n v_t dt` in steady sliding. The spring-energy
  difference :math:`k_t (\xi'^2 - \xi^2)/2` (the energy of the trial spring less that of the
  truncated one) is larger by :math:`k_t (\xi' - \xi)(\xi' - \xi_{\rm old})/2`, i.e. by
  :math:`v_t dt / 2 \xi` relative in steady sliding: it is not the work the integrator does;
* opening: when the pair separates the stored spring is reset, :math:`D_{\rm open} = k_t
  \xi_{\rm old}^2 / 2`.

So work in = :math:`D_n + D_t + D_{\rm slip} + D_{\rm open}` + Δ(kinetic + elastic) to the
remainders: the rotation of the contact frame over a step (the old force is paired with the
new normal and tangent, :math:`O(dt^2)` a step, first order over a run) and the left-point
:math:`D_t`. The terms of each entry come out of :func:`_contact_law`, summed
as integers (:data:`LEDGER_UNIT`) per range in :func:`_range_forces`, and over the ranges
(:func:`granflow.dem.step._add_ledger`): the same bits for any split into ranges.
"""

import math

import numpy as np

from granflow._numba import float_bits, jit
from granflow.dem.geometry import _min_image
from granflow.dem.state import (
    DASH,
    E_DN,
    E_DT,
    E_OPEN,
    E_SLIP,
    FT,
    FX,
    FY,
    GAMMA_N,
    HIST,
    OM,
    TQ,
    VX,
    VY,
    R,
    X,
    Y,
)

#: entries per block of the vectorised contact law (block buffers stay in L1)
PAIR_BLOCK = 256


def damping_coefficient_factor(e_n: float) -> float:
    """``c`` in ``gamma_n = c sqrt(k_n m_eff)`` giving restitution ``e_n`` (0 for ``e_n = 1``):
    the damped linear oscillator whose velocity ratio over one contact is ``e_n``."""
    if e_n >= 1.0:
        return 0.0
    le = math.log(e_n)
    return -2.0 * le / math.sqrt(math.pi**2 + le * le)


@jit(inline="always")
def _gamma_n(i, j, nf, mass, par):
    """gamma_n = c(e_n) sqrt(k_n m_eff) of the pair of flowing disk ``i`` and disk ``j``
    (``c`` = ``par[0].damping``, :func:`damping_coefficient_factor`): m_eff = m_i m_j /
    (m_i + m_j), or m_i when ``j >= nf`` is a wall disk (infinite mass)."""
    mi = mass[i]
    if j >= nf:
        meff = mi
    else:
        mj = mass[j]
        meff = mi * mj / (mi + mj)
    return par[0].damping * math.sqrt(par[0].k_n * meff)


#: the energy ledger's quantum: each entry's term of a step is summed as an integer multiple of
#: it (integer sums are exact and associative: the same for any order and number of threads),
#: 2^-36 P0 d^2 = 1.5e-11 (rounded to nearest: unbiased), for terms below 2^15 P0 d^2 per
#: entry and step (the normal dashpot's ~0.02 m v_n^2 at the defaults: v_n below ~10^3)
LEDGER_UNIT = 2.0**-36
_INV_UNIT = 2.0**36
#: ``x / LEDGER_UNIT + _ROUNDER`` is rounded to an integer k by the addition, and its bits are
#: those of ``_ROUNDER`` plus k (|k| < 2^51): vectorisable, no float-to-integer conversion
_ROUNDER = 1.5 * 2.0**52
_ROUNDER_BITS = np.array([_ROUNDER]).view(np.int64)[0]


#: relative tolerance of "at the Coulomb limit" for a snapshot's contact: the law sets
#: ``|F_t| = mu |F_n|`` exactly, the table's ``F_n`` is recomputed from the force vector
SLIP_TOL = 1e-9


@jit(inline="always")
def _energy_terms(dx, dy, rs, dvx, dvy, wsum, dax, day, dalpha, gn, xi, fn, ft, par):
    """Energy terms of one contact at a snapshot (module docstring): returns ``(D_n, D_t,
    D_slip, E_n, E_t)`` = ``(gamma_n v_n^2, gamma_t v_t^2, k_t xi (v_t - dxi/dt) at the
    Coulomb limit else 0, k_n delta^2 / 2, k_t xi^2 / 2)``, all 0 out of contact.

    Inputs: branch ``dx, dy`` (x_j - x_i), ``rs = r_i + r_j``, ``dvx, dvy`` (v_i - v_j),
    ``wsum = omega_i r_i + omega_j r_j``, ``dax, day`` (a_i - a_j) and ``dalpha`` (alpha_i r_i
    + alpha_j r_j), the accelerations of the last force evaluation (0 for wall disks), ``gn``
    (gamma_n of the pair), ``xi`` (the spring), ``fn``, ``ft`` (the normal and tangential
    force of the last force evaluation). At the limit ``xi = -(F_t + gamma_t v_t)/k_t`` with
    ``F_t = s mu |F_n|`` moves with the normal force: ``dxi/dt = -(s mu d|F_n|/dt + gamma_t
    dv_t/dt)/k_t``, ``dF_n/dt = k_n v_n + gamma_n dv_n/dt``, the relative accelerations from
    ``d/dt (dv . n) = da . n + dv . dn/dt`` with ``dn/dt = -(dv - v_n n)/|l|`` (and likewise
    along t, plus ``dalpha``)."""
    p = par[0]
    r2 = dx * dx + dy * dy
    if r2 >= rs * rs:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    d = math.sqrt(r2)
    nx = dx / d
    ny = dy / d
    delta = rs - d
    vn = dvx * nx + dvy * ny
    vt = dvy * nx - dvx * ny + wsum
    lim = p.mu * abs(fn)
    slip = 0.0
    if abs(ft) >= (1.0 - SLIP_TOL) * lim and p.k_t > 0.0:
        ndx = -(dvx - vn * nx) / d  # dn/dt
        ndy = -(dvy - vn * ny) / d
        an = dax * nx + day * ny + dvx * ndx + dvy * ndy
        at = day * nx - dax * ny + dvy * ndx - dvx * ndy + dalpha
        fn_dot = p.k_n * vn + gn * an
        s = 1.0 if ft >= 0.0 else -1.0
        sn = 1.0 if fn >= 0.0 else -1.0
        xi_dot = -(s * p.mu * sn * fn_dot + p.gamma_t * at) / p.k_t
        slip = p.k_t * xi * (vt - xi_dot)
    return (gn * vn * vn, p.gamma_t * vt * vt, slip, 0.5 * p.k_n * delta * delta,
            0.5 * p.k_t * xi * xi)  # fmt: skip


@jit(inline="always")
def _contact_law(dx, dy, rs, rmin, dvx, dvy, wsum, hist, gn, dash, fx, fy, ft, par):
    """:func:`_law_loop` on a block, compiled three times: with the tangential dashpot's ledger
    term; without it for ``gamma_t = 0`` (the default), where every entry's term is exactly 0
    (``0 * v_t^2``, for finite ``v_t``): its sum is then 0 without the work; and without the
    ledger (``par[0].ledger_off``, config ``energy_ledger = false``): the same forces and
    springs, bit for bit, no sums, ``dash`` not kept."""
    if par[0].ledger_off != 0:
        return _law_loop(dx, dy, rs, rmin, dvx, dvy, wsum, hist, gn, dash, fx, fy, ft, par,
                         False, False)  # fmt: skip
    if par[0].gamma_t != 0.0:
        return _law_loop(dx, dy, rs, rmin, dvx, dvy, wsum, hist, gn, dash, fx, fy, ft, par,
                         True, True)  # fmt: skip
    return _law_loop(dx, dy, rs, rmin, dvx, dvy, wsum, hist, gn, dash, fx, fy, ft, par,
                     True, False)  # fmt: skip


@jit(inline="always")
def _law_loop(dx, dy, rs, rmin, dvx, dvy, wsum, hist, gn, dash, fx, fy, ft, par, ledger, damped_t):
    """The law above on a block of pairs (1D arrays of equal length).

    Inputs: branch ``dx, dy`` (x_j - x_i), ``rs = r_i + r_j``, ``rmin = min(r_i, r_j)``,
    ``dvx, dvy`` (v_i - v_j), ``wsum = omega_i r_i + omega_j r_j``, ``gn`` (gamma_n); ``hist``
    (the spring) updated in place; outputs ``fx, fy`` (force on i by j) and ``ft`` (F_t).
    Branch-free (out of contact everything is multiplied by 0), so LLVM vectorises the loop.
    ``par``: the :data:`granflow.dem.state.PARAMS` record. Returns the number of contacts
    whose overlap exceeds ``overlap_limit * rmin`` and the block's four ledger sums (int64,
    in units of :data:`LEDGER_UNIT`; module docstring, "The energy ledger"): of dt v_n
    (gamma_n v_n + the last evaluation's ``dash``) / 2 (``dash`` then set to gamma_n v_n), dt
    gamma_t v_t^2, the truncation's k_t (xi' - xi)(xi + xi_old) / 2 and the opening's k_t
    xi_old^2 / 2. Each entry's term is rounded to an integer by adding :data:`_ROUNDER` and
    read off the sum's bits in the register (:func:`granflow._numba.float_bits`), so the sums
    are formed in the same vectorised loop. ``damped_t`` False (a constant of the inlined
    copy): the tangential dashpot's term is left out (its sum 0); ``ledger`` False: no term at
    all (every sum 0, ``dash`` untouched).
    """
    p = par[0]
    dt = p.dt
    kn = p.k_n
    kt = p.k_t
    gt = p.gamma_t
    mu = p.mu
    ovlim = p.overlap_limit
    ikt = 1.0 / kt if kt > 0.0 else 0.0
    nbad = 0
    qh = 0.5 * dt * _INV_UNIT
    qgt = gt * dt * _INV_UNIT
    qkt = 0.5 * kt * _INV_UNIT
    s0 = 0
    s1 = 0
    s2 = 0
    s3 = 0
    for c in range(dx.shape[0]):
        ex = dx[c]
        ey = dy[c]
        r2 = ex * ex + ey * ey
        touch = r2 < rs[c] * rs[c]
        on = 1.0 if touch else 0.0
        d = math.sqrt(r2)
        inv = 1.0 / d
        nx = ex * inv
        ny = ey * inv
        delta = rs[c] - d
        nbad += 1 if delta > ovlim * rmin[c] else 0
        vn = dvx[c] * nx + dvy[c] * ny
        vt = dvy[c] * nx - dvx[c] * ny + wsum[c]
        fd = gn[c] * vn * on
        fn = (kn * delta + gn[c] * vn) * on
        xo = hist[c]
        xi = (xo + vt * dt) * on
        ftrial = -kt * xi - gt * vt * on
        lim = mu * abs(fn)
        f = min(max(ftrial, -lim), lim)
        xn = xi if f == ftrial else -(f + gt * vt) * ikt
        hist[c] = xn
        fx[c] = -fn * nx - f * ny
        fy[c] = -fn * ny + f * nx
        ft[c] = f
        if ledger:
            s0 += float_bits(qh * (dash[c] + fd) * vn + _ROUNDER)
            dash[c] = fd
            if damped_t:
                s1 += float_bits(qgt * vt * vt * on + _ROUNDER)
            s2 += float_bits(qkt * (xi - xn) * (xn + xo) + _ROUNDER)
            # = qkt xo^2 (1 - on) bit for bit (the product is exact for on = 0, +0 for on = 1)
            s3 += float_bits((0.0 if touch else qkt * xo * xo) + _ROUNDER)
    if not ledger:
        return nbad, 0, 0, 0, 0
    off = dx.shape[0] * _ROUNDER_BITS
    return nbad, s0 - off, s1 - off if damped_t else 0, s2 - off, s3 - off


@jit(inline="always")
def _law_block(b0, b1, P, par, nbi, nbr, EH, PF, buf):
    """Contact law of the list entries b0 <= k < b1 (at most ``PAIR_BLOCK``): the two disks'
    geometry and velocities gathered into the rows of ``buf`` (shape (7, PAIR_BLOCK)), then
    :func:`_contact_law` on them, writing ``EH`` and ``PF``. Returns the number of overlaps
    above the limit and the block's four ledger sums in units of :data:`LEDGER_UNIT` (int64).
    Plain arrays, not the list's namedtuple. Inlined into :func:`_range_forces` (as are
    :func:`_contact_law` and :func:`_scatter_block`): a call per block reference-counts every
    array it passes, ~2 % of the force pass with the ledger's arrays."""
    L = par[0].L_x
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
        EH[HIST, b0:b1], EH[GAMMA_N, b0:b1], EH[DASH, b0:b1], PF[0, b0:b1], PF[1, b0:b1],
        PF[2, b0:b1], par,
    )  # fmt: skip


@jit(inline="always")
def _scatter_block(b0, b1, rend, F, nbi, nbr, PF):
    """Add the forces of the entries b0 <= k < b1 to ``F`` in increasing ``k``: to the first
    disk always, to the second when it is below ``rend`` (Newton's third law). The tangential
    forces go to ``F[:, FT]``; the torque is formed from their sum (:func:`_complete_forces`)."""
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
        F[i, FT] += ft
        if j < rend:
            F[j, FX] -= fx
            F[j, FY] -= fy
            F[j, FT] += ft


@jit
def _zero_forces(i0, i1, F):
    """F[i] = 0 for the disks i0 <= i < i1 (before a range's force pass)."""
    for i in range(i0, i1):
        F[i, FX] = 0.0
        F[i, FY] = 0.0
        F[i, TQ] = 0.0
        F[i, FT] = 0.0


@jit
def _range_forces(i0, i1, P, F, par, nl, led):
    """Forces of the rows i0 <= i < i1: zero ``F`` of those disks, the contact law of their
    list entries in blocks of ``PAIR_BLOCK`` (:func:`_law_block`), each block's forces added
    right after it to the disks below ``i1`` (:func:`_scatter_block`). With one range over all
    disks these are the complete force sums; a range writes only its own disks and entries.
    ``led`` (int64, :data:`granflow.dem.state.LEDGER_ROWS`) gets the range's ledger sums:
    integers, so the same in any order and for any split into ranges. Returns the number of
    overlaps above the limit."""
    _zero_forces(i0, i1, F)
    nbi = nl.nbi
    nbr = nl.nbr
    EH = nl.EH
    PF = nl.PF
    k0 = nl.rstart[i0]
    k1 = nl.rstart[i1]
    buf = np.empty((7, PAIR_BLOCK))
    nbad = 0
    qn = 0
    qt = 0
    qs = 0
    qo = 0
    for b0 in range(k0, k1, PAIR_BLOCK):
        b1 = min(b0 + PAIR_BLOCK, k1)
        nb, a, b, c, d = _law_block(b0, b1, P, par, nbi, nbr, EH, PF, buf)
        nbad += nb
        qn += a
        qt += b
        qs += c
        qo += d
        _scatter_block(b0, b1, i1, F, nbi, nbr, PF)
    led[E_DN] = qn
    led[E_DT] = qt
    led[E_SLIP] = qs
    led[E_OPEN] = qo
    return nbad


@jit(inline="always")
def _disk_force_sum(j, PF, rstart, tstart, tidx):
    """The list forces on disk ``j`` summed in increasing entry index ``k``, the order of the
    one-range sums of :func:`_scatter_block`: the entries where ``j`` is second (``tidx``, the
    transpose: minus their force), then its own row. Returns (fx, fy, sum of F_t)."""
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
    return sx, sy, st


@jit
def _complete_forces(i0, i1, F, P, nl, bnd, b0, b1):
    """Disks i0 <= i < i1 after their range's force pass: the disks ``bnd[b0:b1]``, which also
    receive entries of other ranges' rows, get their sums redone from the list
    (:func:`_disk_force_sum`); then every torque ``r F_t``."""
    PF = nl.PF
    tstart = nl.tstart
    tidx = nl.tidx
    rstart = nl.rstart
    for b in range(b0, b1):
        j = bnd[b]
        sx, sy, st = _disk_force_sum(j, PF, rstart, tstart, tidx)
        F[j, FX] = sx
        F[j, FY] = sy
        F[j, FT] = st
    Fg = F[i0:i1]
    Pg = P[i0:i1]
    for c in range(i1 - i0):
        Fg[c, TQ] = Pg[c, R] * Fg[c, FT]
