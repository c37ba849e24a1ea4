"""The production wall law pins <P_w>: the error of the wall pressure and of the wall forces
(:class:`granflow.study.dissipation.PressureLaw`) against many independent synthetic walls.

The synthetic wall moves by the filtered law exactly as ``granflow.dem.wall._wall_update`` does
(written out here, sharing no code): P_w = P0 - kappa (H - H0) + xi, xi coloured noise of std 3
(the rapid flow's row-to-row scatter), the running mean Pbar over tau, dH/dt = (Pbar - P0) L /
g_s + (P_w - Pbar) L / g_f. Each realisation starts from its own stationary state (a burn-in),
as a production starts after the steady stage."""

import numpy as np
import pandas as pd
import pytest

from granflow.study import stats
from granflow.study.dissipation import PressureLaw, wall_summary

L, G_SOFT, G_FAST, TAU, P0, DT, ROW = 60.0, 300.0, 31622.8, 1.0, 1.0, 0.01, 4


def _walls(n_real=100, n_steps=24_000, burn=6_000, mu=0.75, seed=7):
    """Rows (means over ROW steps) of n_real independent walls: t, P_w, H and a shear force
    that follows the pressure, F = -L (mu P_w + eta), eta independent noise; and H, Pbar
    before the first step and Pbar after the last."""
    rng = np.random.default_rng(seed)
    h = np.full(n_real, 80.0)
    pbar = np.full(n_real, P0)
    xi = np.zeros(n_real)
    rho = np.exp(-DT / 0.05)
    kick = 3.0 * np.sqrt(1.0 - rho**2)
    f = DT / TAU
    p_rows = np.zeros((n_steps // ROW, n_real))
    h_rows = np.zeros_like(p_rows)
    start = {}
    for k in range(-burn, n_steps):
        if k == 0:
            start = {"H": h.copy(), "Pbar": pbar.copy()}
        xi = rho * xi + kick * rng.standard_normal(n_real)
        p = P0 - 0.5 * (h - 80.0) + xi
        pbar = pbar + (p - pbar) * f
        h = h + DT * ((pbar - P0) * L / G_SOFT + (p - pbar) * L / G_FAST)
        if k >= 0:
            p_rows[k // ROW] += p / ROW
            if k % ROW == ROW - 1:
                h_rows[k // ROW] = h
    t = DT * ROW * np.arange(1, n_steps // ROW + 1)
    shear = -L * (mu * p_rows + 0.3 * rng.standard_normal(p_rows.shape))
    ends = {"H0": start["H"], "Pbar0": start["Pbar"], "Pbar1": pbar}
    return t, p_rows, h_rows, shear, ends


@pytest.fixture(scope="module")
def walls():
    return _walls()


def _law():
    return PressureLaw.of_run(
        {"production_wall": "filtered", "g_p": G_FAST, "production_g_p": G_SOFT,
         "prep_filter_time": TAU}, L)  # fmt: skip


def test_law_of_a_run():
    law = _law()
    assert law.a == pytest.approx(G_SOFT / L)
    assert law.b == pytest.approx(TAU * (1.0 - G_SOFT / G_FAST))
    paper = PressureLaw.of_run({"production_wall": "paper", "g_p": 1e4}, L)
    assert (paper.a, paper.b) == (pytest.approx(1e4 / L), 0.0)
    # a fixed height pins nothing: the blocking error stands
    assert PressureLaw.of_run({"production_wall": "paper", "g_p": float("inf")}, L) is None
    assert PressureLaw.of_run({"production_wall": "filtered", "g_p": 1e4}, L) is None


def test_the_boundary_term_is_the_mean_pressure_minus_p0(walls):
    """Consistency of the law's algebra (an identity, not physics): summed over the steps,
    <P_w> - P0 = a (H_end - H_start) / T + (b / tau) tau (1 - f) (Pbar_end - Pbar_start) / T
    with a, b of :meth:`PressureLaw.of_run` and f = dt / tau, to round-off."""
    t, p, h, _, ends = walls
    law = _law()
    span = t[-1]
    lhs = p.mean(axis=0) - P0
    pbar_term = law.b * (1.0 - DT / TAU) * (ends["Pbar1"] - ends["Pbar0"]) / span
    rhs = law.a * (h[-1] - ends["H0"]) / span + pbar_term
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9)
    # the Pbar part is small beside the H part: Q from H and the rebuilt Pbar suffices
    assert np.std(pbar_term) < 0.5 * np.std(lhs)


def test_pinned_error_matches_the_scatter_of_independent_walls(walls):
    """The boundary-term error of <P_w> is the scatter of the walls' means (to the precision
    100 realisations give, +-7 %, and the endpoint approximation); the blocking error of the
    P_w series overstates it several times over: the wall's own motion holds the mean."""
    t, p, h, _, _ = walls
    law = _law()
    scatter = p.mean(axis=0).std(ddof=1)
    pinned = np.mean([law.mean_se(t, h[:, r], p[:, r]) for r in range(p.shape[1])])
    blocking = np.mean([stats.series_error(p[:, r])[0] for r in range(p.shape[1])])
    assert pinned == pytest.approx(scatter, rel=0.2)
    assert blocking > 3.0 * scatter


def test_wall_summary_errors_with_the_law(walls):
    """tau_wall's error by regression on P_w matches the scatter of the walls' mean shear
    stress; without the law the blocking errors (larger) are kept."""
    t, p, h, shear, _ = walls
    law = _law()
    taus, ses, ses_blocking = [], [], []
    for r in range(p.shape[1]):
        ts = pd.DataFrame({"t": t, "F_shear_top": shear[:, r], "P_w": p[:, r], "H": h[:, r],
                           "ke_trans": 1.0, "ke_rot": 0.0})  # fmt: skip
        pinned = wall_summary(ts, L, 100.0, law)
        plain = wall_summary(ts, L, 100.0)
        taus.append(pinned["tau_wall"])
        ses.append(pinned["tau_wall_se"])
        ses_blocking.append(plain["tau_wall_se"])
        assert pinned["tau_wall"] == plain["tau_wall"]
        assert pinned["wall_power_se"] == pytest.approx(100.0 * pinned["tau_wall_se"])
    scatter = np.std(taus, ddof=1)
    assert np.mean(ses) == pytest.approx(scatter, rel=0.25)
    assert np.mean(ses_blocking) > 2.0 * scatter
