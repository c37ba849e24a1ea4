"""The paper's Figs. 1-7 (same numbering) and a summary of the checks, as plain functions:
DataFrames in, :class:`matplotlib.figure.Figure` out.

Units: lengths in d, velocities in d sqrt(P0/m), stresses and energy densities in P0 (2D: force
per length), fluxes in P0 d sqrt(P0/m), powers in P0 sqrt(P0/m) / d. Bands are +-1 standard
error (the ``_se`` columns). Figures are made with the Agg backend and written atomically.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402

from granflow._io import atomic_path  # noqa: E402
from granflow.schema import KIND_FLOWING  # noqa: E402
from granflow.study.dissipation import CHECKS  # noqa: E402
from granflow.study.profiles import select  # noqa: E402

Y_LABEL = r"$y$ / $d$"
U_VEL = r"$d\sqrt{P_0/m}$"
U_STRESS = r"$P_0$"
U_FLUX = r"$P_0\,d\sqrt{P_0/m}$"
U_POWER = r"$P_0\sqrt{P_0/m}/d$"
LABELS = {
    "vx": r"$\bar v_x$",
    "nu": r"$\nu$",
    "eps": r"$\varepsilon$",
    "qk_x": r"$q^k_x$",
    "qk_y": r"$q^k_y$",
    "qc_x": r"$q^c_x$",
    "qc_y": r"$q^c_y$",
    "power_c": r"$\mathbf{T}^{c\dagger}:\nabla\bar v$",
    "gamma_gamma": r"$\gamma^\gamma$",
    "power_k": r"$\mathbf{T}^{k\dagger}:\nabla\bar v$",
    "gamma_k": r"$\gamma^k$",
    "div_q": r"$\partial_y(q^k_y+q^c_y)$",
    "minus_div_q": r"$-\partial_y(q^k_y+q^c_y)$",
    "stress_power": r"$(\mathbf{T}^{c\dagger}+\mathbf{T}^{k\dagger}):\nabla\bar v$",
    "conversion": r"$\gamma^k+\gamma^\gamma$",
    "D": r"$D$",
    "D_n": r"$D_n$ (collisions)",
    "D_t": r"$D_t$ (tangential dashpot)",
    "D_slip": r"$D_{slip}$ (sliding)",
    "gamma_minus_D": r"$\gamma^k+\gamma^\gamma-D$",
}
LABELS["Tc_asym"] = r"$T^c_{xy} - T^c_{yx}$"
LABELS["mT_yy"] = r"$-T_{yy}$"
for _part, _sym in (("Tc", "c"), ("Tcs", "c*"), ("Tk", "k"), ("T", ""), ("Tg", r"\gamma")):
    for _ij in ("xx", "xy", "yx", "yy"):
        LABELS[f"{_part}_{_ij}"] = rf"$T^{{{_sym}}}_{{{_ij}}}$" if _sym else rf"$T_{{{_ij}}}$"


def save_figure(fig, paths) -> None:
    """Write ``fig`` to every path (format from the suffix) atomically, then close it."""
    for path in paths:
        fmt = Path(path).suffix.lstrip(".")
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=150, bbox_inches="tight")
    plt.close(fig)


def _band(ax, prof: pd.DataFrame, field: str, label=None, **kw):
    y, v = prof["y"].to_numpy(), prof[field].to_numpy()
    (line,) = ax.plot(y, v, label=LABELS.get(field, field) if label is None else label, **kw)
    se_col = f"{field}_se"
    if se_col in prof.columns:
        se = prof[se_col].to_numpy()
        ax.fill_between(y, v - se, v + se, color=line.get_color(), alpha=0.25, lw=0)
    return line


def _profiles_panel(ax, prof, fields, unit, title):
    for f in fields:
        _band(ax, prof, f)
    ax.set_xlabel(Y_LABEL)
    ax.set_ylabel(f"{title} / {unit}")
    ax.axhline(0.0, color="0.6", lw=0.5)
    ax.legend(fontsize="small")


def _title(fig, v_top, window, method="artoni"):
    fig.suptitle(rf"$V_{{top}}$ = {v_top:g} $d\sqrt{{P_0/m}}$, W = {window:g} d, {method}")


def fig_snapshot(particles: pd.DataFrame, L_x: float, v_top: float):
    """Fig. 1: one snapshot of the cell, flowing disks coloured by v_x, wall disks grey."""
    fig, ax = plt.subplots(figsize=(5, 5 * (particles["y"].max() + 1) / (L_x + 2)))
    flow = particles[particles["kind"] == KIND_FLOWING]
    walls = particles[particles["kind"] != KIND_FLOWING]
    for part, colour in ((walls, "0.5"), (flow, None)):
        d = 2 * part["radius"].to_numpy()
        coll = EllipseCollection(
            d,
            d,
            np.zeros_like(d),
            units="xy",
            offsets=part[["x", "y"]].to_numpy(),
            offset_transform=ax.transData,
        )
        if colour is None:
            coll.set_array(part["vx"].to_numpy())
            coll.set_cmap("viridis")
        else:
            coll.set_facecolor(colour)
        ax.add_collection(coll)
    fig.colorbar(coll, ax=ax, label=rf"$v_x$ / {U_VEL}")
    ax.set_xlim(0, L_x)
    ax.set_ylim(particles["y"].min() - 1, particles["y"].max() + 1)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x$ / $d$")
    ax.set_ylabel(Y_LABEL)
    ax.set_title(rf"$V_{{top}}$ = {v_top:g} $d\sqrt{{P_0/m}}$, t = {particles['t'].iloc[0]:.1f}")
    return fig


def fig_velocity_density(profiles, v_top, window=2.0):
    """Fig. 2: (a) v_x and (b) solid fraction profiles."""
    prof = select(profiles, V_top=v_top, window=window, method="artoni")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    _profiles_panel(axes[0], prof, ["vx"], U_VEL, r"$\bar v_x$")
    _profiles_panel(axes[1], prof, ["nu"], "1", r"$\nu$")
    _title(fig, v_top, window)
    return fig


def fig_energy_scale(profiles, scale, v_top, window=2.0, edge=1.0):
    """Fig. 3: (a) fluctuating energy, (b) k - 1 against artoni W = 1 d (eps), shown at least
    ``edge`` from the walls (at the wall-disk centres eps -> 0 and the ratio is meaningless)."""
    prof = select(profiles, V_top=v_top, window=window, method="artoni")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    _profiles_panel(axes[0], prof, ["eps"], U_STRESS, r"$\varepsilon$")
    sd = scale[(scale["V_top"] == v_top) & (scale["field"] == "eps") & (scale["stat"] == "profile")]
    windows = sorted(sd["window"].unique())
    colours = plt.cm.viridis(np.linspace(0, 0.85, len(windows)))
    ax = axes[1]
    for (method, w), p in sd.groupby(["method", "window"]):
        ls = "-" if method == "babic" else "--"
        col = colours[windows.index(w)]
        p = p.sort_values("y")
        p = p[(p["y"] >= edge) & (p["y"] <= p["y_top"] - edge)]
        ax.plot(p["y"], p["k_minus_1_pct"], ls, color=col, label=f"{method}, W = {w:g} d")
    ax.set_xlabel(Y_LABEL)
    ax.set_ylabel(r"$k-1$ of $\varepsilon$ / %")
    ax.axhline(0.0, color="0.6", lw=0.5)
    ax.legend(fontsize="small")
    _title(fig, v_top, window)
    return fig


def fig_stress(profiles, v_top, window=2.0):
    """Fig. 4: (a) contact, (b) kinetic and (c) total stress T = T^c + T^k (the paper's
    Fig. 4(c)), with T^gamma_xx as its own curve."""
    prof = select(profiles, V_top=v_top, window=window, method="artoni")
    fig, axes = plt.subplots(3, 1, figsize=(6, 10), sharex=True)
    _profiles_panel(axes[0], prof, ["Tc_xx", "Tc_xy", "Tc_yx", "Tc_yy"], U_STRESS, r"$T^c$")
    _profiles_panel(axes[1], prof, ["Tk_xx", "Tk_xy", "Tk_yy"], U_STRESS, r"$T^k$")
    _profiles_panel(axes[2], prof, ["T_xx", "T_xy", "T_yx", "T_yy"], U_STRESS, r"$T^c + T^k$")
    _band(axes[2], prof, "Tg_xx", ls="--", color="k")
    axes[2].legend(fontsize="small")
    _title(fig, v_top, window)
    return fig


def _check_value(checks, name, v_top, **where):
    """(value, se) of a seed-ensemble check row (NaN if absent)."""
    c = checks[(checks["stat"] == "mean") & (checks["check"] == name) & (checks["V_top"] == v_top)]
    for col, val in where.items():
        c = c[np.isclose(c[col], val)] if col == "window" else c[c[col] == val]
    if c.empty:
        return np.nan, np.nan
    return float(c["value"].iloc[0]), float(c["se"].iloc[0])


def _wall_band(ax, value, se, label, colour):
    if np.isfinite(value):
        ax.axhline(value, color=colour, ls="--", lw=1, label=label)
        if np.isfinite(se):
            ax.axhspan(value - se, value + se, color=colour, alpha=0.15, lw=0)


def fig_shear_balance(profiles, checks, v_top, window=2.0):
    """Momentum balance: (a) T_yx and T_xy against the wall shear stress tau_w, (b) -T_yy
    against the wall pressure P_w (wall forces: the whole production timeseries, seed mean),
    (c) T^c_xy - T^c_yx, the torque density taken by the non-rotating wall disks."""
    prof = select(profiles, V_top=v_top, window=window, method="artoni").copy()
    prof["mT_yy"], prof["mT_yy_se"] = -prof["T_yy"], prof["T_yy_se"]
    fig, axes = plt.subplots(3, 1, figsize=(6, 10), sharex=True)
    _profiles_panel(axes[0], prof, ["T_yx", "T_xy"], U_STRESS, "shear stress")
    _wall_band(axes[0], *_check_value(checks, "tau_wall", v_top), r"$\tau_w$ (wall)", "k")
    axes[0].legend(fontsize="small")
    _profiles_panel(axes[1], prof, ["mT_yy"], U_STRESS, "normal stress")
    _wall_band(axes[1], *_check_value(checks, "P_wall", v_top), r"$P_w$ (wall)", "k")
    axes[1].legend(fontsize="small")
    _profiles_panel(axes[2], prof, ["Tc_asym"], U_STRESS, r"$T^c_{xy} - T^c_{yx}$")
    _title(fig, v_top, window)
    return fig


def fig_tc_tcs(profiles, v_top, edge=1.0):
    """The paper's assumption T^c ~ T^c* pointwise: (T^c_ij - T^c*_ij) / |T^c_ij| for every
    window (seed means, bands +-1 standard error of the difference), at least ``edge`` from
    the walls."""
    comps = ("xx", "yx", "yy")
    fig, axes = plt.subplots(len(comps), 1, figsize=(6, 9), sharex=True)
    prof_all = profiles[(profiles["stat"] == "mean") & (profiles["V_top"] == v_top)
                        & (profiles["method"] == "artoni")]  # fmt: skip
    windows = sorted(prof_all["window"].unique())
    colours = plt.cm.viridis(np.linspace(0, 0.85, len(windows)))
    for ax, c in zip(axes, comps, strict=True):
        for w, col in zip(windows, colours, strict=True):
            p = prof_all[np.isclose(prof_all["window"], w)].sort_values("y")
            p = p[(p["y"] >= edge) & (p["y"] <= p["y_top"] - edge)]
            scale = np.abs(p[f"Tc_{c}"]).to_numpy()
            d = p[f"dTcs_{c}"].to_numpy() / scale
            se = p[f"dTcs_{c}_se"].to_numpy() / scale
            ax.plot(p["y"], 100 * d, color=col, label=f"W = {w:g} d")
            ax.fill_between(p["y"], 100 * (d - se), 100 * (d + se), color=col, alpha=0.25, lw=0)
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_ylabel(rf"$(T^c_{{{c}}} - T^{{c*}}_{{{c}}})/|T^c_{{{c}}}|$ / %")
        ax.legend(fontsize="small")
    axes[-1].set_xlabel(Y_LABEL)
    fig.suptitle(rf"$T^c$ vs $T^{{c*}}$, $V_{{top}}$ = {v_top:g} $d\sqrt{{P_0/m}}$")
    return fig


def fig_fluxes(profiles, v_top, window=2.0):
    """Fig. 5: (a) kinetic and (b) contact fluxes of fluctuating energy."""
    prof = select(profiles, V_top=v_top, window=window, method="artoni")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    _profiles_panel(axes[0], prof, ["qk_x", "qk_y"], U_FLUX, r"$q^k$")
    _profiles_panel(axes[1], prof, ["qc_x", "qc_y"], U_FLUX, r"$q^c$")
    _title(fig, v_top, window)
    return fig


def fig_powers(profiles, v_top, window=2.0):
    """Fig. 6: stress powers and dissipation, (a) contact, (b) kinetic (with the flux term)."""
    prof = select(profiles, V_top=v_top, window=window, method="artoni").copy()
    prof["div_q"] = prof["balance_k"] - prof["power_k"] + prof["gamma_k"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    _profiles_panel(axes[0], prof, ["power_c", "gamma_gamma"], U_POWER, "contact")
    _profiles_panel(axes[1], prof, ["power_k", "gamma_k"], U_POWER, "kinetic")
    axes[1].plot(prof["y"], prof["div_q"], ":", color="k", label=LABELS["div_q"])
    axes[1].legend(fontsize="small")
    _title(fig, v_top, window)
    return fig


def fig_layering(layering, v_top, zone=10.0):
    """Fig. 7: solid fraction on lines, on 1 d slices and by the window, near each wall."""
    prof = layering[(layering["row"] == "profile") & (layering["V_top"] == v_top)].sort_values("y")
    y_top = float(prof["y_top"].mean())
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, (lo, hi, name) in zip(
        axes, ((0, zone, "bottom"), (y_top - zone, y_top, "top")), strict=True
    ):
        p = prof[(prof["y"] >= lo) & (prof["y"] <= hi)]
        ax.plot(p["y"], p["nu_line"], lw=0.8, label="lines")
        ax.plot(p["y"], p["nu_slice"], label="slices (1 d, sliding)")
        ax.plot(p["y"], p["nu_window"], lw=2, label="window")
        ax.set_xlabel(Y_LABEL)
        ax.set_title(f"{name} wall")
    axes[0].set_ylabel(r"solid fraction $\nu$")
    axes[0].legend(fontsize="small")
    fig.suptitle(rf"Layering, $V_{{top}}$ = {v_top:g} $d\sqrt{{P_0/m}}$")
    return fig


STATUS_STYLE = {"pass": ("o", "full"), "fail": ("X", "full"), "unresolved": ("^", "none")}


def fig_checks(checks, checks_spec=None):
    """Summary: every check with a tolerance against W (per-run checks at W = 0), seed-ensemble
    rows of the artoni method (babic for the babic identities), +-2 standard errors, the
    tolerance band shaded; marker = status (filled circle pass, cross fail, open triangle
    unresolved)."""
    spec = CHECKS if checks_spec is None else checks_spec
    names = list(spec)
    ncol = 4
    nrow = int(np.ceil(len(names) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.6 * nrow), squeeze=False)
    ens = checks[checks["stat"] == "mean"] if (checks["stat"] == "mean").any() else checks
    v_tops = sorted(ens["V_top"].unique())
    colours = plt.cm.plasma(np.linspace(0, 0.8, len(v_tops)))
    for ax, name in zip(axes.flat, names, strict=False):
        rows = ens[ens["check"] == name]
        if name.startswith("babic"):
            rows = rows[rows["method"] == "babic"]
        else:
            rows = rows[rows["method"].isin(["artoni", "-"])]
        for v_top, col in zip(v_tops, colours, strict=True):
            p = rows[rows["V_top"] == v_top].assign(W=lambda d: d["window"].fillna(0.0))
            p = p.sort_values("W")
            x = p["W"].to_numpy() * (1 + 0.03 * (v_tops.index(v_top) - 1))
            ax.errorbar(x, p["value"], yerr=2 * p["se"].fillna(0.0), color=col, lw=0.8,
                        ls="none", capsize=2)  # fmt: skip
            ax.plot([], [], color=col, label=rf"$V_{{top}}$={v_top:g}")
            for state, (marker, fill) in STATUS_STYLE.items():
                q = p["status"].to_numpy() == state
                ax.plot(x[q], p["value"].to_numpy()[q], marker, color=col, fillstyle=fill,
                        ls="none")  # fmt: skip
        target, tol = spec[name].target, spec[name].tolerance
        ax.axhspan(target - tol, target + tol, color="g", alpha=0.12)
        ax.set_title(f"{name} ({spec[name].kind})", fontsize="small")
        ax.set_xlabel("W / d")
    for ax in axes.flat[len(names) :]:
        ax.axis("off")
    handles = [plt.Line2D([], [], marker=m, fillstyle=f, color="k", ls="none", label=s)
               for s, (m, f) in STATUS_STYLE.items()]  # fmt: skip
    axes.flat[0].legend(fontsize="x-small")
    axes.flat[1].legend(handles=handles, fontsize="x-small")
    fig.suptitle("Checks (seed-ensemble means, +-2 standard errors from the seed scatter; "
                 "green: tolerance)")  # fmt: skip
    fig.tight_layout()
    return fig


#: figure name -> (function, what it needs); the workflow's figure rule dispatches on this
def fig_cascade(profiles, v_top, window=2.0):
    """Fig. 10: the energy cascade. (a) the power the mean flow loses to the grains' stresses
    (T^c:grad v, T^k:grad v, their sum); (b) the fluctuating energy carried away,
    -d(q^k_y + q^c_y)/dy, and the paper's conversion rate gamma^k + gamma^gamma; (c) where the
    DEM finally dissipates it: collisions D_n, the tangential dashpot D_t, sliding D_slip and
    their sum D, with the conversion rate left over, gamma^k + gamma^gamma - D (runs without the
    contacts' energy terms: panel (c) says so)."""
    prof = select(profiles, V_top=v_top, window=window, method="artoni").copy()
    prof["stress_power"] = prof["power_c"] + prof["power_k"]
    prof["minus_div_q"] = prof["gamma_k"] - prof["balance_k"] - prof["power_k"]
    prof["conversion"] = prof["gamma_k"] + prof["gamma_gamma"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    _profiles_panel(axes[0], prof, ["power_c", "power_k", "stress_power"], U_POWER,
                    "mean flow loses")  # fmt: skip
    _profiles_panel(axes[1], prof, ["minus_div_q", "conversion"], U_POWER, "transport, conversion")
    if "D" in prof.columns and prof["D"].notna().any():
        _profiles_panel(axes[2], prof, ["D_n", "D_t", "D_slip", "D", "gamma_minus_D"], U_POWER,
                        "dissipated")  # fmt: skip
    else:
        axes[2].text(0.5, 0.5, "no contact energy terms in these runs\n(imported or older run)",
                     ha="center", va="center", transform=axes[2].transAxes)  # fmt: skip
        axes[2].set_xlabel(Y_LABEL)
    _title(fig, v_top, window)
    return fig


PROFILE_FIGURES = {
    "fig2_velocity_density": fig_velocity_density,
    "fig4_stress": fig_stress,
    "fig5_fluxes": fig_fluxes,
    "fig6_powers": fig_powers,
    "fig10_cascade": fig_cascade,
}


def _rheology_axes(ax, table, fits, field, label, linear_law, jop=False):
    """One rheology panel: local points (grey), per-run points (one marker per seed) and seed
    means (black) against I, the fits of the per-run points and da Cruz et al.'s law."""
    from granflow.study.rheology import DA_CRUZ, fit_value

    local = table[table["stat"] == "local"]
    ax.errorbar(local["I"], local[field], yerr=local[f"{field}_se"], fmt=".", ms=2,
                color="0.7", elinewidth=0.5, label="local points (bulk)", zorder=1)  # fmt: skip
    runs = table[table["stat"] == "run"]
    for k, (seed, grp) in enumerate(runs.groupby("seed")):
        ax.errorbar(grp["I"], grp[field], xerr=grp["I_se"], yerr=grp[f"{field}_se"],
                    fmt="os^vD"[k % 5], ms=4, mfc="none", capsize=2, label=f"run, seed {seed}",
                    zorder=3)  # fmt: skip
    means = table[table["stat"] == "mean"]
    ax.plot(means["I"], means[field], "k_", ms=14, mew=2, label="seed mean", zorder=4)
    imin = max(float(table.loc[table["I"] > 0, "I"].min()) / 2, 1e-4)
    imax = float(table["I"].max()) * 2
    grid = np.geomspace(imin, imax, 200)
    law, c0, c1 = linear_law
    sel = (fits["law"] == law) & (fits["data"] == "run")
    fit_min, fit_max = float(fits.loc[sel, "I_min"].min()), float(fits.loc[sel, "I_max"].max())
    a0, a1 = fit_value(fits, law, "run", c0), fit_value(fits, law, "run", c1)
    sign = -1.0 if law == "nu_linear" else 1.0
    if np.isfinite(a0):
        g = np.geomspace(fit_min, fit_max, 50)
        ax.plot(g, a0 + sign * a1 * g, "C3-", lw=1.5,
                label=f"linear fit of the runs, I = {fit_min:.2g} to {fit_max:.2g}")  # fmt: skip
    lo, hi = DA_CRUZ["I_range"]
    g = np.geomspace(lo, hi, 50)
    ax.plot(g, DA_CRUZ[c0] + sign * DA_CRUZ[c1] * g, "k--", lw=1.5,
            label="da Cruz et al. 2005 (contact friction 0.4)")  # fmt: skip
    if jop:
        ms, m2, i0 = (fit_value(fits, "mu_jop", "run", p) for p in ("mu_s", "mu_2", "I_0"))
        if np.isfinite(ms):
            text = rf"Jop fit: $\mu_s$ {ms:.3f}, $\mu_2$ {m2:.3f}, $I_0$ {i0:.3f}"
            ax.plot(grid, ms + (m2 - ms) / (1 + i0 / grid), "C0-", lw=1, label=text)
    ax.set_xscale("log")
    ax.set_xlabel(r"$I = \dot\gamma d / \sqrt{P/\rho_s}$")
    ax.set_ylabel(label)
    ax.legend(fontsize=7)


def fig_rheology_mu(table: pd.DataFrame, fits: pd.DataFrame):
    """mu(I): bulk effective friction T_yx / (-T_yy) against the inertial number."""
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    _rheology_axes(ax, table, fits, "mu", r"$\mu = T_{yx}/(-T_{yy})$",
                   ("mu_linear", "mu_min", "b"), jop=True)  # fmt: skip
    ax.set_title(r"effective friction $\mu(I)$ (errors $\pm 1\sigma$)")
    return fig


def fig_rheology_nu(table: pd.DataFrame, fits: pd.DataFrame):
    """nu(I): bulk solid fraction against the inertial number."""
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    _rheology_axes(ax, table, fits, "nu", r"$\nu$", ("nu_linear", "nu_max", "a"))
    ax.set_title(r"solid fraction $\nu(I)$ (errors $\pm 1\sigma$)")
    return fig


def fig_rheology_dissipation(table: pd.DataFrame):
    """The bulk's shares of the DEM's dissipation against I: sliding (the frictional channel)
    and collisions (the normal dashpot), per run and seed mean (runs without the contacts'
    energy terms: the figure says so)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    if "slip_share" not in table.columns or table["slip_share"].isna().all():
        ax.text(0.5, 0.5, "no contact energy terms in these runs", ha="center", va="center",
                transform=ax.transAxes)  # fmt: skip
        return fig
    runs = table[table["stat"] == "run"]
    means = table[table["stat"] == "mean"].sort_values("I")
    for field, colour, name in (("slip_share", "C3", "sliding"),
                                ("collision_share", "C0", "collisions")):  # fmt: skip
        ax.errorbar(runs["I"], runs[field], xerr=runs["I_se"], yerr=runs[f"{field}_se"],
                    fmt="o", ms=4, mfc="none", color=colour, capsize=2,
                    label=f"{name}, runs")  # fmt: skip
        ax.plot(means["I"], means[field], "-", color=colour, lw=1, label=f"{name}, seed mean")
    ax.set_xscale("log")
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel(r"$I = \dot\gamma d / \sqrt{P/\rho_s}$")
    ax.set_ylabel(r"share of the dissipation $D$ (bulk)")
    ax.set_title(r"where the energy goes: $D_{slip}/D$, $D_n/D$ (errors $\pm 1\sigma$)")
    ax.legend(fontsize=7)
    return fig
