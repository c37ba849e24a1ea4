"""Every study figure renders from synthetic tables and is written as PNG and PDF."""

import numpy as np
import pandas as pd
import pytest

from granflow.study import figures
from granflow.study.dissipation import dissipation_checks
from granflow.study.layering import layering_table
from granflow.study.profiles import profile_table
from granflow.study.scale_dependence import scale_dependence
from granflow.study.synthetic import (
    synthetic_layering,
    synthetic_profiles,
    synthetic_series,
    synthetic_walls,
)


@pytest.fixture(scope="module")
def tables():
    runs = [synthetic_profiles(v, s, noise=0.02) for v in (10.0, 100.0) for s in (1, 2)]
    prof = profile_table(runs)
    lay = layering_table(
        pd.concat([synthetic_layering(v, s) for v in (10.0, 100.0) for s in (1, 2)])
    )
    series = pd.concat([synthetic_series(v, s, n_snapshots=64, asym=0.05)
                        for v in (10.0, 100.0) for s in (1, 2)])  # fmt: skip
    walls = {(v, s): synthetic_walls(v) for v in (10.0, 100.0) for s in (1, 2)}
    return prof, scale_dependence(prof), lay, dissipation_checks(series, prof, walls)


def _particles(n=200, L_x=20.0):
    rng = np.random.default_rng(0)
    kind = np.r_[np.zeros(n), np.ones(17), 2 * np.ones(17)].astype("int8")
    x = np.r_[rng.uniform(0, L_x, n), np.arange(17) * 1.2, np.arange(17) * 1.2]
    y = np.r_[rng.uniform(1, 15, n), np.zeros(17), np.full(17, 16.0)]
    return pd.DataFrame({"t": 5.0, "kind": kind, "x": x, "y": y, "vx": y, "radius": 0.5})


def _written(fig, tmp_path, name):
    paths = [tmp_path / f"{name}.png", tmp_path / f"{name}.pdf"]
    figures.save_figure(fig, paths)
    for p in paths:
        assert p.stat().st_size > 1000
    assert not list(tmp_path.glob(".*.tmp"))


def test_profile_figures(tables, tmp_path):
    prof, scale, lay, checks = tables
    for name, func in figures.PROFILE_FIGURES.items():
        _written(func(prof, 10.0, window=2.0), tmp_path, name)
    _written(figures.fig_energy_scale(prof, scale, 100.0), tmp_path, "fig3")
    _written(figures.fig_layering(lay, 100.0, zone=10.0), tmp_path, "fig7")
    _written(figures.fig_checks(checks), tmp_path, "checks")
    _written(figures.fig_shear_balance(prof, checks, 100.0), tmp_path, "fig8")
    _written(figures.fig_tc_tcs(prof, 100.0), tmp_path, "fig9")


def test_stress_total_is_tc_plus_tk_with_tgamma_apart(tables):
    """Fig. 4(c): T = T^c + T^k (paper), T^gamma_xx its own curve."""
    prof = tables[0]
    fig = figures.fig_stress(prof, 10.0)
    labels = [line.get_label() for line in fig.axes[2].get_lines()]
    assert figures.LABELS["Tg_xx"] in labels and figures.LABELS["T_yx"] in labels
    p = prof[(prof.stat == "mean") & (prof.V_top == 10.0) & (prof.method == "artoni")]
    np.testing.assert_allclose(p["T_xx"], p["Tc_xx"] + p["Tk_xx"])


def test_checks_figure_shows_three_states(tables):
    checks = tables[3].copy()
    rows = checks.index[(checks.stat == "mean") & (checks.check == "mismatch_k")]
    checks.loc[rows[:1], "status"] = "fail"
    checks.loc[rows[1:2], "status"] = "unresolved"
    fig = figures.fig_checks(checks)
    ax = fig.axes[list(figures.CHECKS).index("mismatch_k")]
    markers = {line.get_marker() for line in ax.get_lines() if len(line.get_xdata())}
    assert {"o", "X", "^"} <= markers


def test_snapshot_figure(tmp_path):
    _written(figures.fig_snapshot(_particles(), 20.0, 10.0), tmp_path, "fig1")


def test_axes_carry_units(tables):
    prof = tables[0]
    fig = figures.fig_stress(prof, 10.0)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert all("P_0" in lab for lab in labels)
    assert all(ax.get_xlabel() == figures.Y_LABEL for ax in fig.axes[-1:])
