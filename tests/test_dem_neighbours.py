"""The Verlet list finds exactly what an O(N^2) search finds, also after many rebuilds, and the
re-sort of the disks at a rebuild carries every tangential spring over."""

import numpy as np

from granflow.config import make_config
from granflow.dem import state as S
from granflow.dem.simulation import Simulation
from granflow.dem.step import _build_list

from .dem_reference import brute_force_pairs


def small_sim(**kw):
    cfg = dict(N=250, L_x=14.0, V_top=5.0, prep_time=0, steady_min_time=0, progress=False)
    cfg.update(kw)
    return Simulation(make_config(cfg))


def check_list(s):
    ref = brute_force_pairs(s.x, s.y, s.radius, s.L_x, 0.0, s.nf)
    contacts = {tuple(p) for p in s.contacts()[0]}
    assert contacts == ref
    # the list holds every pair within r_i + r_j + skin at the build positions
    xb, yb = s.build_positions()
    ref_build = brute_force_pairs(xb, yb, s.radius, s.L_x, s.param("skin"), s.nf)
    listed = {tuple(p) for p in s.neighbour_pairs()}
    assert listed == ref_build


def test_neighbour_list_matches_brute_force_initially():
    check_list(small_sim().system)


def test_neighbour_list_matches_brute_force_after_rebuilds():
    sim = small_sim(g_p=30.0, init_velocity=2.0)
    s = sim.system
    for _ in range(6):
        sim.advance(1500)
        check_list(s)
    assert s.n_builds > 3
    # positions wrapped, walls in place
    assert np.all((s.x >= 0) & (s.x < s.L_x))
    assert np.all(s.y[s.nf : s.it0] == 0.0)
    assert np.allclose(s.y[s.it0 :], s.H)


def springs_by_pair(s):
    """Tangential spring of every listed pair, keyed by the pair's disk ids (p < q)."""
    return dict(zip(map(tuple, s.neighbour_pairs()), s.hist[: s.rstart[-1]], strict=True))


def scramble_slots(s, rng):
    """Put the flowing disks in random slots, the list (and its springs) renumbered to match."""
    n, m = s.n, int(s.rstart[-1])
    perm = np.concatenate([rng.permutation(s.nf), np.arange(s.nf, n)])  # new slot -> old slot
    inv = np.empty(n, np.int64)
    inv[perm] = np.arange(n)
    rows = np.repeat(np.arange(n), np.diff(s.rstart))
    a, b = inv[rows], inv[s.nbr[:m]]
    first, second = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((second, first))
    for arr in (s.P, s.F, s.smass, s.ids):
        arr[:] = arr[perm]
    s.EH[:, :m] = s.EH[:, :m][:, order]
    s.nbr[:m] = second[order]
    s.nbi[:m] = first[order]
    s.rstart[1:] = np.cumsum(np.bincount(first, minlength=n))


def test_rebuild_resorts_disks_and_carries_every_spring_over():
    sim = small_sim(P0=100.0, init_spacing=1.2, init_velocity=0.0)
    s = sim.system
    sim.set_g_p(100.0 * 14.0 / 50.0)  # a soft wall compacts the lattice into many contacts
    sim.advance(10_000)
    before = springs_by_pair(s)
    assert sum(h != 0.0 for h in before.values()) > 100
    x_by_id = s.x
    scramble_slots(s, np.random.default_rng(3))
    assert springs_by_pair(s) == before and np.array_equal(s.x, x_by_id)
    st = s.state()
    status = _build_list(st.disks, st.par, st.nl, st.rg, s._work(1).bs)
    assert status == S.OK
    after = springs_by_pair(s)
    kept = before.keys() & after.keys()
    assert {tuple(p) for p in s.contacts()[0]} <= kept  # every contact stays listed
    assert all(after[p] == before[p] for p in kept)  # bit for bit, through the re-sort
    assert all(after[p] == 0.0 for p in after.keys() - kept)  # new pairs start unstretched
    assert all(before[p] == 0.0 for p in before.keys() - kept)  # dropped pairs had no spring
    np.testing.assert_array_equal(s.x, x_by_id)  # the accessors still speak ids
    # slots back in cell order: y of the flowing disks by slot never drops by more than a cell
    assert np.all(np.diff(s.P[: s.nf, S.Y]) > -s.param("cell") - 1e-12)
