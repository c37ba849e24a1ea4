"""Study tables on synthetic profiles with known answers (tests/study_synthetic.py)."""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granflow.study.dissipation import CHECKS, COLUMNS, RUN_METHOD, dissipation_checks
from granflow.study.layering import layering_table
from granflow.study.profiles import profile_table
from granflow.study.regions import FIELDS, Regions
from granflow.study.scale_dependence import scale_dependence
from granflow.study.stats import STATES

sys.path.insert(0, str(Path(__file__).parent))

from study_synthetic import (
    synthetic_layering,
    synthetic_profiles,
    synthetic_series,
    synthetic_walls,
)  # noqa: E402


@pytest.fixture(scope="module")
def table():
    runs = [synthetic_profiles(v, s, noise=0.01) for v in (1.0, 10.0) for s in (1, 2, 3)]
    return profile_table(runs)


def test_profile_table_has_run_and_ensemble_rows(table):
    assert set(table["stat"]) == {"run", "mean", "std"}
    n_run = (table["stat"] == "run").sum()
    assert (table["stat"] == "mean").sum() == n_run // 3
    mean = table[table["stat"] == "mean"]
    assert (mean["seed"] == -1).all() and (mean["n_seeds"] == 3).all()
    for f in FIELDS:
        assert f in table and f"{f}_se" in table
    assert not mean[FIELDS].isna().any().any()


def test_ensemble_mean_std_and_errors():
    runs = [synthetic_profiles(10.0, s, se_rel=0.02) for s in (1, 2)]
    runs[1]["eps"] += 2.0  # seeds differ by 2 in eps
    t = profile_table(runs)
    r1 = t[(t.stat == "run") & (t.seed == 1)].set_index(["method", "window", "y"]).sort_index()
    r2 = t[(t.stat == "run") & (t.seed == 2)].set_index(["method", "window", "y"]).sort_index()
    m = t[t.stat == "mean"].set_index(["method", "window", "y"]).sort_index()
    s = t[t.stat == "std"].set_index(["method", "window", "y"]).sort_index()
    np.testing.assert_allclose(m["eps"], (r1["eps"] + r2["eps"]) / 2)
    np.testing.assert_allclose(s["eps"], np.sqrt(2.0), rtol=1e-12)
    np.testing.assert_allclose(m["eps_se"], np.hypot(r1["eps_se"], r2["eps_se"]) / 2)
    np.testing.assert_allclose(s["eps_se"], np.sqrt(2.0) / np.sqrt(2.0))
    # parameters equal over seeds are kept, those that differ become missing
    assert (m["L_x"] == 60.0).all()


def test_scale_dependence_babic_grows_artoni_flat(table):
    sd = scale_dependence(table)
    bulk = sd[sd["stat"] == "bulk_mean"].set_index(["V_top", "field", "method", "window"])
    for v in (1.0, 10.0):
        for field in ("eps", "Tk_xx"):
            for w in (1.0, 2.0, 5.0):
                assert bulk.loc[(v, field, "artoni", w), "k_minus_1_pct"] == pytest.approx(0.0)
                expect = 100 * 0.01 * w**2
                assert bulk.loc[(v, field, "babic", w), "k_minus_1_pct"] == pytest.approx(expect)
    prof = sd[sd["stat"] == "profile"]
    assert set(prof["field"]) == {"eps", "Tk_xx"}
    assert not prof["k_minus_1_pct"].isna().any()
    mx = sd[sd["stat"] == "max_abs"]
    assert mx["y"].notna().all() and (mx["k_minus_1_pct_se"] >= 0).all()


def test_scale_dependence_needs_reference(table):
    with pytest.raises(ValueError, match="no reference profile"):
        scale_dependence(table, ref_window=3.0)


def test_bulk_margin_must_leave_a_bulk(table):
    with pytest.raises(ValueError, match="bulk_margin"):
        scale_dependence(table, regions=Regions(bulk_margin=25.0))


def _checks(series_kw=None, seeds=(1, 2, 3), v_tops=(10.0,), walls_kw=None, windows=(2.0,)):
    series_kw, walls_kw = series_kw or {}, walls_kw or {}
    runs = [synthetic_profiles(v, s, windows=windows) for v in v_tops for s in seeds]
    series = pd.concat([synthetic_series(v, s, windows=windows, **series_kw)
                        for v in v_tops for s in seeds])  # fmt: skip
    walls = {(v, s): synthetic_walls(v, **walls_kw) for v in v_tops for s in seeds}
    return dissipation_checks(series, profile_table(runs), walls)


def _get(checks, check, method="artoni", stat="mean", **where):
    c = checks[(checks.check == check) & (checks.method == method) & (checks.stat == stat)]
    for k, v in where.items():
        c = c[c[k] == v]
    assert len(c) >= 1, (check, method, stat)
    return c


@pytest.fixture(scope="module")
def checks():
    return _checks(v_tops=(1.0, 10.0))


def test_checks_table_columns_and_states(checks):
    assert list(checks.columns) == COLUMNS
    assert set(checks["stat"]) == {"run", "mean"}
    assert set(CHECKS) <= set(checks["check"])
    with_tol = checks[checks["check"].isin(list(CHECKS))]
    assert set(with_tol["status"]) <= set(STATES)
    assert checks[~checks["check"].isin(list(CHECKS))]["status"].isna().all()
    assert set(checks["kind"]) == {"physics", "identity", "measure"}


def test_checks_recover_synthetic_values(checks):
    mk = _get(checks, "mismatch_k")
    np.testing.assert_allclose(mk["value"], 0.02 / 1.02, rtol=0.05)
    assert (mk["status"] == "pass").all()
    # Babic's gamma_k holds gamma_gamma: his kinetic "mismatch" is -power_c/power_k
    mb = _get(checks, "mismatch_k", "babic")
    np.testing.assert_allclose(mb["value"], 1 - (0.1 + 1) / 0.102, rtol=0.01)
    assert (mb["status"] == "fail").all()
    pred = _get(checks, "mismatch_k_from_artoni", "babic")
    np.testing.assert_allclose(pred["value"].to_numpy(), mb["value"].to_numpy(), rtol=0.01)
    for name in ("babic_gamma_k", "babic_Tk_xy"):
        assert (_get(checks, name, "babic")["status"] == "pass").all()
    np.testing.assert_allclose(_get(checks, "mu_eff")["value"], 0.3, rtol=0.01)
    np.testing.assert_allclose(_get(checks, "P_over_P0")["value"], 1.0, rtol=0.01)
    gd = _get(checks, "gamma_dot")
    np.testing.assert_allclose(_get(checks, "I")["value"], gd["value"] / np.sqrt(np.pi / 4),
                               rtol=0.01)  # fmt: skip
    for name in ("energy_budget", "energy_budget_ts"):
        e = _get(checks, name, RUN_METHOD)
        assert e["window"].isna().all() and (e["status"] == "pass").all()
    np.testing.assert_allclose(_get(checks, "TcTcs_bulk")["value"], 1e-3, rtol=0.01)
    # the DEM's dissipation: 4 % of the conversion rate is not dissipated, 3/4 of D slides
    for region in ("bulk", "bottom", "top"):
        for method in ("artoni", "babic"):
            g = _get(checks, f"gamma_minus_D_{region}", method)
            np.testing.assert_allclose(g["value"], 0.04 / 0.96, rtol=0.05)
            np.testing.assert_allclose(
                _get(checks, f"D_slip_share_{region}", method)["value"], 0.75, rtol=0.01
            )
            np.testing.assert_allclose(
                _get(checks, f"D_n_share_{region}", method)["value"], 0.25, rtol=0.01
            )
    d = _get(checks, "dissipated_vs_contact_power", RUN_METHOD)
    np.testing.assert_allclose(d["value"], -0.04, atol=0.005)
    ledger = _get(checks, "dissipation_ledger", RUN_METHOD)
    assert len(ledger) and (ledger["status"] == "pass").all()
    closure = _get(checks, "energy_ledger", RUN_METHOD, stat="run")
    np.testing.assert_allclose(closure["value"], 2e-4, rtol=1e-12)
    assert (closure["status"] == "pass").all()
    np.testing.assert_allclose(_get(checks, "ledger_slip_share", RUN_METHOD)["value"],
                               0.6 / 0.9995, rtol=1e-12)  # fmt: skip


def test_the_shear_check_uses_T_yx():
    """T_xy = T_yx + 0.05 next to the walls (wall torque): T_yx stays uniform and carries the
    wall's shear force; T_xy would read a 17 % non-uniformity."""
    c = _checks({"asym": 0.05})
    for zone in ("bottom", "top"):
        u = _get(c, f"Tyx_uniform_{zone}")
        assert abs(u["value"].iloc[0]) < 0.005 and (u["status"] == "pass").all()
        a = _get(c, f"Tasym_{zone}")
        np.testing.assert_allclose(a["value"], 0.05 / 0.3, rtol=0.02)
    assert (_get(c, "Tyx_wall")["status"] == "pass").all()
    assert (_get(c, "Tyx_wall_bottom")["status"] == "pass").all()
    np.testing.assert_allclose(_get(c, "mu_eff")["value"], 0.3, rtol=0.01)
    np.testing.assert_allclose(_get(c, "Txy_over_Tyx")["value"], 1.0, rtol=0.01)  # bulk


def test_checks_fail_outside_and_unresolved_with_noise():
    c = _checks({"budget": 0.2, "pressure": 1.16}, walls_kw={"pressure": 1.16})
    assert (_get(c, "energy_budget", RUN_METHOD)["status"] == "fail").all()
    assert (_get(c, "P_over_P0")["status"] == "fail").all()
    assert (_get(c, "Tyy_wall")["status"] == "pass").all()  # the wall pressure is 1.16 too
    noisy = _checks({"noise": 0.5})
    st = _get(noisy, "mismatch_k")["status"]
    assert (st == "unresolved").all()
    assert (_get(noisy, "mismatch_k")["resolve_factor"] > 1).all()


def test_run_errors_see_the_correlation_of_snapshots():
    """AR(1) noise with phi = 0.9: the blocking error of a run is ~sqrt(19) times that of
    independent snapshots."""
    indep = _get(_checks({"phi": 0.0}, seeds=(1,)), "P_over_P0", stat="run")["se"].iloc[0]
    corr = _get(_checks({"phi": 0.9}, seeds=(1,)), "P_over_P0", stat="run")["se"].iloc[0]
    assert corr / indep == pytest.approx(np.sqrt(19.0), rel=0.35)


def _seed_checks(ks, seeds=(1, 2, 3)):
    """Checks of seeds whose kinetic mismatch parameters are ``ks`` (little noise)."""
    runs = [synthetic_profiles(10.0, s, windows=(2.0,)) for s in seeds]
    series = pd.concat([synthetic_series(10.0, s, windows=(2.0,), k_mismatch=k, noise=1e-4)
                        for s, k in zip(seeds, ks, strict=True)])  # fmt: skip
    walls = {(10.0, s): synthetic_walls(10.0) for s in seeds}
    return dissipation_checks(series, profile_table(runs), walls)


def test_ensemble_error_is_the_seed_scatter():
    ks = (0.0, 0.05, 0.10)
    c = _seed_checks(ks)
    per_seed = np.array([k / (1 + k) for k in ks])
    m = _get(c, "mismatch_k")
    np.testing.assert_allclose(m["value"], per_seed.mean(), rtol=1e-3)
    np.testing.assert_allclose(m["se"], per_seed.std(ddof=1) / np.sqrt(3), rtol=1e-2)
    r = _get(c, "mismatch_k", stat="run")
    np.testing.assert_allclose(m["se_blocking"], np.sqrt((r["se"] ** 2).sum()) / 3, rtol=1e-9)
    one = _seed_checks(ks[:1], seeds=(1,))
    assert (_get(one, "mismatch_k")["status"] == "unresolved").all()  # no seed scatter


def test_layering_table_rms():
    runs = pd.concat([synthetic_layering(v, s) for v in (10.0, 100.0) for s in (1, 2)])
    lt = layering_table(runs, Regions(bulk_margin=15, wall_zone=10))
    prof = lt[lt.row == "profile"]
    assert (prof["n_seeds"] == 2).all()
    np.testing.assert_allclose(prof["nu_window_std"], 0.0)
    np.testing.assert_allclose(prof["nu_line_se"], 0.01 / np.sqrt(2))
    rms = lt[lt.row == "rms"].set_index(["V_top", "region"])
    assert set(rms.index.get_level_values("region")) == {"bottom", "top", "bulk"}
    for v in (10.0, 100.0):
        assert rms.loc[(v, "bottom"), "rms_line_window"] > rms.loc[(v, "bulk"), "rms_line_window"]
        # slices have half the amplitude of lines in the synthetic case
        ratio = (
            rms.loc[(v, "bottom"), "rms_slice_window"] / rms.loc[(v, "bottom"), "rms_line_window"]
        )
        assert ratio == pytest.approx(0.5)
        assert rms.loc[(v, "bulk"), "rms_line_window"] < 1e-3


def test_scale_dependence_error_from_seed_scatter():
    runs = [synthetic_profiles(10.0, s) for s in (1, 2, 3)]
    for r, bump in zip(runs, (0.0, 0.01, 0.02), strict=True):  # babic excess differs per seed
        babic = r["method"] == "babic"
        r.loc[babic, "eps"] *= 1.0 + bump
    sd = scale_dependence(profile_table(runs), fields=("eps",))
    prof = sd[(sd.stat == "profile") & (sd.method == "babic") & (sd.window == 1.0)]
    k = 100 * (1.01 * (1 + np.array([0.0, 0.01, 0.02])) - 1)
    np.testing.assert_allclose(prof["k_minus_1_pct"], k.mean(), rtol=1e-9)
    np.testing.assert_allclose(prof["k_minus_1_pct_se"], k.std(ddof=1) / np.sqrt(3), rtol=1e-9)


def test_wall_summary_normal_power_of_a_moving_wall():
    """-<P_w dH/dt>: a wall rising at 0.01 d per time unit against P_w = 1.2 takes 0.012
    per time and length from the grains; a fixed wall takes nothing."""
    from granflow.study.dissipation import wall_summary

    t = np.arange(0.0, 10.0, 0.01)
    ts = pd.DataFrame({"t": t, "F_shear_top": -9.0, "P_w": 1.2, "H": 40.0 + 0.01 * t,
                       "ke_trans": 5.0, "ke_rot": 1.0})  # fmt: skip
    out = wall_summary(ts, 30.0, 1.0)
    assert out["normal_power"] == pytest.approx(-0.012)
    assert out["wall_power"] == pytest.approx(0.3)
    assert wall_summary(ts.assign(H=40.0), 30.0, 1.0)["normal_power"] == 0.0


def test_an_energy_ledger_that_does_not_close_fails():
    c = _checks(walls_kw={"ledger_closure": 0.03})
    closure = _get(c, "energy_ledger", RUN_METHOD, stat="run")
    assert (closure["status"] == "fail").all()


def test_wall_summary_reads_the_ledgers_dissipation_rate():
    """Cumulative ledger columns growing at 3, 1 and 0.5 per time unit (plus an opening term
    the snapshots do not see): 4.5 per time over a cell of length 30 is 0.15 per length; a
    timeseries without the ledger has no rate."""
    from granflow.study.dissipation import wall_summary

    t = np.arange(100.0, 110.0, 0.01)
    ts = pd.DataFrame({"t": t, "F_shear_top": -9.0, "P_w": 1.0, "H": 40.0, "ke_trans": 5.0,
                       "ke_rot": 1.0, "diss_normal": 50 + 3.0 * t, "diss_tangential": 1.0 * t,
                       "diss_slip": 7 + 0.5 * t, "diss_open": 2.0 * t})  # fmt: skip
    out = wall_summary(ts, 30.0, 1.0)
    assert out["dissipation_rate"] == pytest.approx(0.15, rel=1e-12)
    assert out["dissipation_rate_se"] == pytest.approx(0.0, abs=1e-9)
    assert "dissipation_rate" not in wall_summary(ts.drop(columns="diss_slip"), 30.0, 1.0)


def test_a_bottom_wall_that_carries_less_shear_fails_its_own_check():
    """The grains' x momentum still changing: the bottom wall takes 10 % less shear force
    than the top one; the bulk T_yx matches the top wall and misses the bottom one by
    1/0.9 - 1 = 11 %."""
    c = _checks(walls_kw={"bottom": 0.9})
    assert (_get(c, "Tyx_wall")["status"] == "pass").all()
    b = _get(c, "Tyx_wall_bottom")
    np.testing.assert_allclose(b["value"], 1 / 0.9 - 1, rtol=0.02)
    assert (b["status"] == "fail").all()


def test_a_seed_mean_is_decided_with_the_student_quantile_of_its_seeds():
    """Three seeds 0.02, 0.03, 0.04 of a check with tolerance 0.05: the scatter gives
    se = 0.0058; with k = 2 the mean 0.03 + 0.012 would pass, with Student's 4.30 for 2
    degrees of freedom 0.03 + 0.025 does not: unresolved. Each run (blocking error 1e-4,
    k = 2) passes."""
    c = _seed_checks((0.02, 0.03, 0.04))
    # mismatch_k = k / (1 + k) in the synthetic series
    m = _get(c, "mismatch_k")
    assert m["k_sigma"].iloc[0] == pytest.approx(4.303)
    assert m["value"].iloc[0] + 2 * m["se"].iloc[0] < 0.10  # k = 2 would pass at tol 0.10 too
    one = _get(c, "mismatch_k", stat="run")
    assert (one["k_sigma"] == 2.0).all()
    # on the 5 % tolerance of energy-like checks: the same numbers through status()
    from granflow.study import stats

    st = stats.status(0.03, 0.0058, 0.0, 0.05, stats.k_sigma(3, True))
    assert st[0] == "unresolved"
    assert stats.status(0.03, 0.0058, 0.0, 0.05, 2.0)[()] == "pass"
    assert np.isnan(stats.k_sigma(1, True)[0])  # one seed: no scatter, no decision


def test_a_seed_mean_pools_the_blocking_errors_where_the_seeds_agree_with_them():
    """Three seeds of the same flow (the same mismatch, independent noise): their scatter is
    what the runs' blocking errors predict, so the pooled blocking error (many blocks, k = 2)
    is the seed mean's error; seeds 10 times further apart than their errors use the
    scatter with Student's quantile."""
    from granflow.study import stats

    same = _get(_seed_checks((0.03, 0.03, 0.03), seeds=(4, 5, 6)), "mismatch_k")
    assert (same["se_source"] == "blocking").all() and (same["k_sigma"] == 2.0).all()
    np.testing.assert_allclose(same["se"], same["se_blocking"])
    apart = _get(_seed_checks((0.0, 0.05, 0.10)), "mismatch_k")
    assert (apart["se_source"] == "scatter").all()
    # the rule itself: (sd^2 / 3) <= chi2_0.95(2)/2 = 2.97 times the pooled variance
    se, src = stats.seed_mean_error([0.029, 0.031], [0.01, 0.01], [3, 3])
    np.testing.assert_allclose(se, [0.01, 0.031 / np.sqrt(3)])
    assert list(src) == ["blocking", "scatter"]
    assert list(stats.seed_mean_error([np.nan], [0.01], [1])[1]) == ["none"]
    # homogeneous seeds: the scatter of 3 normal values is within the bound 95 % of the time
    rng = np.random.default_rng(0)
    vals = rng.standard_normal((4000, 3)) * 0.01
    pooled = np.full(4000, 0.01 / np.sqrt(3))
    src = stats.seed_mean_error(vals.std(axis=1, ddof=1), pooled, np.full(4000, 3))[1]
    assert np.mean(src == "blocking") == pytest.approx(0.95, abs=0.015)
