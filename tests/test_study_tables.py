"""Study tables on synthetic profiles with known answers (granflow.study.synthetic)."""

import numpy as np
import pandas as pd
import pytest

from granflow.study.dissipation import TOLERANCES, dissipation_checks, evaluate
from granflow.study.layering import layering_table
from granflow.study.profiles import profile_table
from granflow.study.regions import FIELDS, Regions
from granflow.study.scale_dependence import scale_dependence
from granflow.study.synthetic import synthetic_layering, synthetic_profiles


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


def test_dissipation_checks_recover_synthetic_values(table):
    checks = dissipation_checks(table)
    assert set(checks["stat"]) == {"run", "mean"}
    assert len(checks[checks.stat == "run"]) == 2 * 3 * 3 * 2
    np.testing.assert_allclose(checks["mismatch_c"], 0.01 / 1.01)
    np.testing.assert_allclose(checks["mismatch_k"], 0.02 / 1.02)
    np.testing.assert_allclose(checks["Dy_ratio"], 1.0)
    np.testing.assert_allclose(checks["Tc_Tcs_rel"], 1e-3, rtol=1e-6)
    np.testing.assert_allclose(checks["P_over_P0"], 1.0)
    np.testing.assert_allclose(checks["mu_eff"], 0.3)
    np.testing.assert_allclose(checks["Tyy_spread"], 0.0, atol=1e-12)
    np.testing.assert_allclose(checks["balance_k_rel_bottom"], 0.0)
    gd = checks["V_top"] / 40.0
    np.testing.assert_allclose(checks["gamma_dot"], gd)
    np.testing.assert_allclose(checks["I"], gd / np.sqrt(np.pi / 4))
    np.testing.assert_allclose(checks["H"], 40.0)
    ev = evaluate(checks)
    assert set(ev["check"]) == set(TOLERANCES) and ev["passed"].all()


def test_dissipation_checks_flag_a_mismatch():
    t = profile_table([synthetic_profiles(10.0, 1, c_mismatch=0.5)])
    ev = evaluate(dissipation_checks(t))
    bad = ev[~ev["passed"]]
    assert set(bad["check"]) == {"mismatch_c"}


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
