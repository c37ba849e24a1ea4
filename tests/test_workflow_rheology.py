"""The rheology workflow end to end on workflow/config/rheology_quick.yaml (3 V_top x 2 seeds on
a small cell): the table's columns, its three kinds of rows, the filtered production wall's
pressure, the fits' signs (mu grows and nu falls with I) and the two figures."""

import numpy as np
import pandas as pd
import pytest

from tests.test_workflow import ROOT, run_end_to_end

QUICK = ROOT / "workflow" / "config" / "rheology_quick.yaml"


@pytest.fixture(scope="module")
def rheology(tmp_path_factory):
    _, res, cfg, _ = run_end_to_end(QUICK, tmp_path_factory.mktemp("rheology"))
    return (pd.read_parquet(res / "tables/rheology.parquet"),
            pd.read_parquet(res / "tables/rheology_fits.parquet"), cfg, res)  # fmt: skip


def test_table_columns_and_rows(rheology):
    table, _, cfg, _ = rheology
    values = ["I", "mu", "nu", "P_over_P0", "gdot", "T_g", "theta"]
    for c in ["V_top", "seed", "stat", "y"] + values + [f"{v}_se" for v in values]:
        assert c in table.columns, c
    runs = table[table.stat == "run"]
    assert len(runs) == len(cfg["V_top"]) * len(cfg["seeds"])
    assert np.isfinite(runs[values + [f"{v}_se" for v in values]].to_numpy()).all()
    assert (runs[[f"{v}_se" for v in values]] > 0).all().all()
    means = table[table.stat == "mean"]
    assert sorted(means.V_top) == sorted(float(v) for v in cfg["V_top"])
    assert (means.seed == -1).all() and (means.n_seeds == len(cfg["seeds"])).all()
    local = table[table.stat == "local"]
    assert len(local) > 0 and np.isfinite(local.y).all()
    margin = cfg["analysis"]["bulk_margin"]
    assert ((local.y > margin) & (local.y < local.y_top - margin)).all()


def test_filtered_wall_delivers_P0(rheology):
    table = rheology[0]
    runs = table[table.stat == "run"]
    assert (abs(runs.P_wall - 1.0) < 0.1).all(), runs[["V_top", "seed", "P_wall"]]


def test_mu_grows_and_nu_falls_with_I(rheology):
    table, fits, _, _ = rheology
    means = table[table.stat == "mean"].sort_values("V_top")
    assert np.all(np.diff(means.I) > 0)
    assert np.all(np.diff(means.mu) > 0) and np.all(np.diff(means.nu) < 0)
    run_fits = fits[fits.data == "run"].set_index(["law", "parameter"])["value"]
    assert run_fits["mu_linear", "b"] > 0 and run_fits["nu_linear", "a"] > 0
    assert run_fits["mu_jop", "mu_2"] > run_fits["mu_jop", "mu_s"] > 0


def test_dissipation_shares_per_run_and_their_figure(rheology):
    table, _, _, res = rheology
    runs = table[table.stat == "run"]
    for name in ("slip_share", "collision_share"):
        assert ((runs[name] > 0) & (runs[name] < 1)).all(), name
        assert (runs[f"{name}_se"] > 0).all(), name
    # gamma_t = 0: sliding and collisions are the whole dissipation (a ratio of the same means)
    np.testing.assert_allclose(runs.slip_share + runs.collision_share, 1.0, rtol=0, atol=1e-12)
    from granflow.study.figures import fig_rheology_dissipation

    fig = fig_rheology_dissipation(table)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    means = table[table.stat == "mean"].sort_values("I")
    np.testing.assert_allclose(lines["sliding, seed mean"].get_ydata(), means.slip_share)
    np.testing.assert_allclose(lines["collisions, seed mean"].get_xdata(), means.I)


def test_figures_exist(rheology):
    res = rheology[3]
    for name in ("rheology_mu_I", "rheology_nu_I", "rheology_dissipation_I"):
        for ext in ("png", "pdf"):
            assert (res / f"figures/{name}.{ext}").stat().st_size > 1000
