"""Every study figure renders from synthetic tables, is written as PNG and PDF, and plots the
tables' own numbers: each curve is read back from the figure and compared with the column it
names."""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granflow.study import figures
from granflow.study.dissipation import dissipation_checks
from granflow.study.layering import layering_table
from granflow.study.profiles import profile_table, select
from granflow.study.scale_dependence import scale_dependence

sys.path.insert(0, str(Path(__file__).parent))

from study_synthetic import (
    synthetic_layering,
    synthetic_profiles,
    synthetic_series,
    synthetic_walls,
)  # noqa: E402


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


FIELD_OF_LABEL = {label: field for field, label in figures.LABELS.items()}


def _curves(ax, labelled=True) -> dict:
    """{label: (x, y)} of the axes' non-empty lines (only those with a legend label, unless
    ``labelled`` is false: then also markers and reference lines, under matplotlib's names)."""
    lines = [line for line in ax.get_lines() if len(line.get_xdata())]
    if labelled:
        lines = [line for line in lines if not line.get_label().startswith("_")]
    return {line.get_label(): (np.asarray(line.get_xdata(), dtype=float),
                               np.asarray(line.get_ydata(), dtype=float))
            for line in lines}  # fmt: skip


def _profile_curves(fig, prof) -> list[str]:
    """Every curve labelled with a field of ``prof`` plots that column against y; returns the
    fields found."""
    found = []
    for ax in fig.axes:
        for label, (x, y) in _curves(ax).items():
            field = FIELD_OF_LABEL.get(label)
            if field in prof.columns:
                np.testing.assert_allclose(x, prof["y"].to_numpy(), err_msg=field)
                np.testing.assert_allclose(y, prof[field].to_numpy(), err_msg=field)
                found.append(field)
    return found


def _mean_profile(prof, v_top, window):
    return select(prof, V_top=v_top, window=window, method="artoni")


def test_profile_figures_plot_the_profile_table(tables, tmp_path):
    prof = tables[0]
    p = _mean_profile(prof, 10.0, 2.0)
    expected = {
        "fig2_velocity_density": ["vx", "nu"],
        "fig4_stress": [f"Tc_{ij}" for ij in ("xx", "xy", "yx", "yy")]
        + ["Tk_xx", "Tk_xy", "Tk_yy", "Tg_xx"]
        + [f"T_{ij}" for ij in ("xx", "xy", "yx", "yy")],
        "fig5_fluxes": ["qk_x", "qk_y", "qc_x", "qc_y"],
        "fig6_powers": ["power_c", "gamma_gamma", "power_k", "gamma_k"],
        "fig10_cascade": ["power_c", "power_k", "D_n", "D_t", "D_slip", "D", "gamma_minus_D"],
    }
    assert set(expected) == set(figures.PROFILE_FIGURES)
    for name, func in figures.PROFILE_FIGURES.items():
        fig = func(prof, 10.0, window=2.0)
        assert sorted(_profile_curves(fig, p)) == sorted(expected[name]), name
        _written(fig, tmp_path, name)
    # fig. 6(b)'s dotted curve: the flux divergence, balance_k - power_k + gamma_k
    fig = figures.fig_powers(prof, 10.0, window=2.0)
    _, div_q = _curves(fig.axes[1])[figures.LABELS["div_q"]]
    np.testing.assert_allclose(div_q, p["balance_k"] - p["power_k"] + p["gamma_k"])
    # fig. 10's derived curves: the total stress power, the flux term, the conversion rate
    curves = {}
    for ax in figures.fig_cascade(prof, 10.0, window=2.0).axes:
        curves.update(_curves(ax))
    for label, expected_curve in (
        ("stress_power", p["power_c"] + p["power_k"]),
        ("minus_div_q", p["gamma_k"] - p["balance_k"] - p["power_k"]),
        ("conversion", p["gamma_k"] + p["gamma_gamma"]),
    ):
        np.testing.assert_allclose(curves[figures.LABELS[label]][1], expected_curve)
    assert (p["D"] > 0).any()


def test_the_cascade_figure_of_runs_without_energy_terms_says_so(tables):
    prof = tables[0].drop(columns=[c for c in tables[0].columns if c.startswith(("D", "E_el"))
                                   or c.startswith("gamma_minus_D")])  # fmt: skip
    fig = figures.fig_cascade(prof, 10.0, window=2.0)
    assert not _curves(fig.axes[2])
    assert "no contact energy terms" in fig.axes[2].texts[0].get_text()


def test_energy_scale_figure(tables, tmp_path):
    """Fig. 3: eps of the profile table; k - 1 of the scale table per method and window,
    ``edge`` away from the walls."""
    prof, scale = tables[0], tables[1]
    fig = figures.fig_energy_scale(prof, scale, 100.0)
    assert _profile_curves(fig, _mean_profile(prof, 100.0, 2.0)) == ["eps"]
    sd = scale[(scale.V_top == 100.0) & (scale.field == "eps") & (scale.stat == "profile")]
    curves = _curves(fig.axes[1])
    assert len(curves) == sd.groupby(["method", "window"]).ngroups > 1
    for (method, w), q in sd.groupby(["method", "window"]):
        q = q.sort_values("y")
        q = q[(q.y >= 1.0) & (q.y <= q.y_top - 1.0)]
        x, y = curves[f"{method}, W = {w:g} d"]
        np.testing.assert_allclose(x, q["y"])
        np.testing.assert_allclose(y, q["k_minus_1_pct"])
    _written(fig, tmp_path, "fig3")


def test_layering_figure(tables, tmp_path):
    lay = tables[2]
    fig = figures.fig_layering(lay, 100.0, zone=10.0)
    prof = lay[(lay.row == "profile") & (lay.V_top == 100.0)].sort_values("y")
    y_top = prof["y_top"].mean()
    for ax, (lo, hi) in zip(fig.axes, ((0.0, 10.0), (y_top - 10.0, y_top)), strict=True):
        p = prof[(prof.y >= lo) & (prof.y <= hi)]
        curves = _curves(ax)
        for label, col in (("lines", "nu_line"), ("slices (1 d, sliding)", "nu_slice"),
                           ("window", "nu_window")):  # fmt: skip
            np.testing.assert_allclose(curves[label][0], p["y"])
            np.testing.assert_allclose(curves[label][1], p[col])
    _written(fig, tmp_path, "fig7")


def test_shear_balance_figure(tables, tmp_path):
    """Stresses of the profile table, the wall lines at the checks' tau_wall and P_wall."""
    prof, checks = tables[0], tables[3]
    fig = figures.fig_shear_balance(prof, checks, 100.0)
    p = _mean_profile(prof, 100.0, 2.0)
    assert sorted(_profile_curves(fig, p)) == ["T_xy", "T_yx", "Tc_asym"]
    _, minus_tyy = _curves(fig.axes[1])[figures.LABELS["mT_yy"]]
    np.testing.assert_allclose(minus_tyy, -p["T_yy"])
    for ax, name, label in ((fig.axes[0], "tau_wall", r"$\tau_w$ (wall)"),
                            (fig.axes[1], "P_wall", r"$P_w$ (wall)")):  # fmt: skip
        row = checks[(checks.stat == "mean") & (checks.check == name) & (checks.V_top == 100.0)]
        np.testing.assert_allclose(_curves(ax)[label][1], row["value"].iloc[0])
    _written(fig, tmp_path, "fig8")


def test_tc_tcs_figure(tables, tmp_path):
    """(T^c - T^c*) / |T^c| in per cent, one curve per window."""
    prof = tables[0]
    fig = figures.fig_tc_tcs(prof, 100.0)
    mean = prof[(prof.stat == "mean") & (prof.V_top == 100.0) & (prof.method == "artoni")]
    for ax, c in zip(fig.axes, ("xx", "yx", "yy"), strict=True):
        curves = _curves(ax)
        assert len(curves) == mean["window"].nunique()
        for w, p in mean.groupby("window"):
            p = p.sort_values("y")
            p = p[(p.y >= 1.0) & (p.y <= p.y_top - 1.0)]
            x, y = curves[f"W = {w:g} d"]
            np.testing.assert_allclose(x, p["y"])
            np.testing.assert_allclose(y, 100 * p[f"dTcs_{c}"] / np.abs(p[f"Tc_{c}"]))
    _written(fig, tmp_path, "fig9")


def test_checks_figure_plots_every_check_value(tables, tmp_path):
    """Each panel's error bars sit at the seed-mean values of its check (artoni and per-run
    rows; babic for the babic identities), +-2 se, and its status markers at the rows of that
    status."""
    checks = tables[3]
    fig = figures.fig_checks(checks)
    ens = checks[checks.stat == "mean"]
    plotted = 0
    for ax, name in zip(fig.axes, figures.CHECKS, strict=False):
        rows = ens[ens.check == name]
        rows = rows[rows.method == "babic"] if name.startswith("babic") else \
            rows[rows.method.isin(["artoni", "-"])]  # fmt: skip
        bars = [c.lines[0] for c in ax.containers]
        values = np.concatenate([np.asarray(b.get_ydata(), dtype=float) for b in bars])
        np.testing.assert_allclose(np.sort(values), np.sort(rows["value"]), err_msg=name)
        for state, (marker, _) in figures.STATUS_STYLE.items():
            ys = [np.asarray(line.get_ydata(), dtype=float) for line in ax.get_lines()
                  if line.get_marker() == marker and line not in bars]  # fmt: skip
            got = np.sort(np.concatenate(ys)) if ys else np.array([])
            want = np.sort(rows.loc[rows["status"] == state, "value"])
            np.testing.assert_allclose(got, want, err_msg=f"{name} {state}")
        plotted += len(values)
    assert plotted > 0
    _written(fig, tmp_path, "checks")


def test_snapshot_figure(tmp_path):
    """One disk per particle at its position with its diameter; flowing disks coloured by v_x,
    wall disks grey."""
    parts = _particles()
    fig = figures.fig_snapshot(parts, 20.0, 10.0)
    walls, flow = fig.axes[0].collections
    is_flow = parts["kind"].to_numpy() == 0
    np.testing.assert_allclose(flow.get_offsets(), parts.loc[is_flow, ["x", "y"]])
    np.testing.assert_allclose(walls.get_offsets(), parts.loc[~is_flow, ["x", "y"]])
    np.testing.assert_allclose(flow.get_array(), parts.loc[is_flow, "vx"])
    np.testing.assert_allclose(flow._widths, parts.loc[is_flow, "radius"].to_numpy())
    _written(fig, tmp_path, "fig1")


def test_axes_carry_units(tables):
    prof = tables[0]
    fig = figures.fig_stress(prof, 10.0)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert all("P_0" in lab for lab in labels)
    assert all(ax.get_xlabel() == figures.Y_LABEL for ax in fig.axes[-1:])
