"""The DEM against an independent reference (``tests/dem_reference.py``, plain NumPy, all
pairs, no code shared with ``granflow.dem``): forces, contact table and trajectories of a small
dense sheared cell with walls, and the damping coefficient against the analytic restitution of
the damped oscillator.

These are physics checks of the fast kernels (neighbour list, slots, blocks, force ranges,
fused kicks) against the model written from docs/dem.md; they agree to round-off, not bit for
bit (the reference sums each disk's forces in another order).
"""

import math

import numpy as np
import pytest

from granflow.dem.system import System

from .dem_reference import (
    ReferenceDEM,
    damped_oscillator_restitution,
    integrate_oscillator,
)

MODEL = dict(L_x=6.0, k_n=1e5, k_t=2e5 / 7, e_n=0.5, mu=0.5, gamma_t=0.0, P0=1.0, g_p=1000.0,
             V_top=5.0, dt=1e-4)  # fmt: skip


def dense_cell(seed=4):
    """36 flowing disks on a hexagonal lattice of spacing 1 (d in [0.94, 1.03]: about half the
    lattice neighbours overlap, by up to 0.03), 6 + 6 wall disks, random velocities of a few
    d per time unit and spins: contacts open and close, some slide, the list is rebuilt."""
    rng = np.random.default_rng(seed)
    L = MODEL["L_x"]
    row, col = np.divmod(np.arange(36), 6)
    x = (col + 0.5 * (row % 2)) * 1.0
    y = 0.95 + row * math.sqrt(3) / 2
    H = y.max() + 0.95
    xw = np.arange(6) * 1.0 + 0.25
    r = np.concatenate([rng.uniform(0.47, 0.515, 36), np.full(12, 0.5)])
    n = len(r)
    v = np.zeros((3, n))
    v[:, :36] = rng.normal(0.0, 2.0, (3, 36))
    return dict(
        x=np.concatenate([x, xw, xw]) % L, y=np.concatenate([y, np.zeros(6), np.full(6, H)]),
        vx=v[0], vy=v[1], omega=v[2], radius=r, mass=(2 * r) ** 2, n_flow=36, n_bottom=6,
        H=H, **MODEL,
    )  # fmt: skip


def both(skin=0.02):
    cell = dense_cell()
    return System.from_disks(**cell, skin=skin), ReferenceDEM(**cell)


def assert_forces_match(s, ref, rel=1e-12):
    """Per disk, to ``rel`` of the magnitudes its force sum adds up."""
    for name in ("fx", "fy"):
        err = np.abs(getattr(s, name) - getattr(ref, name))
        assert np.all(err <= rel * ref.scale), (name, np.max(err / np.maximum(ref.scale, 1e-300)))
    err = np.abs(s.torque - ref.torque)
    assert np.all(err <= rel * ref.scale * ref.r), ("torque", err.max())


def test_forces_and_contacts_after_one_step_match_the_reference():
    s, ref = both()
    assert_forces_match(s, ref)  # F_0 at set-up
    s.advance(1)
    ref.step()
    assert_forces_match(s, ref)
    pq, f = s.contacts()
    mine = np.lexsort((pq[:, 1], pq[:, 0]))
    pq, f = pq[mine], f[mine]
    order = np.lexsort((ref.pairs["q"], ref.pairs["p"]))
    np.testing.assert_array_equal(pq, np.column_stack([ref.pairs["p"], ref.pairs["q"]])[order])
    scale = np.abs(ref.pairs["fn"]).max()
    np.testing.assert_allclose(f[:, 4], ref.pairs["fn"][order], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(f[:, 5], ref.pairs["ft"][order], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(f[:, 6], ref.pairs["overlap"][order], rtol=0, atol=1e-15)
    assert len(pq) > 1.2 * 36  # dense: more contacts than disks, walls included
    assert (pq[:, 1] >= 36).any()
    sliding = np.abs(ref.pairs["ft"]) >= 0.5 * np.abs(ref.pairs["fn"]) * (1 - 1e-12)
    assert 0 < sliding.sum() < len(sliding)  # both sliding and sticking contacts


def test_fifty_steps_of_a_dense_sheared_cell_follow_the_reference():
    s, ref = both()
    L = MODEL["L_x"]
    worst = {}
    for _ in range(50):
        s.advance(1)
        ref.step()
        dx = (s.x - ref.x + 0.5 * L) % L - 0.5 * L
        for name, err, scale in (
            ("x", dx, 1.0), ("y", s.y - ref.y, 1.0), ("H", s.H - ref.H, 1.0),
            ("vx", s.vx - ref.vx, 10.0), ("vy", s.vy - ref.vy, 10.0),
            ("omega", s.omega - ref.omega, 10.0),
        ):  # fmt: skip
            worst[name] = max(worst.get(name, 0.0), float(np.max(np.abs(err))) / scale)
    # round-off (measured: positions equal, velocities within 3e-15 of 10 d per time unit)
    assert max(worst.values()) < 1e-13, worst
    assert s.n_builds >= 3  # the list was rebuilt (springs carried over) during the 50 steps
    assert ref.H != dense_cell()["H"]  # the wall moved under pressure control
    assert np.max(np.abs(s.omega[:36])) > 0


@pytest.mark.parametrize("e_n", [0.1, 0.5, 0.9, 0.99])
def test_damping_coefficient_gives_the_analytic_restitution(e_n):
    """gamma_n = c(e_n) sqrt(k_n m_eff) is the damping whose oscillator returns at e_n: the
    closed-form solution of m x'' = -k x - gamma x' and an RK4 integration of it."""
    from granflow.dem.contact import damping_coefficient_factor

    c = damping_coefficient_factor(e_n)
    assert damped_oscillator_restitution(c) == pytest.approx(e_n, rel=1e-12)
    assert integrate_oscillator(c) == pytest.approx(e_n, rel=1e-6)


def test_no_damping_for_perfectly_elastic_contacts():
    from granflow.dem.contact import damping_coefficient_factor

    assert damping_coefficient_factor(1.0) == 0.0
    assert integrate_oscillator(0.0) == pytest.approx(1.0, rel=1e-6)
