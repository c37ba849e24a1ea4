"""Contact physics of the DEM: restitution, Coulomb friction, energy, momentum, Newton III."""

import math

import numpy as np
import pytest

from granflow.config import DEFAULTS
from granflow.dem.system import BlowUpError, System

KN = DEFAULTS["k_n"]


def make_system(x, y, vx, vy, omega, radius, mass=None, n_flow=None, n_bottom=0, **kw):
    radius = np.asarray(radius, float)
    mass = (2 * radius) ** 2 if mass is None else mass
    params = dict(
        L_x=30.0, k_n=KN, k_t=2 * KN / 7, e_n=0.5, mu=0.5, gamma_t=0.0, P0=1.0,
        g_p=math.inf, V_top=0.0, dt=1e-4, skin=0.3,
    )  # fmt: skip
    params.update(kw)
    n = len(radius)
    return System.from_disks(
        x=x, y=y, vx=vx, vy=vy, omega=omega, radius=radius, mass=mass,
        n_flow=n if n_flow is None else n_flow, n_bottom=n_bottom, **params,
    )  # fmt: skip


def collide(r1, r2, v, e_n=0.5, wall=False, steps=3000):
    """Head-on collision along x; returns the measured restitution."""
    gap = 0.01
    x = [10.0, 10.0 + r1 + r2 + gap]
    if wall:  # disk 1 is a fixed wall disk (infinite mass)
        s = make_system(x[::-1], [5, 5], [-v, 0], [0, 0], [0, 0], [r2, r1], n_flow=1,
                        n_bottom=1, e_n=e_n)  # fmt: skip
        s.advance(steps)
        return s.vx[0] / v
    s = make_system(x, [5, 5], [v, 0], [0, 0], [0, 0], [r1, r2], e_n=e_n)
    s.advance(steps)
    return (s.vx[1] - s.vx[0]) / v


@pytest.mark.parametrize("e_n", [0.5, 0.8])
@pytest.mark.parametrize("r1,r2,wall", [(0.5, 0.5, False), (0.4, 0.6, False), (0.45, 0.5, True)])
def test_head_on_restitution_matches_e_n(e_n, r1, r2, wall):
    e = collide(r1, r2, 1.0, e_n=e_n, wall=wall)
    assert e == pytest.approx(e_n, rel=0.01)


def test_contact_duration():
    """Two unit disks: contact lasts about pi sqrt(m_eff / k_n) (about 7e-3)."""
    s = make_system([10.0, 11.0005], [5, 5], [0.5, -0.5], [0, 0], [0, 0], [0.5, 0.5])
    steps_in_contact = 0
    for _ in range(300):
        s.advance(1)
        if len(s.contacts()[0]):
            steps_in_contact += 1
    t_c = steps_in_contact * 1e-4
    assert t_c == pytest.approx(math.pi * math.sqrt(0.5 / KN), rel=0.05)


@pytest.mark.parametrize("vt", [0.5, 5.0])
def test_oblique_impact_respects_coulomb(vt):
    """|F_t| <= mu |F_n| at every step; both sticking and sliding occur."""
    mu = 0.5
    s = make_system([10.0, 11.003], [5.0, 5.0], [1.0, 0.0], [vt, 0.0], [0, 0], [0.5, 0.5], mu=mu)
    stick = slide = 0
    for _ in range(200):
        s.advance(1)
        pq, f = s.contacts()
        for fn, ft in f[:, 4:6]:
            assert abs(ft) <= mu * abs(fn) * (1 + 1e-12) + 1e-300
            if abs(ft) < mu * abs(fn) * (1 - 1e-9):
                stick += 1
            else:
                slide += 1
    assert slide > 0
    if vt < 1.75:  # k_t v_t / (k_n v_n) < mu: sticks at first
        assert stick > 0
    # friction spun the disks up
    assert abs(s.omega[0]) > 0


def test_energy_conserved_without_dissipation():
    """e_n = 1, mu = 0: total energy drift below 1e-3 over 1e4 steps (dense gas, fixed walls)."""
    rng = np.random.default_rng(3)
    nx, ny = 10, 6
    xs, ys = np.meshgrid(np.arange(nx) * 1.5 + 0.75, np.arange(ny) * 1.5 + 1.5)
    n = nx * ny
    r = rng.uniform(0.4, 0.6, n)
    nw = 12
    xw = (np.arange(nw) + 0.5) * 15.0 / nw
    x = np.concatenate([xs.ravel(), xw, xw])
    y = np.concatenate([ys.ravel(), np.zeros(nw), np.full(nw, ny * 1.5 + 1.5)])
    rad = np.concatenate([r, np.full(2 * nw, 0.5)])
    v = rng.normal(0, 2.0, (2, n))
    s = make_system(
        x, y, np.concatenate([v[0], np.zeros(2 * nw)]), np.concatenate([v[1], np.zeros(2 * nw)]),
        np.zeros(n + 2 * nw), rad, n_flow=n, n_bottom=nw, L_x=15.0, e_n=1.0, mu=0.0,
    )  # fmt: skip

    def energy():
        return sum(s.kinetic_energy()) + s.elastic_energy()

    e0 = energy()
    s.advance(10_000)
    assert s.n_builds > 0
    assert abs(energy() - e0) / e0 < 1e-3


def test_periodic_box_conserves_momentum():
    """No walls, friction and damping on: total momentum is conserved to round-off."""
    rng = np.random.default_rng(5)
    n = 80
    xs, ys = np.meshgrid(np.arange(10) * 1.1 + 0.5, np.arange(8) * 1.1)
    r = rng.uniform(0.4, 0.54, n)
    v = rng.normal(0, 1.0, (2, n))
    om = rng.normal(0, 1.0, n)
    s = make_system(xs.ravel(), ys.ravel(), v[0], v[1], om, r, L_x=11.0)
    p0 = np.array([np.sum(s.mass * s.vx), np.sum(s.mass * s.vy)])
    e0 = sum(s.kinetic_energy())
    s.advance(5000)
    # the disks collided (the dashpots and friction took energy): momentum is tested under load
    assert sum(s.kinetic_energy()) < 0.9 * e0
    p1 = np.array([np.sum(s.mass * s.vx), np.sum(s.mass * s.vy)])
    scale = np.sum(s.mass * np.hypot(s.vx, s.vy))
    assert np.all(np.abs(p1 - p0) <= 1e-12 * scale)


def test_newton_third_law_every_contact():
    """Disk forces are exactly the sum of +f (as p) and -f (as q) over the contact table."""
    rng = np.random.default_rng(8)
    xs, ys = np.meshgrid(np.arange(10) * 0.98 + 0.5, np.arange(6) * 0.98)
    n = xs.size
    r = rng.uniform(0.48, 0.5, n)
    s = make_system(xs.ravel(), ys.ravel(), rng.normal(0, .3, n), rng.normal(0, .3, n),
                    np.zeros(n), r, L_x=9.8)  # fmt: skip
    s.advance(50)
    pq, f = s.contacts()
    assert len(pq) > 20
    fx = np.zeros(n)
    fy = np.zeros(n)
    tq = np.zeros(n)
    np.add.at(fx, pq[:, 0], f[:, 0])
    np.add.at(fx, pq[:, 1], -f[:, 0])
    np.add.at(fy, pq[:, 0], f[:, 1])
    np.add.at(fy, pq[:, 1], -f[:, 1])
    np.add.at(tq, pq[:, 0], s.radius[pq[:, 0]] * f[:, 5])
    np.add.at(tq, pq[:, 1], s.radius[pq[:, 1]] * f[:, 5])
    np.testing.assert_allclose(s.fx, fx, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(s.fy, fy, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(s.torque, tq, rtol=1e-12, atol=1e-9)
    # force = -fn n + ft t with n from p to q
    d = np.hypot(f[:, 2], f[:, 3])
    nx, ny = f[:, 2] / d, f[:, 3] / d
    np.testing.assert_allclose(f[:, 0], -f[:, 4] * nx - f[:, 5] * ny, atol=1e-9)
    np.testing.assert_allclose(f[:, 1], -f[:, 4] * ny + f[:, 5] * nx, atol=1e-9)
    np.testing.assert_allclose(f[:, 6], s.radius[pq[:, 0]] + s.radius[pq[:, 1]] - d)


def test_blow_up_names_the_step():
    s = make_system([10.0, 11.2], [5, 5], [400.0, 0], [0, 0], [0, 0], [0.5, 0.5])
    with pytest.raises(BlowUpError, match=r"step \d+") as exc:
        s.advance(1000)
    assert 0 < exc.value.step < 1000
