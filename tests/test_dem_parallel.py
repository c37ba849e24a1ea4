"""Parallel runs are reproducible: 2 threads give the 1-thread trajectory bit for bit.

The kernels split disks and list entries into ``threads`` ranges but do the same floating-point
operations per element, and every disk's force is summed in the same fixed order, so the
documented tolerance is zero: the arrays must be equal, not close.
"""

import numba
import numpy as np
import pytest

from granflow._numba import set_threads
from granflow.config import make_config
from granflow.dem.simulation import Simulation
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
    sheared = System(
        x=s.x, y=s.y, vx=s.vx, vy=s.vy, omega=s.omega, radius=s.radius, mass=s.mass,
        n_flow=s.nf, n_bottom=s.nb, H=s.H, V_top=10.0, **{k: cfg[k] for k in MODEL},
    )  # fmt: skip
    assert len(sheared.contacts()[0]) > 1.4 * sheared.nf
    return sheared.state_dict()


def run(state, threads, steps):
    set_threads(threads)
    try:
        s = System.from_state_dict(state)
        s.advance(steps)
        return s
    finally:
        set_threads(numba.config.NUMBA_NUM_THREADS)


def test_two_threads_follow_the_one_thread_trajectory(dense_state):
    one = run(dense_state, 1, 2000)
    two = run(dense_state, 2, 2000)
    assert one.n_builds >= System.from_state_dict(dense_state).n_builds + 5  # list rebuilt
    for name in ("P", "F", "wall", "EH", "PF", "rstart", "nbr", "ctr"):
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name), err_msg=name)
