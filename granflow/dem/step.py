"""The one step sequence every driver runs, and the one-region driver that runs it on threads.

Contract: :func:`_advance` advances the state (:class:`granflow.dem.state.State`) by up to
``nsteps`` steps and returns (status, steps done, timeseries rows written). It starts from
``x_n, v_n, F_n`` and leaves ``x_{n+k}, v_{n+k}, F_{n+k}``; every step whose number is a
multiple of ``ts_every`` appends a row to ``ts``. It is written for thread ``t`` of ``nth``:
with ``nth = 1`` (``t = 0``, one force range over all disks) it is the serial DEM and every
meeting point of :mod:`granflow.dem.parallel` is skipped; the one-region driver
(:func:`_advance_par`) runs it on ``nth`` threads at once, each on its own force range,
meeting at barriers. The operations and the order of every sum are the same for any ``nth``,
so runs are bit-identical for any number of threads. This module is where the physics
(:mod:`granflow.dem.integrate`, :mod:`granflow.dem.neighbours`, :mod:`granflow.dem.contact`,
:mod:`granflow.dem.wall`, :mod:`granflow.dem.diagnostics`) meets the parallel machinery
(:mod:`granflow.dem.parallel`: force ranges, barriers, reductions): neither imports the other.

One step (forces from positions and half-step velocities, as in LAMMPS):

1. top wall moved (:mod:`granflow.dem.wall`, from the forces of the last step); first half
   kick ``v += F dt/2m``, ``omega += T dt/2I`` and drift ``x += v dt``
   (:func:`granflow.dem.integrate._move_range`);
2. the neighbour list rebuilt if a disk moved more than skin/2 since the last build
   (:func:`_build_list`: :mod:`granflow.dem.neighbours`, then the force ranges of
   :mod:`granflow.dem.parallel.ranges`), by thread 0 while the others wait;
3. contact forces of each thread's force range (:mod:`granflow.dem.contact`);
4. force sums completed and torques formed, second half kick
   (:func:`granflow.dem.integrate._finish_range`).

Step 4 of one step and step 1 of the next are fused into one pass over the disks when no
timeseries row is due in between; the floating-point operations are the same either way, so
the result does not depend on how the steps are split into calls.

Why one region (:func:`_advance_par`): numba has no barrier inside a ``prange``; one region per
phase costs 5-8 us of launch and join per phase with numba's ``omp`` layer, against ~0.35 us
for one spin barrier (docs/performance.md has the measurements).
"""

from numba import prange

from granflow._numba import jit, pjit
from granflow.dem.contact import LEDGER_UNIT, _complete_forces, _range_forces
from granflow.dem.diagnostics import _sample
from granflow.dem.integrate import _finish_range, _move_range, _move_wall
from granflow.dem.neighbours import BuildSpace, _rebuild
from granflow.dem.parallel.ranges import _set_ranges
from granflow.dem.parallel.schedule import _forces_done, _status_of_thread0, _wait_for_earlier
from granflow.dem.parallel.sync import (
    CHECKIN_SPINS,
    _barrier,
    _check_in,
    _cycles,
    _sum_over_threads,
)
from granflow.dem.state import (
    E_DN,
    E_DT,
    E_OPEN,
    E_SLIP,
    ERR_NAN,
    ERR_OVERLAP,
    OK,
    Disks,
    NeighbourList,
    Ranges,
    State,
    Work,
)
from granflow.dem.wall import _wall_forces

#: the phases of the step profile (rows of ``prof``)
PHASES = ("kick+drift", "list build", "forces", "completion+kicks+drift", "waiting",
          "barrier", "timeseries row")  # fmt: skip


@jit(inline="always")
def _tick(prof, t, phase, c0):
    """Add the cycles since ``c0`` to phase ``phase`` of thread ``t``; the new start."""
    if prof.shape[0] == 0:
        return 0
    c = _cycles()
    prof[t, phase] += c - c0
    return c


@jit
def _build_list(disks, par, nl, rg, bs):
    """The list build on one thread (:func:`granflow.dem.neighbours._rebuild`), then the
    force ranges of the new list (:func:`granflow.dem.parallel.ranges._set_ranges`); a status
    code."""
    st = _rebuild(disks, par, nl, bs)
    if st == OK:
        _set_ranges(disks.nf, nl.rstart, nl.nbi, nl.tstart, nl.tidx, rg.frng, rg.bnd, rg.bstart)
    return st


@jit
def _advance(t, nth, nsteps, ts_every, state, work, ts):
    """The step sequence for thread ``t`` of ``nth`` (module docstring): up to ``nsteps`` steps with
    the wall law of the parameter record (:class:`granflow.dem.wall.WallLaw`); returns (status,
    steps done, rows written to ``ts``). On an error ``ctr.error_step`` holds the step at which it
    was detected. Thread ``nth - 1`` moves the top wall (its range holds the wall disks), thread 0
    writes the counters and the timeseries. Every decision (rebuild, blow-up, end) comes from sums
    over the threads (:func:`granflow.dem.parallel.sync._sum_over_threads`), so all threads take the
    same path."""
    disks, par, wall, counters, nl, rg = state
    ctr = counters[0]
    prof, sync, red = work.prof, work.sync, work.red
    frng, bnd, bstart = rg
    nf = disks.nf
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
                _move_wall(disks, par, wall, nl)
            nmove, nnan = _move_range(frng[t], frng[t + 1], False, True, disks, par, wall, nl)
            if nth > 1:
                nmove, nnan, _c = _sum_over_threads(sync, red, t, nth, phase, nmove, nnan, 0)
                phase += 1
            c0 = _tick(prof, t, 0, c0)
        if nnan > 0:
            status = ERR_NAN
            break
        if nmove > 0:  # 2. the neighbour list, by thread 0
            if t == 0:
                ctr.builds = ctr.builds + 1
                status = _build_list(disks, par, nl, rg, work.bs)
            if nth > 1:
                status = _status_of_thread0(t, nth, status, sync)
            c0 = _tick(prof, t, 1, c0)
            if status != OK:
                break
        # 3. contact forces of this thread's force range
        if nth == 1:
            nbad = _range_forces(0, disks.P.shape[0], disks.P, disks.F, par, nl, work.esum[0, 0])
        else:
            led = work.esum[step & 1, t]
            nbad = _range_forces(frng[t], frng[t + 1], disks.P, disks.F, par, nl, led)
            _forces_done(t, step, red)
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
        a, b = _finish_range(kb, min(i1, nf), bf, bf, drift, disks, par, wall, nl, rg)
        c0 = _tick(prof, t, 3, c0)
        if nth > 1:  # (calls that pass the structures cost their reference counting)
            _wait_for_earlier(t, step, red)
            c0 = _tick(prof, t, 4, c0)
            a2, b2 = _finish_range(i0, kb, b0, bf, drift, disks, par, wall, nl, rg)
            a += a2
            b += b2
        if drift and t == mover:
            _move_wall(disks, par, wall, nl)
        if i1 > nf:  # the last range: the wall disks
            a2, b2 = _finish_range(nf, i1, bf, b1, drift, disks, par, wall, nl, rg)
            a += a2
            b += b2
        c0 = _tick(prof, t, 3, c0)
        nmove, nnan = a, b
        if nth > 1:
            nmove, nnan, nbad = _sum_over_threads(sync, red, t, nth, phase, a, b, nbad)
            phase += 1
            c0 = _tick(prof, t, 5, c0)
        if nbad > 0:
            status = ERR_OVERLAP
            break
        done += 1
        if t == 0:
            ctr.step = step
            _add_ledger(counters, work.esum[step & 1 if nth > 1 else 0, :nth])
        need_kd = not drift
        if sample and rows < ts.shape[0]:
            if t == 0:
                _sample(ts[rows], disks, par, wall, nl, counters)
            rows += 1
            if nth > 1:
                _barrier(sync, nth)  # the row is read before the wall moves on
            c0 = _tick(prof, t, 6, c0)
    if t == 0 and status != OK:
        ctr.error_step = step
    return status, done, rows


@jit
def _add_ledger(counters, led):
    """Add the last force evaluation's ledger terms to the counters' cumulative channels: the
    ranges' integer sums ``led[t]`` (:func:`granflow.dem.contact._range_forces`) added up,
    times :data:`granflow.dem.contact.LEDGER_UNIT`. One
    thread, after every range's forces; integers: the same for any number of threads."""
    qn = 0
    qt = 0
    qs = 0
    qo = 0
    for t in range(led.shape[0]):
        qn += led[t, E_DN]
        qt += led[t, E_DT]
        qs += led[t, E_SLIP]
        qo += led[t, E_OPEN]
    ctr = counters[0]
    ctr.diss_n = ctr.diss_n + qn * LEDGER_UNIT
    ctr.diss_t = ctr.diss_t + qt * LEDGER_UNIT
    ctr.diss_slip = ctr.diss_slip + qs * LEDGER_UNIT
    ctr.diss_open = ctr.diss_open + qo * LEDGER_UNIT


@jit
def _start_ledger(disks, wall, nl):
    """The grains' force on the top wall at the initial state: the start of the wall's first
    ledger interval (:func:`granflow.dem.wall._wall_interval_work`)."""
    top = wall[0]
    top.led_fx, top.led_fy = _wall_forces(disks.it0, disks.P.shape[0], nl)


@jit
def _init_forces(state, work):
    """Build the list and compute F_0 at the initial state (no kick); a status code."""
    disks = state.disks
    st = _build_list(disks, state.par, state.nl, state.rg, work.bs)
    if st != OK:
        return st
    nbad = _range_forces(0, disks.P.shape[0], disks.P, disks.F, state.par, state.nl,
                         work.esum[0, 0])  # fmt: skip
    _start_ledger(disks, state.wall, state.nl)
    _complete_forces(0, disks.P.shape[0], disks.F, disks.P, state.nl, state.rg.bnd, 0, 0)
    if nbad > 0:
        return ERR_OVERLAP
    return OK


@pjit
def _advance_par(nth, nsteps, ts_every, state, work, ts):
    """:func:`_advance` for threads ``t = 0 .. nth-1`` of one ``prange(nth)`` (one numba thread
    each, one force range each: ``rg.frng`` holds ``nth`` ranges), writing ``work.out = (status,
    steps done, rows)``; it computes nothing itself. Needs ``numba.get_num_threads() == nth``,
    ``work.sync`` zeros of :data:`granflow.dem.parallel.sync.SYNC_SIZE`, ``work.red`` zeros of
    ``nth * RED_STRIDE`` and ``work.out[0] = NOT_RUN``; ``work.out`` is left at ``NOT_RUN`` (and
    nothing changed) when the threads could not all run at once (a bounded check-in, for a
    threading layer that would run the iterations one after another). The result is
    bit-identical to ``_advance`` on one thread."""
    # numba cannot pass tuples of arrays into the body of a parallel loop: the structures are
    # taken apart here and put together again in the body (views, nothing is copied)
    nf, it0, P, F, mass, ids, x0top = state.disks
    W, rstart, nbr, nbi, EH, PF, tstart, tidx, xref, yref = state.nl
    frng, bnd, bstart = state.rg
    par, wall, ctr = state.par, state.wall, state.ctr
    citems, perm, row_len, tmp, old_start, old_nbr, old_hist = work.bs
    sync, red, out, prof, esum = work.sync, work.red, work.out, work.prof, work.esum
    for t in prange(nth):
        if _check_in(sync, nth, CHECKIN_SPINS):
            st = State(
                Disks(nf, it0, P, F, mass, ids, x0top), par, wall, ctr,
                NeighbourList(W, rstart, nbr, nbi, EH, PF, tstart, tidx, xref, yref),
                Ranges(frng, bnd, bstart),
            )  # fmt: skip
            bs = BuildSpace(citems, perm, row_len, tmp, old_start, old_nbr, old_hist)
            wk = Work(bs, sync, red, out, prof, esum)
            status, done, rows = _advance(t, nth, nsteps, ts_every, st, wk, ts)
            if t == 0:
                out[0] = status
                out[1] = done
                out[2] = rows
