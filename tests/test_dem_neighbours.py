"""The Verlet list finds exactly what an O(N^2) search finds, also after many rebuilds."""

import numpy as np

from granflow.config import make_config
from granflow.dem import kernels as K
from granflow.dem.simulation import Simulation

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
    ref_build = brute_force_pairs(xb, yb, s.radius, s.L_x, s.par[K.P_SKIN], s.nf)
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
