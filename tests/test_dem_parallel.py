"""Parallel runs are reproducible: 2 threads give the 1-thread trajectory bit for bit.

The kernels split disks and list entries into ``threads`` ranges but do the same floating-point
operations per element, and every disk's force is summed in the same fixed order, so the
documented tolerance is zero: the arrays must be equal, not close. Both parallel drivers are
checked: the one-region driver (``granflow.dem.step._advance_par``, the list built by thread 0
inside the region) and its fallback to one thread when its threads cannot run at once.
"""

import numba
import numpy as np
import pytest

from granflow._numba import set_threads
from granflow.config import make_config
from granflow.dem import state as S
from granflow.dem import system as system_module
from granflow.dem.diagnostics import TS_COLUMNS
from granflow.dem.parallel import ranges
from granflow.dem.simulation import Simulation
from granflow.dem.step import PHASES, _advance_par
from granflow.dem.system import System

pytestmark = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")

MODEL = ("L_x", "k_n", "k_t", "e_n", "mu", "gamma_t", "P0", "g_p", "dt", "skin")


@pytest.fixture(scope="module")
def dense_state():
    """A dense cell (900 disks, coordination ~3) about to shear at V_top = 10.

    Compacted at rest under a high P0 with a soft wall (fast), relaxed with the paper's wall
    damping, then rebuilt as a sheared system (the next 2000 steps are a violent start-up:
    dense contacts, rebuilds, the wall losing and regaining contact).
    """
    cfg = make_config(dict(N=900, L_x=24.0, V_top=0.0, P0=100.0, init_spacing=1.2,
                           init_velocity=0.0, threads=1, progress=False))  # fmt: skip
    sim = Simulation(cfg)
    sim.set_g_p(cfg["P0"] * cfg["L_x"] / 50.0)
    sim.advance(24_000)
    sim.set_g_p(cfg["g_p"])
    sim.advance(4000)
    s = sim.system
    sheared = System.from_disks(
        x=s.x, y=s.y, vx=s.vx, vy=s.vy, omega=s.omega, radius=s.radius, mass=s.mass,
        n_flow=s.nf, n_bottom=s.nb, H=s.H, V_top=10.0, **{k: cfg[k] for k in MODEL},
    )  # fmt: skip
    assert len(sheared.contacts()[0]) > 1.4 * sheared.nf
    return sheared.state_dict()


def run(state, threads, steps, ts_every=0):
    set_threads(threads)
    try:
        s = System.from_state_dict(state)
        ts = s.advance(steps, ts_every=ts_every)
        return s, ts
    finally:
        set_threads(numba.config.NUMBA_NUM_THREADS)


FIELDS = ("P", "F", "wall", "EH", "PF", "rstart", "nbr", "ctr", "ids")


@pytest.fixture(scope="module")
def one_thread(dense_state):
    return run(dense_state, 1, 2000, ts_every=150)


def test_two_threads_follow_the_one_thread_trajectory(dense_state, one_thread):
    one, ts1 = one_thread
    two, ts2 = run(dense_state, 2, 2000, ts_every=150)
    assert two.checkin_failures == 0, "the one-region driver did not run"
    assert one.n_builds >= System.from_state_dict(dense_state).n_builds + 5  # list rebuilt
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name), err_msg=name)
    assert len(ts1) == 2000 // 150
    np.testing.assert_array_equal(ts2, ts1)


def test_the_step_profile_changes_no_result(dense_state, one_thread):
    """The per-phase cycle counters of both threads are filled, the trajectory is the same."""
    one, ts1 = one_thread
    prof = np.zeros((2, len(PHASES)), np.int64)
    set_threads(2)
    try:
        two = System.from_state_dict(dense_state)
        ts2 = two.advance(2000, ts_every=150, profile=prof)
    finally:
        set_threads(numba.config.NUMBA_NUM_THREADS)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name), err_msg=name)
    np.testing.assert_array_equal(ts2, ts1)
    counted = dict(zip(PHASES, prof.T, strict=True))
    for phase in ("kick+drift", "list build", "forces", "completion+kicks+drift"):
        assert (counted[phase] > 0).all(), phase


def test_threads_that_cannot_meet_leave_the_state_untouched(dense_state):
    """``_advance_par`` for 2 threads on a 1-thread pool runs its two iterations one after the
    other: the check-in must time out and give up before touching anything."""
    s = System.from_state_dict(dense_state)
    s._set_force_ranges(2)
    before = s.state_dict()
    w = s._work(2)
    ts = np.zeros((1, len(TS_COLUMNS)))
    set_threads(1)
    try:
        _advance_par(2, 10, 0, s.state(), w, ts)
    finally:
        set_threads(numba.config.NUMBA_NUM_THREADS)
    assert w.out[0] == S.NOT_RUN
    after = s.state_dict()
    for name in before:
        np.testing.assert_array_equal(after[name], before[name], err_msg=name)


def test_blow_up_with_two_threads_names_the_step(dense_state):
    """A disk thrown into its neighbour at 1000 d per time unit: 1 and 2 threads stop at the
    same step with the same error, whose message gives the overlap limit."""
    steps = {}
    for threads in (1, 2):
        state = {k: v.copy() for k, v in dense_state.items()}
        s = System.from_state_dict(state)
        state["P"][0, S.VX] = 1000.0
        with pytest.raises(system_module.BlowUpError, match=r"step \d+: overlap above 0.1 ") as exc:
            run(state, threads, 2000)
        steps[threads] = exc.value.step
        assert s.step < exc.value.step < s.step + 2000
    assert steps[1] == steps[2]


def test_failed_check_ins_fall_back_and_give_up_after_three(dense_state, monkeypatch):
    """A one-region call whose threads do not start (out stays NOT_RUN) is redone on one
    thread; after CHECKIN_FAILURES_MAX such calls in a row that System no longer tries, and a
    successful call resets the count."""
    calls = []

    def never_starts(*args):
        calls.append(1)  # leaves out[0] == NOT_RUN and the state untouched

    monkeypatch.setattr(system_module, "_advance_par", never_starts)
    ref, _ = run(dense_state, 1, 40)
    s = System.from_state_dict(dense_state)
    for _ in range(4):
        s.advance(10, threads=2)
    assert len(calls) == system_module.CHECKIN_FAILURES_MAX
    assert s.checkin_failures == system_module.CHECKIN_FAILURES_MAX
    for name in FIELDS:  # the 1-thread fallback did every step
        np.testing.assert_array_equal(getattr(s, name), getattr(ref, name), err_msg=name)
    monkeypatch.undo()
    s.checkin_failures = 2
    run_state = s.state_dict()
    s2 = System.from_state_dict(run_state)
    s2.checkin_failures = 2
    s2.advance(10, threads=2)
    assert s2.checkin_failures == 0  # a call that ran resets the count


@pytest.mark.parametrize("nranges", [2, 3, 5])
def test_force_ranges_cover_the_disks_and_list_every_boundary_disk(dense_state, nranges):
    """``_set_ranges`` against a brute-force reading of the list: contiguous ranges over all
    disks, the wall disks in the last one, exactly the disks with an entry from an earlier
    range's rows as boundary disks, and costs (entries, disks, boundary disks) balanced to
    within a few rows."""
    s = System.from_state_dict(dense_state)
    s.advance(200)
    n, nf = s.n, s.nf
    frng = np.zeros(nranges + 1, np.int64)
    bstart = np.zeros(nranges + 1, np.int64)
    bnd = np.zeros(n, np.int64)
    ranges._set_ranges(nf, s.rstart, s.nbi, s.tstart, s.tidx, frng, bnd, bstart)
    assert frng[0] == 0 and frng[-1] == n and np.all(np.diff(frng) > 0)
    assert frng[-2] <= nf  # the wall disks all in the last range
    owner = np.searchsorted(frng, np.arange(n), side="right") - 1
    m = s.rstart[n]
    row_of = np.repeat(np.arange(n), np.diff(s.rstart))
    partner = s.nbr[:m]
    for r in range(nranges):
        pairs = zip(row_of, partner, strict=True)
        expected = sorted({int(j) for i, j in pairs if owner[j] == r and owner[i] < r})
        assert list(bnd[bstart[r] : bstart[r + 1]]) == expected
    entries = np.diff(s.rstart[frng])
    cost = (ranges.RANGE_ENTRY_COST * entries + ranges.RANGE_DISK_COST * np.diff(frng)
            + ranges.RANGE_BOUNDARY_COST * np.diff(bstart))  # fmt: skip
    widest = ranges.RANGE_ENTRY_COST * np.diff(s.rstart).max() + ranges.RANGE_DISK_COST
    # the last range takes the walls and what is left: balanced within a few rows
    # (the second split moves a few boundary disks, so the balance is within a few rows)
    assert np.ptp(cost[:-1]) <= 3 * widest
    assert abs(cost[-1] - cost[:-1].mean()) <= 0.02 * cost.mean()
