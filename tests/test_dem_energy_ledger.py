"""The DEM's energy ledger (docs/dem.md, "The energy ledger") against exact answers: a binary
collision, steady sliding, a sticking contact, the closure of a sheared cell against dt, and
its continuity through a saved state; the same trajectory without it."""

import math

import numpy as np

from granflow.dem import state as S
from granflow.dem.diagnostics import TS_COLUMNS
from granflow.dem.ledger import closure
from granflow.dem.simulation import Simulation
from granflow.dem.system import System
from tests.test_dem_physics import KN, make_system

COL = {c: i for i, c in enumerate(TS_COLUMNS)}


def ledger(s):
    """The cumulative dissipation channels of system ``s``."""
    return {c: float(s.ctr[c][0]) for c in ("diss_n", "diss_t", "diss_slip", "diss_open")}


def kinetic(s):
    m = s.mass[: s.nf]
    ke = 0.5 * m * (s.vx[: s.nf] ** 2 + s.vy[: s.nf] ** 2)
    return float(ke.sum() + (0.25 * m * s.radius[: s.nf] ** 2 * s.omega[: s.nf] ** 2).sum())


def test_binary_collision_dissipates_half_meff_v2_one_minus_e2():
    e, v, r1, r2 = 0.5, 1.0, 0.5, 0.4
    s = make_system([10.0, 10.0 + r1 + r2 + 0.01], [5, 5], [v, 0], [0, 0], [0, 0], [r1, r2],
                    e_n=e)  # fmt: skip
    m1, m2 = (2 * r1) ** 2, (2 * r2) ** 2
    meff = m1 * m2 / (m1 + m2)
    ke0 = kinetic(s)
    s.advance(3000)
    d = ledger(s)
    lost = ke0 - kinetic(s)
    assert d["diss_t"] == d["diss_slip"] == d["diss_open"] == 0.0
    # the ledger against the kinetic energy the discrete collision lost: to the integrator's
    # O((dt / t_c)^2) (1.45e-4 of it measured at t_c / dt = 62; the dashpot power at the
    # force's own half-step velocity, without the trapezoid, would miss by 1e-2)
    t_c = math.pi * math.sqrt(meff / KN)
    assert abs(d["diss_n"] - lost) < 2 * (s.dt / t_c) ** 2 * lost
    # and against the exact answer, to the accuracy of the discrete restitution
    e_meas = (s.vx[1] - s.vx[0]) / v
    assert abs(e_meas - e) < 5e-3
    exact = 0.5 * meff * v**2 * (1 - e**2)
    assert abs(d["diss_n"] - exact) < 0.01 * exact


def pinned(s, slot, inv_I=0.0):
    """Disk ``slot`` of ``s`` held in place (infinite mass), with inverse inertia ``inv_I``."""
    s.P[slot, S.IM] = 0.0
    s.P[slot, S.II] = inv_I


def two_disk_contact(omega, overlap=1e-3, mu=0.5):
    """A flowing disk (slot 0) pressed on a bottom-wall disk by ``overlap``, spinning at
    ``omega``; neither can move."""
    r = 0.5
    s = make_system([10.0, 10.0], [5.0, 5.0 + 2 * r - overlap], [0, 0], [0, 0], [omega, 0],
                    [r, r], n_flow=1, n_bottom=1, mu=mu)  # fmt: skip
    pinned(s, 0)
    return s


def test_steady_sliding_dissipates_mu_fn_v():
    omega, overlap, mu = 4.0, 1e-3, 0.5
    s = two_disk_contact(omega, overlap, mu)
    s.advance(2000)  # the spring loads to the Coulomb limit, then slides
    d0 = ledger(s)
    n = 5000
    s.advance(n)
    d1 = ledger(s)
    fn, v = KN * overlap, omega * 0.5
    rate = (d1["diss_slip"] - d0["diss_slip"]) / (n * s.dt)
    # exact for the trapezoid of the truncation; k_t (xi'^2 - xi^2) / 2 would be high by
    # v dt / (2 xi) = 1e-3 here
    assert abs(rate - mu * fn * v) < 1e-9 * mu * fn * v
    assert d1["diss_n"] == d1["diss_open"] == 0.0


def test_sticking_contact_stores_and_returns_energy():
    # a torsional oscillation of the spinning disk on its tangential spring, below the limit
    s = two_disk_contact(0.2)
    r = 0.5
    m = 1.0
    inertia = 0.5 * m * r * r
    pinned(s, 0, 1.0 / inertia)
    ke0 = 0.5 * inertia * 0.2**2
    kt = 2 * KN / 7
    xi_max = math.sqrt(2 * ke0 / kt) / r  # amplitude of the spring
    assert kt * xi_max * r < 0.5 * KN * 1e-3  # sticks
    period = 2 * math.pi * math.sqrt(inertia / (kt * r * r))
    rows = s.advance(int(2 * period / s.dt), ts_every=10)
    assert ledger(s) == {"diss_n": 0.0, "diss_t": 0.0, "diss_slip": 0.0, "diss_open": 0.0}
    ker = rows[:, COL["ke_rot"]]
    et = rows[:, COL["elastic_tangential"]]
    assert et.max() > 0.99 * ke0 and ker.min() < 0.01 * ke0  # stored, and given back
    assert ker.max() > 0.99 * ke0
    assert np.abs(ker + et - ke0).max() < 1e-3 * ke0


def sheared_closure(dt, T=0.2):
    sim = Simulation({"N": 150, "L_x": 12.0, "V_top": 3.0, "seed": 2, "dt": dt,
                      "progress": False, "threads": 1})  # fmt: skip
    return closure(sim.system.advance(int(round(T / dt)), ts_every=int(round(0.01 / dt))), dt)


def test_closure_of_a_sheared_cell_falls_with_dt():
    c1 = sheared_closure(2e-4)
    c2 = sheared_closure(1e-4)
    assert c1["dissipated"] > 10 and c1["work_top_shear"] != 0.0
    assert c1["closes"] and c2["closes"]
    order = math.log2(abs(c1["closure"]) / abs(c2["closure"]))
    assert 0.8 < order < 2.5, (c1["closure"], c2["closure"])


def test_ledger_continues_through_a_saved_state():
    sim = Simulation({"N": 80, "L_x": 10.0, "V_top": 3.0, "seed": 4, "progress": False,
                      "threads": 1})  # fmt: skip
    s = sim.system
    s.advance(500)
    copy = System(s.state_dict())
    a = s.advance(1000, ts_every=100)
    b = copy.advance(1000, ts_every=100)
    assert np.array_equal(a, b)
    assert ledger(s) == ledger(copy) and ledger(s)["diss_n"] > 0
    assert s.wall.tobytes() == copy.wall.tobytes()


def test_without_the_ledger_the_trajectory_is_the_same_bit_for_bit():
    cfg = {"N": 80, "L_x": 10.0, "V_top": 3.0, "seed": 4, "progress": False, "threads": 1}
    on = Simulation(cfg).system
    off = Simulation({**cfg, "energy_ledger": False}).system
    a = on.advance(1500, ts_every=100)
    b = off.advance(1500, ts_every=100)
    assert ledger(on)["diss_n"] > 0 and ledger(on)["diss_slip"] > 0
    assert ledger(off) == {"diss_n": 0.0, "diss_t": 0.0, "diss_slip": 0.0, "diss_open": 0.0}
    assert on.P.tobytes() == off.P.tobytes() and on.F.tobytes() == off.F.tobytes()
    assert on.hist.tobytes() == off.hist.tobytes()
    state = [COL[c] for c in COL if not c.startswith(("diss_", "work_", "elastic_"))]
    assert np.array_equal(a[:, state], b[:, state])
