"""Velocity Verlet on a range of disks: half kicks, drift, the force completion, the top wall.

Contract: :func:`_move_range` applies to the disks of a range the second half kick of the step
just computed and/or the first half kick and drift of the next one (``v += F dt/2m``,
``omega += T dt/2I``, ``x += v dt``), placing the top-wall disks at the wall;
:func:`_finish_range` completes the force sums and torques of a range
(:func:`granflow.dem.contact._complete_forces`) before that; :func:`_move_wall` moves the top
wall over one step from the grains' force on it (:mod:`granflow.dem.wall`). Each returns what
the step sequence (:func:`granflow.dem.step._advance`) decides on: the disks that moved more
than skin/2 since the last list build and those with a non-finite position. The structures
are those of :mod:`granflow.dem.state`; nothing here knows of threads.
"""

from granflow._numba import jit
from granflow.dem.contact import _complete_forces
from granflow.dem.geometry import _min_image
from granflow.dem.state import FX, FY, II, IM, OM, TQ, VX, VY, X, Y
from granflow.dem.wall import _place_top_wall, _wall_forces, _wall_update


@jit
def _move_range(i0, i1, kick, drift, disks, par, wall, nl):
    """Disks i0 <= i < i1: with ``kick`` the second half kick of the step just computed; with
    ``drift`` the first half kick and the drift of the next one (flowing disks, x wrapped into
    [0, L_x)), the top-wall disks placed at the wall. Returns (disks that moved more than
    skin/2 since the last build, disks with a non-finite position); (0, 0) without drift.

    One branch-free loop for every combination: a half kick times 0 adds exactly 0, and so does
    a drift over 0 * dt. The loop runs over slices from 0, so that LLVM sees non-negative
    indices and drops numba's negative-index wraparound from every access.
    """
    p = par[0]
    dt = p.dt
    h = 0.5 * dt
    L = p.L_x
    half = 0.5 * L
    lim = 0.5 * p.skin
    lim2 = lim * lim
    i2 = max(i0, min(i1, disks.nf))
    Pd = disks.P[i0:i2]
    Fd = disks.F[i0:i2]
    xr = nl.xref[i0:i2]
    yr = nl.yref[i0:i2]
    c2 = 1.0 if kick else 0.0
    c1 = 1.0 if drift else 0.0
    dt1 = c1 * dt
    nmove = 0
    nnan = 0
    for c in range(i2 - i0):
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
    a, b = _place_top_wall(max(i0, disks.it0), i1, disks, wall, par, nl.xref, nl.yref)
    return nmove + a, nnan + b


@jit
def _finish_range(i0, i1, b0, b1, drift, disks, par, wall, nl, rg):
    """Disks i0 <= i < i1 once every entry on them is computed: force sums completed (the
    boundary disks ``rg.bnd[b0:b1]``) and torques, second half kick, then with ``drift`` the
    next step's first half kick and drift (:func:`_move_range`)."""
    _complete_forces(i0, i1, disks.F, disks.P, nl, rg.bnd, b0, b1)
    return _move_range(i0, i1, True, drift, disks, par, wall, nl)


@jit
def _move_wall(disks, par, wall, nl):
    """Move the top wall over one step by its law (``par[0].wall_law``) from the grains' force
    on it (and add both walls' forces to the timeseries sums)."""
    sx, sy = _wall_forces(disks.it0, disks.P.shape[0], nl)
    bx, _by = _wall_forces(disks.nf, disks.it0, nl)
    _wall_update(sx, sy, bx, wall, par)
