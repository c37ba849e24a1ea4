"""Per-contact energy terms of the DEM's contact table, against exact results.

The DEM's columns (``System.contacts()``, the function the snapshot table is written from) are
sampled every step of a small system stepped by the DEM itself; every expected value is
computed here from the disks' velocities, positions and the model's parameters alone
(kinetic energies, m_eff, the restitution e_n, mu F_n v, the spring energy of a rotation
angle), sharing no code with granflow.dem.contact.
"""

import math

import numpy as np
import pytest

from granflow.config import DEFAULTS
from granflow.dem.system import System

KN = DEFAULTS["k_n"]
KT = 2 * KN / 7
# columns of System.contacts()[1]
FN, FT, OVERLAP, POWER_N, POWER_T, POWER_SLIP, ENERGY_N, ENERGY_T = 4, 5, 6, 7, 8, 9, 10, 11


def system(x, y, vx, vy, omega, radius, mass, n_flow, n_bottom=0, **kw):
    params = dict(L_x=30.0, k_n=KN, k_t=KT, e_n=0.5, mu=0.5, gamma_t=0.0, P0=1.0,
                  g_p=math.inf, V_top=0.0, dt=1e-4, skin=0.3)  # fmt: skip
    params.update(kw)
    return System.from_disks(x=x, y=y, vx=vx, vy=vy, omega=omega, radius=radius, mass=mass,
                             n_flow=n_flow, n_bottom=n_bottom, **params)  # fmt: skip


def kinetic(s):
    """Translational + rotational kinetic energy of the flowing disks (I = m r^2 / 2)."""
    m, r = s.mass[: s.nf], s.radius[: s.nf]
    v2 = s.vx[: s.nf] ** 2 + s.vy[: s.nf] ** 2
    return float(np.sum(0.5 * m * v2 + 0.25 * m * r**2 * s.omega[: s.nf] ** 2))


def sample(s):
    """The snapshot columns of the current contacts, summed over them."""
    _pq, f = s.contacts()
    return f.sum(axis=0), f


def collision(dt, e_n, v=1.0, gap=1e-3):
    """Two unit disks (m = 1, r = 1/2) meeting head on at relative speed v, stepped one step at
    a time through the whole contact: (KE before, KE after, integral of power_n dt, largest
    |KE + energy_n + dissipated so far - KE before| during the contact)."""
    s = system([10.0, 10.0 + 1.0 + gap], [5.0, 5.0], [v / 2, -v / 2], [0, 0], [0, 0], [0.5, 0.5],
               [1.0, 1.0], n_flow=2, dt=dt, e_n=e_n)  # fmt: skip
    ke0 = kinetic(s)
    dissipated = 0.0
    worst = 0.0
    touched = False
    for _ in range(int(round(0.03 / dt))):
        s.advance(1)
        tot, f = sample(s)
        touched |= len(f) > 0
        # rectangle rule on the step's end (the power at the step's end times dt); the
        # trapezoid on the step, with 0 before the first contact step
        dissipated += tot[POWER_N] * dt
        assert tot[POWER_T] == 0.0 and tot[POWER_SLIP] == 0.0 and tot[ENERGY_T] == 0.0
        worst = max(worst, abs(kinetic(s) + tot[ENERGY_N] + dissipated - ke0))
    assert touched and len(s.contacts()[0]) == 0
    return ke0, kinetic(s), dissipated, worst


@pytest.mark.parametrize("e_n", [0.5, 0.8])
def test_binary_collision_loses_what_the_normal_dashpot_dissipates(e_n):
    """KE lost = integral of power_n = (1/2) m_eff v^2 (1 - e_n^2), to the integrator's
    accuracy: the errors are first order in dt (the dashpot sees the half-step velocity, the
    contact starts and ends between steps, power_n is sampled at the step ends), of either sign
    with the phase of the steps in the collision: below omega_0 dt / 2 (omega_0 =
    sqrt(k_n / m_eff) = 447) over four phases, and the worst of them halves with dt."""
    m_eff, v = 0.5, 1.0
    exact = 0.5 * m_eff * v**2 * (1 - e_n**2)
    omega0 = math.sqrt(KN / m_eff)
    le = math.log(e_n)
    gamma_n = -2 * le / math.sqrt(math.pi**2 + le**2) * math.sqrt(KN * m_eff)
    worst_int, worst_exact = [], []
    for dt in (1e-4, 5e-5):
        err_int, err_exact = [], []
        for phase in (0.0, 0.25, 0.5, 0.75):  # the contact's start within a step
            ke0, ke1, dissipated, worst = collision(dt, e_n, v, gap=1e-3 + phase * dt * v)
            lost = ke0 - ke1
            err_int.append(dissipated / lost - 1)
            err_exact.append(lost / exact - 1)
            # the ledger KE + energy_n + dissipated = KE before holds at every step of the
            # contact, to less than the dashpot's dissipation over one step at the impact
            assert worst < gamma_n * v**2 * dt
        print(
            f"e_n={e_n} dt={dt:g}: int D_n dt / KE lost - 1 =",
            " ".join(f"{x:+.2e}" for x in err_int),
            "; KE lost / (m_eff v^2 (1 - e_n^2) / 2) - 1 =",
            " ".join(f"{x:+.2e}" for x in err_exact),
        )
        worst_int.append(np.max(np.abs(err_int)))
        worst_exact.append(np.max(np.abs(err_exact)))
        assert worst_int[-1] < 0.5 * omega0 * dt and worst_exact[-1] < 0.5 * omega0 * dt
    # first order: halving dt about halves the worst errors
    assert worst_int[1] < 0.7 * worst_int[0] and worst_exact[1] < 0.7 * worst_exact[0]


def spinning_between_walls(omega, mass, delta=1e-3, **kw):
    """A flowing disk (r = 1/2) spinning at omega between two fixed wall disks (r = 1/2) left
    and right of it, both overlapping it by delta: the forces on it cancel (it stays in place,
    the overlaps and F_n = k_n delta stay constant), the torques add."""
    d = 1.0 - delta
    return system([10.0, 10.0 - d, 10.0 + d], [5.0, 5.0, 5.0], [0, 0, 0], [0, 0, 0],
                  [omega, 0, 0], [0.5, 0.5, 0.5], [mass, 1.0, 1.0], n_flow=1, n_bottom=2,
                  **kw)  # fmt: skip


@pytest.mark.parametrize("gamma_t", [0.0, 10.0])
def test_sliding_contact_dissipates_mu_fn_v(gamma_t):
    """A heavy disk spinning at v / r on two fixed disks under the constant load F_n = k_n
    delta: once the springs reach the Coulomb limit, power_t + power_slip = mu F_n v in each
    contact (power_t = gamma_t v^2), power_n = 0, energy_t the spring at the limit; the
    rotational energy lost over the sliding equals the integral of the dissipated power."""
    mu, delta, r, omega0, mass = 0.5, 1e-3, 0.5, 2.0, 1e4
    s = spinning_between_walls(omega0, mass, delta, mu=mu, gamma_t=gamma_t)
    fn = KN * delta  # the load, from the geometry
    s.advance(200)  # the springs build up (~18 steps) and reach the limit
    ke0 = kinetic(s)
    dissipated = 0.0
    dt = s.dt
    for _ in range(1000):
        s.advance(1)
        tot, f = sample(s)
        assert len(f) == 2
        v = s.omega[0] * r  # the sliding speed (the disk's centre stays at rest)
        np.testing.assert_allclose(f[:, FN], fn, rtol=1e-9)
        np.testing.assert_allclose(f[:, POWER_T], gamma_t * v**2, rtol=1e-9)
        np.testing.assert_allclose(f[:, POWER_SLIP], mu * fn * v - gamma_t * v**2, rtol=1e-3)
        np.testing.assert_allclose(f[:, POWER_N], 0.0, atol=1e-12 * mu * fn * v)
        spring = (mu * fn - gamma_t * v) / KT  # the spring held at the limit
        np.testing.assert_allclose(f[:, ENERGY_T], 0.5 * KT * spring**2, rtol=1e-3)
        np.testing.assert_allclose(f[:, ENERGY_N], 0.5 * KN * delta**2, rtol=1e-9)
        dissipated += (tot[POWER_T] + tot[POWER_SLIP]) * dt
    lost = ke0 - kinetic(s)
    v = s.omega[0] * r
    print(
        f"gamma_t={gamma_t}: slip power / (mu F_n v) - 1 = "
        f"{(f[0, POWER_SLIP] + f[0, POWER_T]) / (mu * fn * v) - 1:.2e}; "
        f"int D dt / KE lost - 1 = {dissipated / lost - 1:.2e}"
    )
    assert v == pytest.approx(omega0 * r, rel=0.01)  # constant speed to 1 %
    assert dissipated == pytest.approx(lost, rel=1e-3)


def test_sticking_contact_stores_and_returns_its_energy():
    """A disk given a small spin between two fixed disks: the tangential springs stay below the
    Coulomb limit, nothing is dissipated (power_n = power_t = power_slip = 0), and the
    rotational energy goes into energy_t (all of it when the disk stops, a quarter of the
    torsional period) and comes back when the springs unload (half a period)."""
    mu, delta, r, mass, omega0 = 0.5, 1e-3, 0.5, 1.0, 0.5
    s = spinning_between_walls(omega0, mass, delta, mu=mu)
    ke0 = kinetic(s)
    inertia = 0.5 * mass * r**2
    period = 2 * math.pi / math.sqrt(2 * KT * r**2 / inertia)  # two springs k_t at lever r
    steps = int(round(period / s.dt))
    ke, et, omega = [], [], []
    for _ in range(steps):
        s.advance(1)
        tot, f = sample(s)
        assert len(f) == 2
        assert np.all(np.abs(f[:, FT]) < mu * f[:, FN])  # sticking throughout
        assert np.all(f[:, POWER_SLIP] == 0.0) and np.all(f[:, POWER_T] == 0.0)
        assert np.all(np.abs(f[:, POWER_N]) <= 1e-20)
        # the spring as stored is the spring force's: F_t = -k_t xi while sticking
        np.testing.assert_allclose(f[:, ENERGY_T], f[:, FT] ** 2 / (2 * KT), rtol=1e-12)
        ke.append(kinetic(s))
        et.append(tot[ENERGY_T])
        omega.append(s.omega[0])
    ke, et, omega = np.array(ke), np.array(et), np.array(omega)
    stop = int(np.argmin(np.abs(omega[: steps // 2])))  # the disk at rest: springs loaded
    half = int(np.argmin(omega))  # spinning back at -omega0: springs unloaded
    print(
        f"energy_t at the stop / KE0 - 1 = {et[stop] / ke0 - 1:.2e} (omega there "
        f"{omega[stop]:.1e}); max |KE + E_t - KE0| / KE0 = "
        f"{np.max(np.abs(ke + et - ke0)) / ke0:.2e}; KE given back at half period / KE0 - 1 "
        f"= {ke[half] / ke0 - 1:.2e}, energy_t there / KE0 = {et[half] / ke0:.1e}"
    )
    assert et[stop] == pytest.approx(ke0, rel=3e-3)
    assert np.max(np.abs(ke + et - ke0)) < 3e-3 * ke0  # Verlet's bounded energy error
    assert ke[half] == pytest.approx(ke0, rel=3e-3) and et[half] < 3e-3 * ke0


def test_every_contact_of_a_dense_sheared_packing_has_the_law_s_terms():
    """A dense packing with friction, spins and a row of wall disks: every contact's columns
    (reported by disk id after the list's re-sorting) against the law recomputed here from the
    disks' positions, velocities and masses: power_n = gamma_n v_n^2 with m_eff (m_p against a
    wall disk), power_slip = k_t xi (v_t - dxi/dt) where |F_t| = mu |F_n| else 0, with xi =
    -F_t / k_t and the limit's motion dxi/dt = -s mu dF_n/dt / k_t, dF_n/dt = k_n v_n +
    gamma_n dv_n/dt from the accelerations that the contact forces give the disks (summed
    here from the table), energy_n = k_n delta^2 / 2, energy_t = F_t^2 / (2 k_t) (gamma_t = 0:
    F_t = -k_t xi, truncated or not)."""
    rng = np.random.default_rng(11)
    mu, e_n = 0.5, 0.5
    xs, ys = np.meshgrid(np.arange(10) * 0.98 + 0.5, np.arange(6) * 0.98 + 1.0)
    n = xs.size
    xw = np.arange(10) * 0.98 + 0.5
    x = np.concatenate([xs.ravel(), xw])
    y = np.concatenate([ys.ravel(), np.full(10, 0.02)])
    r = np.concatenate([rng.uniform(0.48, 0.5, n), np.full(10, 0.5)])
    m = (2 * r) ** 2
    v = np.concatenate([rng.normal(0, 0.5, (2, n)), np.zeros((2, 10))], axis=1)
    om = np.concatenate([rng.normal(0, 2.0, n), np.zeros(10)])
    s = system(x, y, v[0], v[1], om, r, m, n_flow=n, n_bottom=10, L_x=9.8, mu=mu, e_n=e_n)
    s.advance(40)
    pq, f = s.contacts()
    p, q = pq[:, 0], pq[:, 1]
    X, Y, VX, VY, W, R, M = s.x, s.y, s.vx, s.vy, s.omega, s.radius, s.mass
    lx = X[q] - X[p]
    lx -= 9.8 * np.round(lx / 9.8)
    ly = Y[q] - Y[p]
    d = np.hypot(lx, ly)
    nx, ny = lx / d, ly / d
    vn = (VX[p] - VX[q]) * nx + (VY[p] - VY[q]) * ny
    vt = (VY[p] - VY[q]) * nx - (VX[p] - VX[q]) * ny + W[p] * R[p] + W[q] * R[q]
    wall = q >= n  # ids: flowing 0..n-1 first, p < q
    m_eff = np.where(wall, M[p], M[p] * M[q] / (M[p] + M[q]))
    le = math.log(e_n)
    gamma_n = -2 * le / math.sqrt(math.pi**2 + le**2) * np.sqrt(KN * m_eff)
    sliding = np.abs(f[:, FT]) >= mu * np.abs(f[:, FN]) * (1 - 1e-9)
    assert len(pq) > 40 and wall.sum() > 3 and 0 < sliding.sum() < len(pq)
    scale = np.max(gamma_n * vn**2)
    np.testing.assert_allclose(f[:, POWER_N], gamma_n * vn**2, rtol=1e-9, atol=1e-12 * scale)
    # the disks' accelerations from the table's forces (force on p is f, on q -f; torque
    # r F_t on both; I = m r^2 / 2), none for the wall disks
    fx, fy, tq = np.zeros(len(M)), np.zeros(len(M)), np.zeros(len(M))
    np.add.at(fx, p, f[:, 0])
    np.add.at(fx, q, -f[:, 0])
    np.add.at(fy, p, f[:, 1])
    np.add.at(fy, q, -f[:, 1])
    np.add.at(tq, p, R[p] * f[:, FT])
    np.add.at(tq, q, R[q] * f[:, FT])
    flowing = np.arange(len(M)) < n
    ax, ay = np.where(flowing, fx / M, 0.0), np.where(flowing, fy / M, 0.0)
    alpha = np.where(flowing, tq / (0.5 * M * R**2), 0.0)
    dvx, dvy = VX[p] - VX[q], VY[p] - VY[q]
    ndx, ndy = -(dvx - vn * nx) / d, -(dvy - vn * ny) / d
    a_n = (ax[p] - ax[q]) * nx + (ay[p] - ay[q]) * ny + dvx * ndx + dvy * ndy
    xi = -f[:, FT] / KT
    xi_dot = -np.sign(f[:, FT]) * mu * np.sign(f[:, FN]) * (KN * vn + gamma_n * a_n) / KT
    assert alpha.any()  # (the tangential acceleration enters only with gamma_t > 0)
    expected = np.where(sliding, KT * xi * (vt - xi_dot), 0.0)
    np.testing.assert_allclose(f[:, POWER_SLIP], expected, rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(expected)))  # fmt: skip
    assert np.all(f[:, POWER_T] == 0.0)
    np.testing.assert_allclose(f[:, ENERGY_N], 0.5 * KN * (R[p] + R[q] - d) ** 2, rtol=1e-9)
    np.testing.assert_allclose(f[:, ENERGY_T], f[:, FT] ** 2 / (2 * KT), rtol=1e-9,
                               atol=1e-12 * np.max(f[:, ENERGY_T]))  # fmt: skip
