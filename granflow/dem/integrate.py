"""Velocity Verlet, and the one step sequence every driver runs.

Contract: :func:`_advance` advances the state (:class:`granflow.dem.state.State`) by up to
``nsteps`` steps and returns (status, steps done, timeseries rows written). It starts from
``x_n, v_n, F_n`` and leaves ``x_{n+k}, v_{n+k}, F_{n+k}``; every step whose number is a
multiple of ``ts_every`` appends a row to ``ts``. It is written for thread ``t`` of ``nth``:
with ``nth = 1`` (``t = 0``, one force range over all disks) it is the serial DEM and every
call into :mod:`granflow.dem.parallel` is a direct call or does nothing; the one-region
driver (:func:`granflow.dem.parallel.region._advance_par`) runs it on ``nth`` threads at once,
each on its own force range, meeting at barriers. The operations and the order of every sum
are the same for any ``nth``, so runs are bit-identical for any number of threads.

One step (forces from positions and half-step velocities, as in LAMMPS):

1. top wall moved (:mod:`granflow.dem.wall`, from the forces of the last step); first half
   kick ``v += F dt/2m``, ``omega += T dt/2I`` and drift ``x += v dt`` (:func:`_move_range`);
2. the neighbour list rebuilt if a disk moved more than skin/2 since the last build
   (:mod:`granflow.dem.neighbours`);
3. contact forces (:mod:`granflow.dem.contact`);
4. force sums completed and torques formed, second half kick (:func:`_finish_range`).

Step 4 of one step and step 1 of the next are fused into one pass over the disks when no
timeseries row is due in between; the floating-point operations are the same either way, so
the result does not depend on how the steps are split into calls.
"""

from collections import namedtuple

from granflow._numba import jit
from granflow.dem.contact import _complete_forces, _range_forces
from granflow.dem.diagnostics import _sample
from granflow.dem.geometry import _min_image
from granflow.dem.neighbours import _rebuild
from granflow.dem.parallel.schedule import _forces_of_range, _rebuild_by_thread0, _wait_for_earlier
from granflow.dem.parallel.sync import _barrier, _cycles, _reduce
from granflow.dem.state import (
    ERR_NAN,
    ERR_OVERLAP,
    FX,
    FY,
    II,
    IM,
    OK,
    OM,
    TQ,
    VX,
    VY,
    X,
    Y,
)
from granflow.dem.wall import _place_top_wall, _wall_forces, _wall_update

#: the whole state of a run: disks, parameter / wall / counter records, list, force ranges
State = namedtuple("State", "d par wall ctr nl rg")
#: buffers of a call: list-build workspace, synchronisation (``sync``, reductions and
#: force-done flags ``red``, ``out`` = (status, steps, rows) of a parallel call) and the step
#: profile ``prof`` (cycles per thread and phase; empty: no profile)
Work = namedtuple("Work", "bs sync red out prof")

#: the phases of the step profile (rows of ``prof``)
PHASES = ("kick+drift", "list build", "forces", "completion+kicks+drift", "waiting",
          "barrier", "timeseries row")  # fmt: skip


@jit
def _move_range(i0, i1, kick, drift, d, par, wall, nl):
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
    i2 = max(i0, min(i1, d.nf))
    Pd = d.P[i0:i2]
    Fd = d.F[i0:i2]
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
    a, b = _place_top_wall(max(i0, d.it0), i1, d, wall, par, nl.xref, nl.yref)
    return nmove + a, nnan + b


@jit
def _finish_range(i0, i1, b0, b1, drift, d, par, wall, nl, rg):
    """Disks i0 <= i < i1 once every entry on them is computed: force sums completed (the
    boundary disks ``rg.bnd[b0:b1]``) and torques, second half kick, then with ``drift`` the
    next step's first half kick and drift (:func:`_move_range`)."""
    _complete_forces(i0, i1, d.F, d.P, nl, rg.bnd, b0, b1)
    return _move_range(i0, i1, True, drift, d, par, wall, nl)


@jit
def _move_wall(d, par, wall, nl, law):
    """Move the top wall over one step by ``law`` from the grains' force on it (and add both
    walls' forces to the timeseries sums)."""
    sx, sy = _wall_forces(d.it0, d.P.shape[0], nl)
    bx, _by = _wall_forces(d.nf, d.it0, nl)
    _wall_update(sx, sy, bx, wall, par, law)


@jit(inline="always")
def _tick(prof, t, phase, c0):
    """Add the cycles since ``c0`` to phase ``phase`` of thread ``t``; the new start."""
    if prof.shape[0] == 0:
        return 0
    c = _cycles()
    prof[t, phase] += c - c0
    return c


@jit
def _advance(t, nth, nsteps, law, ts_every, s, w, ts):
    """The step sequence for thread ``t`` of ``nth`` (module docstring): up to ``nsteps`` steps
    with wall law ``law`` (:class:`granflow.dem.wall.WallLaw`); returns (status, steps done,
    rows written to ``ts``). On an error ``ctr.error_step`` holds the step at which it was
    detected. Thread ``nth - 1`` moves the top wall (its range holds the wall disks), thread
    0 writes the counters and the timeseries. Every decision (rebuild, blow-up, end) comes
    from sums over the threads (:func:`granflow.dem.parallel.sync._reduce`), so all threads
    take the same path."""
    d = s.d
    par = s.par
    wall = s.wall
    nl = s.nl
    rg = s.rg
    ctr = s.ctr[0]
    prof = w.prof
    frng = rg.frng
    bnd = rg.bnd
    bstart = rg.bstart
    nf = d.nf
    mover = nth - 1
    step0 = ctr.step
    step = step0
    done = 0
    rows = 0
    phase = 0  # reductions so far
    need_kd = True
    nmove = 0
    nnan = 0
    status = OK
    c0 = _cycles() if prof.shape[0] > 0 else 0
    while done < nsteps:
        step = step0 + done + 1
        if need_kd:  # 1. wall, first half kick and drift
            if t == mover:
                _move_wall(d, par, wall, nl, law)
            nmove, nnan = _move_range(frng[t], frng[t + 1], False, True, d, par, wall, nl)
            if nth > 1:
                nmove, nnan, _c = _reduce(w, t, nth, phase, nmove, nnan, 0)
                phase += 1
            c0 = _tick(prof, t, 0, c0)
        if nnan > 0:
            status = ERR_NAN
            break
        if nmove > 0:  # 2. the neighbour list
            if t == 0:
                ctr.builds = ctr.builds + 1
            if nth == 1:
                status = _rebuild(d, par, nl, rg, w.bs)
            else:
                status = _rebuild_by_thread0(t, nth, d, par, nl, rg, w.bs, w.sync)
            c0 = _tick(prof, t, 1, c0)
            if status != OK:
                break
        # 3. contact forces of this thread's force range
        if nth == 1:
            nbad = _range_forces(0, d.P.shape[0], d.P, d.F, par, nl)
        else:
            nbad = _forces_of_range(t, step, d, par, nl, rg, w.red)
        c0 = _tick(prof, t, 2, c0)
        # 4. completion, second half kick (and the next first half kick and drift): the flowing
        # disks past the range's last boundary disk first (their sums are complete), then,
        # once the earlier ranges' forces are done, the boundary disks and the top wall
        sample = ts_every > 0 and step % ts_every == 0
        drift = done + 1 < nsteps and not sample
        i0 = frng[t]
        i1 = frng[t + 1]
        b0 = bstart[t]
        b1 = bstart[t + 1]
        bf = b0
        while bf < b1 and bnd[bf] < nf:
            bf += 1
        kb = bnd[bf - 1] + 1 if bf > b0 else i0
        a, b = _finish_range(kb, min(i1, nf), bf, bf, drift, d, par, wall, nl, rg)
        c0 = _tick(prof, t, 3, c0)
        if nth > 1:  # (calls that pass the structures cost their reference counting)
            _wait_for_earlier(t, step, w.red)
            c0 = _tick(prof, t, 4, c0)
            a2, b2 = _finish_range(i0, kb, b0, bf, drift, d, par, wall, nl, rg)
            a += a2
            b += b2
        if drift and t == mover:
            _move_wall(d, par, wall, nl, law)
        if i1 > nf:  # the last range: the wall disks
            a2, b2 = _finish_range(nf, i1, bf, b1, drift, d, par, wall, nl, rg)
            a += a2
            b += b2
        c0 = _tick(prof, t, 3, c0)
        nmove, nnan = a, b
        if nth > 1:
            nmove, nnan, nbad = _reduce(w, t, nth, phase, a, b, nbad)
            phase += 1
            c0 = _tick(prof, t, 5, c0)
        if nbad > 0:
            status = ERR_OVERLAP
            break
        done += 1
        if t == 0:
            ctr.step = step
        need_kd = not drift
        if sample and rows < ts.shape[0]:
            if t == 0:
                _sample(ts[rows], d, par, wall, nl, s.ctr)
            rows += 1
            if nth > 1:
                _barrier(w.sync, nth)  # the row is read before the wall moves on
            c0 = _tick(prof, t, 6, c0)
    if t == 0 and status != OK:
        ctr.error_step = step
    return status, done, rows


@jit
def _init_forces(s, w):
    """Build the list and compute F_0 at the initial state (no kick); a status code."""
    d = s.d
    st = _rebuild(d, s.par, s.nl, s.rg, w.bs)
    if st != OK:
        return st
    nbad = _range_forces(0, d.P.shape[0], d.P, d.F, s.par, s.nl)
    _complete_forces(0, d.P.shape[0], d.F, d.P, s.nl, s.rg.bnd, 0, 0)
    if nbad > 0:
        return ERR_OVERLAP
    return OK
