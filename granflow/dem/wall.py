"""The top wall: the force of the grains on it, its laws of motion, the placing of its disks.

Contract: :func:`_wall_forces` sums the list forces on a range of wall disks;
:func:`_wall_update` records P_w and the shear force in the :data:`granflow.dem.state.WALL`
record, adds the work of the top wall on the grains over the interval it moved last to the
energy ledger (:func:`_wall_interval_work`: docs/dem.md, "The energy ledger"), adds P_w, the
shear force and the bottom wall's shear force to the record's sums (every step: the
timeseries rows hold their means over the steps since the last row, so a wall force that is
non-zero only during collisions is averaged over every step, not sampled at the rows), and
moves the wall over one step by one of the :class:`WallLaw` laws (the ``wall_law`` field of the
:data:`granflow.dem.state.PARAMS` record, beside the law's parameters);
:func:`_place_top_wall` puts the top-wall disks of a range where the wall is. The bottom wall
never moves.

The paper's law (Artoni & Richard 2015, section IV.A), explicit Euler, with P_w the force per
length with which the grains push the top wall up:

    dH/dt = (P_w - P0) L_x / g_p

(the paper writes P0 - P_w with tension-positive stresses). It is stable for the paper's g_p:
the dashpots of the wall contacts sum to Gamma ~ 0.2 g_p.
"""

from enum import IntEnum

from granflow._numba import jit
from granflow.dem.contact import _disk_force_sum
from granflow.dem.geometry import _min_image
from granflow.dem.state import OM, VX, VY, X, Y


class WallLaw(IntEnum):
    """How the top wall moves."""

    #: the paper's pressure control, dH/dt = (P_w - P0) L_x / g_p
    PAPER = 0
    #: dH/dt = ``compress_speed`` (the parameter record's field)
    PRESCRIBED = 1
    #: the preparation law: the paper's law split by time scale,
    #: dH/dt = (Pbar - P0) L_x / g_soft + (P_w - Pbar) L_x / g_fast, Pbar the running mean of
    #: P_w over tau (dPbar/dt = (P_w - Pbar) / tau), g_soft the current (small) g_p and g_fast
    #: the paper's. Fluctuations (collisions, elastic waves) meet the paper's stiff wall; the
    #: mean moves it with the soft g_soft. Both parts are stable, and since <Pbar> = <P_w> the
    #: fixed point is <P_w> = P0.
    PREPARATION = 2


_PRESCRIBED = int(WallLaw.PRESCRIBED)
_PAPER = int(WallLaw.PAPER)


@jit
def _wall_forces(i0, i1, nl):
    """Force by the grains ON the wall disks ``i0 <= i < i1`` (the top wall: ``it0, n``; the
    bottom wall: ``nf, it0``): the sum over the disks, in disk order, of their list forces
    (:func:`granflow.dem.contact._disk_force_sum`)."""
    rstart = nl.rstart
    tstart = nl.tstart
    tidx = nl.tidx
    PF = nl.PF
    sx = 0.0
    sy = 0.0
    for i in range(i0, i1):
        fx, fy, _ft = _disk_force_sum(i, PF, rstart, tstart, tidx)
        sx += fx
        sy += fy
    return sx, sy


@jit(inline="always")
def _wall_interval_work(fxw, fyw, top, dt):
    """The top wall's work on the grains over the interval it last moved (x part, y part):
    minus the trapezoid of the grains' force on it (``led_fx, led_fy`` at the interval's
    start, ``fxw, fyw`` at its end) times its displacement ``(led_vx, vH) dt``."""
    wx = -0.5 * dt * top.led_vx * (top.led_fx + fxw)
    wy = -0.5 * dt * top.vH * (top.led_fy + fyw)
    return wx, wy


@jit(inline="always")
def _ledger_wall(fxw, fyw, top, dt):
    """Add the last moved interval's wall work to the ledger (:func:`_wall_interval_work`);
    ``fxw, fyw`` become the start of the next interval."""
    wx, wy = _wall_interval_work(fxw, fyw, top, dt)
    top.work_x = top.work_x + wx
    top.work_y = top.work_y + wy
    top.led_fx = fxw
    top.led_fy = fyw


@jit
def _wall_update(fxw, fyw, fxb, wall, par):
    """Record P_w = fyw / L_x and the shear force fxw (top wall), add them and the bottom
    wall's shear force fxb to the sums of the timeseries row, then move the top wall over one
    step by the record's law ``par[0].wall_law`` (:class:`WallLaw`)."""
    p = par[0]
    top = wall[0]
    L = p.L_x
    dt = p.dt
    pw = fyw / L
    top.P_w = pw
    top.F_shear = fxw
    top.P_w_sum = top.P_w_sum + pw
    top.F_top_sum = top.F_top_sum + fxw
    top.F_bottom_sum = top.F_bottom_sum + fxb
    top.n_sum = top.n_sum + 1.0
    _ledger_wall(fxw, fyw, top, dt)
    law = p.wall_law
    if law == _PAPER:
        vh = (pw - p.P0) * p.L_over_g_p
    elif law == _PRESCRIBED:
        vh = p.compress_speed
    else:
        pbar = top.P_bar + (pw - top.P_bar) * p.filter
        top.P_bar = pbar
        vh = (pbar - p.P0) * p.L_over_g_p + (pw - pbar) * p.L_over_g_fast
    top.vH = vh
    top.H = top.H + vh * dt
    top.led_vx = p.V_top
    sh = top.shift + p.V_top * dt
    if sh >= L:
        sh -= L
    elif sh < 0.0:
        sh += L
    top.shift = sh


@jit
def _place_top_wall(i0, i1, disks, wall, par, xref, yref):
    """Top-wall disks i0 <= i < i1 (of ``it0 <= i < n``) at the wall: x0 + shift, y = H,
    velocity (V_top, dH/dt), no rotation. Returns (disks that moved more than skin/2 since the
    last build, disks with a non-finite position)."""
    P = disks.P
    x0top = disks.x0top
    it0 = disks.it0
    p = par[0]
    top = wall[0]
    L = p.L_x
    half = 0.5 * L
    lim = 0.5 * p.skin
    lim2 = lim * lim
    shift = top.shift
    H = top.H
    vtop = p.V_top
    vh = top.vH
    nmove = 0
    nnan = 0
    for i in range(i0, i1):
        xn = x0top[i - it0] + shift
        xn = xn - L if xn >= L else xn
        P[i, X] = xn
        P[i, Y] = H
        P[i, VX] = vtop
        P[i, VY] = vh
        P[i, OM] = 0.0
        nnan += 0 if (abs(xn) < 1e12) & (abs(H) < 1e12) else 1
        dx = _min_image(xn - xref[i], L, half)
        dy = P[i, Y] - yref[i]
        nmove += 1 if dx * dx + dy * dy > lim2 else 0
    return nmove, nnan
