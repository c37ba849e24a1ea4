"""The protocol's statistics against series with known answers: the drift test, the
stationarity test of a stage (it can fail: a wall that drifts at the rate the paper's law
gives for P_w off P0 is not steady)."""

import numpy as np
import pytest

from granflow.dem.diagnostics import TS_COLUMNS
from granflow.dem.protocol import (
    block_means,
    compression_test,
    drift_test,
    is_stationary,
    stationarity_test,
    t_critical,
)


def test_t_critical_matches_known_quantiles():
    assert t_critical(1) == pytest.approx(12.71, abs=0.01)
    assert t_critical(6) == pytest.approx(2.447, abs=0.001)
    assert t_critical(1000) == 1.96


def test_block_means_of_a_ramp_are_its_values_at_the_block_centres():
    t = np.arange(1, 1001) * 0.01  # (0, 10]
    means, centres = block_means(t, 3.0 * t, 10.0, 2.0, 4)
    np.testing.assert_allclose(centres, [3.0, 5.0, 7.0, 9.0])
    np.testing.assert_allclose(means, 3.0 * centres, atol=0.016)  # half a sample step
    assert block_means(t, t, 10.0, 2.0, 6) is None  # the window reaches before the data


def test_drift_test_finds_a_line_and_its_slope():
    c = np.arange(8.0)
    rng = np.random.default_rng(1)
    m = 2.0 + 0.5 * c + 0.01 * rng.standard_normal(8)
    d = drift_test(m, c)
    assert d["slope"] == pytest.approx(0.5, abs=0.01)
    assert d["significant"] and d["z"] > 50


def test_drift_test_false_alarm_rate_on_white_noise_is_at_most_five_percent():
    """Independent block means without drift: |z| above the t quantile in 5 % of the cases
    without the correlation correction; the correction (which a positive sample lag-1
    correlation of white noise triggers too) only lowers that."""
    rng = np.random.default_rng(7)
    c = np.arange(12.0)
    hits = sum(drift_test(rng.standard_normal(12), c)["significant"] for _ in range(4000))
    assert 0.02 < hits / 4000 < 0.06


def _ar1(rng, n, phi):
    x = np.empty(n)
    x[0] = rng.standard_normal()
    for i in range(1, n):
        x[i] = phi * x[i - 1] + np.sqrt(1 - phi * phi) * rng.standard_normal()
    return x


def test_the_correlation_correction_lowers_false_drifts_of_correlated_block_means():
    """Block means with lag-1 correlation 0.6 (blocks shorter than the correlation time) and
    no drift: the plain line test cries drift in ~27 % of the windows, the corrected one in
    ~19 % (the lag-1 correlation of 12 residuals is underestimated, so the correction is
    partial: the preparation then runs longer, never shorter); a real drift of 3 standard
    deviations over the window is still found in most cases."""
    rng = np.random.default_rng(11)
    c = np.arange(12.0)
    plain = corrected = 0
    for _ in range(3000):
        d = drift_test(_ar1(rng, 12, 0.6), c)
        corrected += d["significant"]
        se_plain = d["slope_se"] / np.sqrt((1 + d["lag1"]) / (1 - d["lag1"]))
        plain += abs(d["slope"] / se_plain) > t_critical(10)
    assert plain / 3000 > 0.24
    assert corrected / 3000 < 0.22
    found = sum(drift_test(_ar1(rng, 12, 0.6) + 0.5 * c, c)["significant"] for _ in range(1000))
    assert found / 1000 > 0.7


def _stage(
    P_mean,
    L_over_g,
    seconds=16.0,
    dt=0.01,
    seed=0,
    P_noise=0.3,
    ke_trend=0.0,
    ke0=100.0,
    ke_noise=1.0,
    F_top=0.0,
):
    """Timeseries rows of a stage whose wall follows dH/dt = (P_w - P0) L/g, P0 = 1; the
    kinetic energy ke0 (1 + ke_trend t / seconds) plus white noise, the top wall's x force
    F_top."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds / dt))
    t = np.arange(1, n + 1) * dt
    P = P_mean + P_noise * rng.standard_normal(n)
    H = 50.0 + np.cumsum((P - 1.0) * L_over_g * dt)
    ke = ke0 * (1.0 + ke_trend * t / seconds) + ke_noise * rng.standard_normal(n)
    ts = np.zeros((n, len(TS_COLUMNS)))
    ts[:, 1], ts[:, 2], ts[:, 3], ts[:, 4], ts[:, 7] = t, H, P, ke, F_top
    return ts, t[-1]


CFG = {"steady_tol_ke": 0.05, "steady_tol_P": 0.03, "steady_tol_power": 0.01}
NO_SHEAR = {"V_top": 0.0, "L_x": 60.0}  # no power flows in: the relative kinetic-energy rule


def test_a_paper_wall_at_the_wrong_pressure_is_not_steady():
    """The paper's g_p (L/g = 60/31623) barely moves H, but the drift is resolved and means
    a wall pressure 0.22 P0 low: the test fails (the spread of H it replaces passed)."""
    L_over_g = 60.0 / 31622.8
    ts, t_end = _stage(0.78, L_over_g, P_noise=0.05)
    stat = stationarity_test(ts, t_end, 2.0, 8, L_over_g=L_over_g, P0=1.0, **NO_SHEAR)
    assert stat["H"]["significant"]
    assert stat["H_drift_P"] == pytest.approx(-0.22, abs=0.02)
    assert stat["P_w"] == pytest.approx(0.78, abs=0.01)
    assert not is_stationary(stat, CFG)
    spread_H = np.ptp(block_means(ts[:, 1], ts[:, 2], t_end, 2.0, 8)[0]) / 50.0
    assert spread_H < 0.002  # the old criterion's threshold: it could not see this


def test_a_wall_at_P0_with_flat_kinetic_energy_is_steady_and_a_decaying_one_is_not():
    L_over_g = 60.0 / 31622.8
    ts, t_end = _stage(1.0, L_over_g, seed=3)
    stat = stationarity_test(ts, t_end, 2.0, 8, L_over_g=L_over_g, P0=1.0, **NO_SHEAR)
    assert abs(stat["H_drift_P"]) < 0.03 and is_stationary(stat, CFG)
    ts, t_end = _stage(1.0, L_over_g, seed=3, ke_trend=-0.2)  # loses 20 % over the window
    stat = stationarity_test(ts, t_end, 2.0, 8, L_over_g=L_over_g, P0=1.0, **NO_SHEAR)
    # the fitted line's change over the 16-unit window, relative to the window's mean (0.9)
    assert stat["ke_drift"] == pytest.approx(-0.2 / 0.9, abs=0.01)
    assert not is_stationary(stat, CFG)


def test_compression_ends_when_H_stops_coming_down():
    """H falling at 0.5 d per time unit from 60: the last 2-unit block (mean 55.5) sits 1 d
    below the one before (56.5), H_drop = 1 / 56; a flat H gives 0."""
    t = np.arange(1, 1001) * 0.01
    ts = np.zeros((len(t), len(TS_COLUMNS)))
    ts[:, 1], ts[:, 2], ts[:, 3] = t, 60.0 - 0.5 * t, 1.0
    stat = compression_test(ts, 10.0, 2.0)
    assert stat["H_drop"] == pytest.approx(1.0 / 56.0, rel=1e-3)
    assert stat["P_w"] == pytest.approx(1.0)
    ts[:, 2] = 55.0
    assert compression_test(ts, 10.0, 2.0)["H_drop"] == 0.0
    assert compression_test(ts, 10.0, 11.0) is None  # the earlier block lies before the data


def test_a_slow_decay_of_a_large_kinetic_energy_is_not_steady():
    """The V_top = 100 case measured on main at 3f50706: E = 4.85e6, wall power 4764 per time
    unit (F_shear_top = -47.64), dE/dt = -753 per time unit. Over the 24-unit window E changes
    by 0.37 %, which the relative rule (2 %) accepted; on the power scale the drift is -15.8 %
    of what flows through the cell and fails. The same cell without the drift passes, and one
    whose drift the window cannot resolve (the interval reaches past 2 %) fails."""
    L_over_g = 60.0 / 31622.8
    shear = {"V_top": 100.0, "L_x": 60.0}
    trend = -753.0 * 24.0 / 4.85e6  # relative change over the 24-unit stage
    ts, t_end = _stage(1.0, L_over_g, seconds=24.0, seed=5, ke0=4.85e6, ke_trend=trend,
                       ke_noise=3000.0, F_top=-47.64)  # fmt: skip
    stat = stationarity_test(ts, t_end, 2.0, 12, L_over_g=L_over_g, P0=1.0, **shear)
    assert abs(stat["ke_drift"]) < 0.02  # the old rule's tolerance: it passed
    assert stat["power"] == pytest.approx(4764.0)
    assert stat["ke_power_ratio"] == pytest.approx(-753.0 / 4764.0, abs=0.01)
    assert not is_stationary(stat, CFG)
    ts, t_end = _stage(1.0, L_over_g, seconds=24.0, seed=5, ke0=4.85e6, ke_noise=3000.0,
                       F_top=-47.64)  # fmt: skip
    stat = stationarity_test(ts, t_end, 2.0, 12, L_over_g=L_over_g, P0=1.0, **shear)
    assert abs(stat["ke_power_ratio"]) < 0.01 and is_stationary(stat, CFG)
    ts, t_end = _stage(1.0, L_over_g, seconds=24.0, seed=5, ke0=4.85e6, ke_noise=60000.0,
                       F_top=-47.64)  # fmt: skip
    stat = stationarity_test(ts, t_end, 2.0, 12, L_over_g=L_over_g, P0=1.0, **shear)
    assert stat["ke_power_ratio_se"] > 0.01  # unresolved: not shown to be steady
    assert not is_stationary(stat, CFG)


def test_production_drift_spans_the_production_and_records_the_ratio():
    """A production of 64 time units whose E falls at 2 % of the wall power: the drift test
    over 16 blocks spanning it finds the ratio and fails; a flat one passes."""
    from granflow.dem.protocol import production_drift

    cfg = {**CFG, "L_x": 60.0, "g_p": 31622.8, "P0": 1.0, "V_top": 10.0}
    power = 10.0 * 30.0
    ts, _ = _stage(1.0, 0.0, seconds=64.0, seed=2, ke0=5e4, ke_trend=-0.02 * power * 64 / 5e4,
                   ke_noise=50.0, F_top=-30.0, P_noise=0.0)  # fmt: skip
    d = production_drift(ts, cfg)
    assert d["power"] == pytest.approx(power)
    assert d["ke_power_ratio"] == pytest.approx(-0.02, abs=0.003)
    assert not d["stationary"]
    ts[:, 4] = 5e4 + 50.0 * np.random.default_rng(4).standard_normal(len(ts))
    assert production_drift(ts, cfg)["stationary"]
    assert production_drift(ts[:10], cfg) is None


def test_production_drift_without_wall_power_falls_back_to_the_relative_rule():
    """No power flows in (the wall force is 0): the ratio is NaN and the verdict comes from
    the relative change of E (steady_tol_ke)."""
    from granflow.dem.protocol import production_drift

    cfg = {**CFG, "L_x": 60.0, "g_p": 31622.8, "P0": 1.0, "V_top": 10.0}
    ts, _ = _stage(1.0, 0.0, seconds=64.0, seed=2, ke0=100.0, ke_trend=-0.5, P_noise=0.0)
    d = production_drift(ts, cfg)
    assert np.isnan(d["ke_power_ratio"]) and d["ke_drift"] < -0.3
    assert not d["stationary"]
