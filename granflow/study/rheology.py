r"""The local rheology of the plane-shear cell, :math:`\mu(I)` and :math:`\nu(I)`, and its fits.

Definitions (units: mean diameter :math:`d = 1`, mass of a disk of diameter :math:`d` is 1,
:math:`P_0 = 1`; :math:`\rho_s = 4/\pi` the mass per area of a disk,
:data:`granflow.study.regions.RHO_SOLID`), every stress the total :math:`T = T^c + T^k` of
``granflow average`` (tension positive), :math:`s = \mathrm{sign}(V_{top})`:

* pressure :math:`P = -T_{yy}`, effective friction :math:`\mu = s\,T_{yx}/(-T_{yy})`,
  shear rate :math:`\dot\gamma = s\,\partial_y\bar v_x`, solid fraction :math:`\nu`;
* inertial number :math:`I = \dot\gamma\, d / \sqrt{P/\rho_s}` (GDR MiDi 2004; Jop et al.
  2006). da Cruz et al. (2005, their Eq. (10)) use :math:`I_{dC} = \dot\gamma\sqrt{m/P}`
  with :math:`m = \rho_s \pi d^2/4` the mass of a grain: :math:`I_{dC} = \sqrt{\pi/4}\, I`
  (:data:`DA_CRUZ` converts their laws to this module's :math:`I`);
* granular temperature :math:`T_g = \varepsilon/\rho = \tfrac12\langle|\tilde{\vec v}|^2\rangle`
  (2D, per unit mass; ``eps`` is :math:`\rho\varepsilon_T` of the paper's Eq. (15)) and
  :math:`\theta = \rho_s T_g / P`;
* shares of the DEM's own dissipation in the bulk (runs with the contacts' energy terms):
  ``slip_share`` :math:`\langle D_{slip}\rangle / \langle D\rangle` (Coulomb sliding, the
  frictional channel) and ``collision_share`` :math:`\langle D_n\rangle / \langle D\rangle`
  (the normal dashpot), :mod:`granflow.cg.fields`.

**Per run** (``stat = run``): the bulk region means (farther than ``bulk_margin`` from both
walls) of the per-snapshot series of :func:`granflow.study.series.region_series`, each quantity
a function of those means, its error the blocking error of its linearised per-snapshot
series (:func:`granflow.study.stats.combine`); the wall pressure ``P_wall`` and friction
``mu_wall`` from the production timeseries (blocking); ``H_drift``, the relative change of
the wall height over the production from a line through 16 block means (the simulator's
``drift_test``, error corrected for correlated blocks; a compaction or
dilation still going on), and ``strain``, :math:`V_{top} T / \bar H`.

**Seed mean** (``stat = mean``, ``seed = -1``): the mean over the seeds of each quantity, its
error the seed scatter :math:`s/\sqrt n` (independent runs; with 2 seeds that error has one
degree of freedom: uncertain by ~70 %). **Local points** (``stat = local``): per run, the
profile at every ``local_spacing`` d of the bulk (about one window apart), the same
definitions pointwise; errors propagated linearly from the profile's point errors, the
covariance of :math:`T_{yx}` and :math:`T_{yy}` neglected (it is positive, so the error of
:math:`\mu` is over-estimated).

**Fits** (:func:`rheology_fits`): :math:`\mu = \mu_{min} + bI` and :math:`\nu = \nu_{max} - aI`
on :math:`I \le` ``linear_I_max`` (da Cruz's Eqs. (13), (14)), and Jop et al.'s
:math:`\mu = \mu_s + (\mu_2 - \mu_s)/(1 + I_0/I)` over the whole range, by weighted least
squares with the errors of both coordinates (effective variance
:math:`\sigma_y^2 + (f'\sigma_I)^2`), on the per-run points and on the local points. Parameter
errors from the inverse of the weighted normal matrix, multiplied by :math:`\sqrt{\chi^2/\nu}`
when that exceeds 1 (scatter between runs beyond their own errors).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from granflow._stats import drift_test
from granflow.study import stats
from granflow.study.regions import RHO_SOLID, Regions, require_columns

#: da Cruz et al., PRE 72, 021309 (2005), Sec. IV, contact friction 0.4: nu = nu_max - a I_dC
#: (Eq. (13)), mu* = mu_min + b I_dC (Eq. (14)), "approximately linear" for
#: 1e-2 <= I_dC <= 0.2; I_dC = gdot sqrt(m/P) = sqrt(pi/4) I. ``a``, ``b`` here are per unit of
#: this module's I (theirs times sqrt(pi/4)); ``I_range`` in this module's I.
DA_CRUZ = {
    "mu_min": 0.22,
    "b": 1.0 * np.sqrt(np.pi / 4),
    "nu_max": 0.81,
    "a": 0.3 * np.sqrt(np.pi / 4),
    "I_range": (1e-2 / np.sqrt(np.pi / 4), 0.2 / np.sqrt(np.pi / 4)),
}

#: the quantities of every row (each with ``<name>_se``)
QUANTITIES = ["I", "mu", "nu", "P_over_P0", "gdot", "T_g", "theta"]
#: the bulk's shares of the DEM's dissipation (runs with the contacts' energy terms): sliding,
#: D_slip / D, and collisions, D_n / D (:mod:`granflow.cg.fields`)
ENERGY_QUANTITIES = ["slip_share", "collision_share"]
#: per-run wall and protocol quantities (with ``_se`` where they have one)
WALL_QUANTITIES = ["P_wall", "mu_wall", "H_drift"]
TABLE_KEYS = ["V_top", "seed", "stat", "y"]


def _bulk_functions(sign: float, p0: float) -> dict:
    """Each quantity as a function of the bulk means (dict of scalars, real or complex)."""

    def pressure(m):
        return -m["T_yy"]

    return {
        "I": lambda m: sign * m["dvx_dy"] / np.sqrt(pressure(m) / RHO_SOLID),
        "mu": lambda m: sign * m["T_yx"] / pressure(m),
        "nu": lambda m: m["nu"],
        "P_over_P0": lambda m: pressure(m) / p0,
        "gdot": lambda m: sign * m["dvx_dy"],
        "T_g": lambda m: m["eps"] / m["rho"],
        "theta": lambda m: RHO_SOLID * m["eps"] / (m["rho"] * pressure(m)),
    }


SERIES_COLUMNS = ["T_yx", "T_yy", "dvx_dy", "nu", "eps", "rho"]


def _relative_drift(t: np.ndarray, h: np.ndarray, nblocks: int = 16) -> tuple[float, float]:
    """Relative change of ``h`` over the span of ``t`` from a least-squares line through
    ``nblocks`` block means (:func:`granflow._stats.drift_test`, the simulator's own test: its
    error from the scatter about the line, corrected for the blocks' lag-1 correlation)."""
    n = len(h) // nblocks
    if n < 1 or nblocks < 3:
        return np.nan, np.nan
    tb = t[: n * nblocks].reshape(nblocks, n).mean(axis=1)
    hb = h[: n * nblocks].reshape(nblocks, n).mean(axis=1)
    d = drift_test(hb, tb)
    span = float(t[-1] - t[0])
    return d["slope"] * span / float(h.mean()), d["slope_se"] * span / float(h.mean())


def run_rheology(series: pd.DataFrame, ts: pd.DataFrame, window: float, method: str) -> dict:
    """The ``stat = run`` row of one run: ``series`` its region series
    (:func:`granflow.study.pipeline.build_series`), ``ts`` its production timeseries."""
    require_columns(series, ["window", "method", "region", "snapshot", "V_top", "seed", "L_x",
                             "P0", "y_top", *SERIES_COLUMNS], "region series")  # fmt: skip
    bulk = series[(series["region"] == "bulk") & (series["window"] == window)
                  & (series["method"] == method)].sort_values("snapshot")  # fmt: skip
    if len(bulk) < 2:
        raise ValueError(
            f"region series of V_top = {series['V_top'].iloc[0]}, seed = "
            f"{series['seed'].iloc[0]}: no bulk rows for window {window} and method {method!r} "
            "(rheology.window / rheology.method must be among the averaged ones)"
        )
    v_top = float(bulk["V_top"].iloc[0])
    sign = 1.0 if v_top >= 0 else -1.0
    p0 = float(bulk["P0"].iloc[0])
    columns = {c: bulk[c].to_numpy(dtype=float) for c in SERIES_COLUMNS}
    row = {"V_top": v_top, "seed": int(bulk["seed"].iloc[0]), "stat": "run", "y": np.nan,
           "n_snapshots": len(bulk), "y_top": float(bulk["y_top"].iloc[0])}  # fmt: skip
    functions = _bulk_functions(sign, p0)
    if "D" in bulk.columns:
        columns.update({c: bulk[c].to_numpy(dtype=float) for c in ("D", "D_n", "D_slip")})
        functions["slip_share"] = lambda m: m["D_slip"] / m["D"]
        functions["collision_share"] = lambda m: m["D_n"] / m["D"]
    for name, fn in functions.items():
        value, lin = stats.combine(fn, columns)
        row[name] = value
        row[f"{name}_se"] = stats.series_error(lin)[0]
    require_columns(ts, ["t", "P_w", "F_shear_top", "H"], "timeseries")
    L_x = float(bulk["L_x"].iloc[0])
    tau = -sign * ts["F_shear_top"].to_numpy(float) / L_x
    wall = {"P_w": ts["P_w"].to_numpy(float), "tau": tau}
    row["P_wall"], lin = stats.combine(lambda m: m["P_w"] / p0, wall)
    row["P_wall_se"] = stats.series_error(lin)[0]
    row["mu_wall"], lin = stats.combine(lambda m: m["tau"] / m["P_w"], wall)
    row["mu_wall_se"] = stats.series_error(lin)[0]
    t, h = ts["t"].to_numpy(float), ts["H"].to_numpy(float)
    row["H_drift"], row["H_drift_se"] = _relative_drift(t, h)
    row["t_production"] = float(t[-1] - t[0])
    row["strain"] = abs(v_top) * row["t_production"] / float(h.mean())
    return row


def local_points(profile: pd.DataFrame, y_top: float, regions: Regions, window: float,
                 method: str, spacing: float) -> pd.DataFrame:  # fmt: skip
    """``stat = local`` rows of one run: its profile at every ``spacing`` d of the bulk."""
    need = ["y", "window", "method", "V_top", "seed", *SERIES_COLUMNS]
    need += [f"{c}_se" for c in SERIES_COLUMNS]
    require_columns(profile, need, "profile")
    prof = profile[(profile["window"] == window) & (profile["method"] == method)]
    prof = prof[regions.mask("bulk", prof["y"].to_numpy(), y_top)].sort_values("y")
    if prof.empty:
        return pd.DataFrame()
    y = prof["y"].to_numpy()
    marks = np.arange(np.ceil(y[0] / spacing) * spacing, y[-1] + 1e-9, spacing)
    idx = np.unique(np.searchsorted(y, marks).clip(0, len(y) - 1))
    p = prof.iloc[idx]
    v_top = float(p["V_top"].iloc[0])
    sign = 1.0 if v_top >= 0 else -1.0
    p0 = float(p["P0"].iloc[0]) if "P0" in p.columns else 1.0
    P, Pse = -p["T_yy"].to_numpy(), p["T_yy_se"].to_numpy()
    g, gse = sign * p["dvx_dy"].to_numpy(), p["dvx_dy_se"].to_numpy()
    tyx, tyx_se = sign * p["T_yx"].to_numpy(), p["T_yx_se"].to_numpy()
    rho, eps = p["rho"].to_numpy(), p["eps"].to_numpy()
    mu = tyx / P
    inertial = g / np.sqrt(P / RHO_SOLID)
    T_g = eps / rho
    rel = lambda *pairs: np.sqrt(sum((s / v) ** 2 for v, s in pairs))  # noqa: E731
    T_g_se = T_g * rel((eps, p["eps_se"].to_numpy()), (rho, p["rho_se"].to_numpy()))
    out = pd.DataFrame({
        "V_top": v_top, "seed": int(p["seed"].iloc[0]), "stat": "local", "y": y[idx],
        "y_top": y_top,
        "I": inertial, "I_se": np.abs(inertial) * rel((g, gse), (2 * P, Pse)),
        "mu": mu, "mu_se": np.abs(mu) * rel((tyx, tyx_se), (P, Pse)),
        "nu": p["nu"].to_numpy(), "nu_se": p["nu_se"].to_numpy(),
        "P_over_P0": P / p0, "P_over_P0_se": Pse / p0, "gdot": g, "gdot_se": gse,
        "T_g": T_g, "T_g_se": T_g_se,
        "theta": RHO_SOLID * T_g / P,
        "theta_se": RHO_SOLID * T_g / P * rel((T_g, T_g_se), (P, Pse)),
    })  # fmt: skip
    return out


def seed_means(runs: pd.DataFrame) -> pd.DataFrame:
    """``stat = mean`` rows: per V_top, the mean over seeds; error = seed scatter / sqrt(n)."""
    rows = []
    for v_top, grp in runs.groupby("V_top", sort=True):
        n = len(grp)
        row = {"V_top": v_top, "seed": -1, "stat": "mean", "y": np.nan, "n_seeds": n,
               "y_top": grp["y_top"].mean()}  # fmt: skip
        for name in QUANTITIES + ENERGY_QUANTITIES + WALL_QUANTITIES + ["strain", "t_production"]:
            if name not in grp.columns:
                continue
            row[name] = grp[name].mean()
            if f"{name}_se" in grp.columns:
                row[f"{name}_se"] = grp[name].std(ddof=1) / np.sqrt(n) if n > 1 else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def rheology_table(runs: list[dict], local: list[pd.DataFrame]) -> pd.DataFrame:
    """tables/rheology.parquet: the per-run rows, their seed means and the local points."""
    run_rows = pd.DataFrame(runs).sort_values(["V_top", "seed"])
    run_rows["n_seeds"] = 1
    parts = [run_rows, seed_means(run_rows)] + [df for df in local if len(df)]
    table = pd.concat(parts, ignore_index=True)
    first = ["V_top", "seed", "stat", "y"]
    value_cols = [c for q in QUANTITIES + ENERGY_QUANTITIES + WALL_QUANTITIES
                  for c in (q, f"{q}_se") if c in table]  # fmt: skip
    rest = [c for c in table.columns if c not in first + value_cols]
    return table[first + value_cols + rest]


# ------------------------------------------------------------------------------------ fits
def _weighted_lsq(A: np.ndarray, y: np.ndarray, var: np.ndarray):
    w = 1.0 / var
    AtW = A.T * w
    cov = np.linalg.inv(AtW @ A)
    p = cov @ (AtW @ y)
    chi2 = float(np.sum(w * (y - A @ p) ** 2))
    return p, cov, chi2


def linear_fit(x, y, sx, sy) -> dict:
    """``y = c0 + c1 x`` by weighted least squares with the effective variance
    ``sy^2 + (c1 sx)^2`` (three passes); errors scaled by sqrt(chi2/dof) when above 1."""
    x, y, sx, sy = (np.asarray(v, float) for v in (x, y, sx, sy))
    A = np.column_stack([np.ones_like(x), x])
    slope = 0.0
    for _ in range(3):
        p, cov, chi2 = _weighted_lsq(A, y, sy**2 + (slope * sx) ** 2)
        slope = p[1]
    dof = len(x) - 2
    scale = max(1.0, chi2 / dof) if dof > 0 else np.nan
    return {"c0": p[0], "c1": p[1], "c0_se": np.sqrt(cov[0, 0] * scale),
            "c1_se": np.sqrt(cov[1, 1] * scale), "chi2_dof": chi2 / dof if dof > 0 else np.nan,
            "n_points": len(x)}  # fmt: skip


def _jop(I, mu_s, dmu, I0):
    return mu_s + dmu * I / (I + I0)


def jop_fit(I, mu, sI, smu) -> dict:
    r""":math:`\mu = \mu_s + (\mu_2 - \mu_s)/(1 + I_0/I)`: linear in :math:`(\mu_s, \mu_2 -
    \mu_s)` at fixed :math:`I_0`, so :math:`\chi^2` is minimised over a grid of
    :math:`\log I_0` (1e-4 .. 1e3, then refined around the best point); errors of the three
    parameters from the numerical Jacobian. ``I0_at_bound`` when the minimum is on the grid's
    edge (the data do not constrain :math:`I_0`: no saturation in the range)."""
    I, mu, sI, smu = (np.asarray(v, float) for v in (I, mu, sI, smu))

    def solve(I0, var):
        A = np.column_stack([np.ones_like(I), I / (I + I0)])
        return _weighted_lsq(A, mu, var)

    def chi2_at(I0):
        var = smu**2
        for _ in range(2):
            p, _, chi2 = solve(I0, var)
            slope = p[1] * I0 / (I + I0) ** 2
            var = smu**2 + (slope * sI) ** 2
        return chi2, p, var

    lo, hi = -4.0, 3.0
    grid = np.linspace(lo, hi, 141)
    for _ in range(3):
        c2 = [chi2_at(10**g)[0] for g in grid]
        k = int(np.argmin(c2))
        step = grid[1] - grid[0]
        at_bound = (grid[k] <= lo + 1e-9) or (grid[k] >= hi - 1e-9)
        grid = np.linspace(max(lo, grid[k] - step), min(hi, grid[k] + step), 41)
    I0 = 10 ** grid[int(np.argmin([chi2_at(10**g)[0] for g in grid]))]
    chi2, (mu_s, dmu), var = chi2_at(I0)
    theta = np.array([mu_s, dmu, I0])
    J = np.empty((len(I), 3))
    for j in range(3):
        h = 1e-6 * max(abs(theta[j]), 1e-6)
        tp, tm = theta.copy(), theta.copy()
        tp[j] += h
        tm[j] -= h
        J[:, j] = (_jop(I, *tp) - _jop(I, *tm)) / (2 * h)
    dof = len(I) - 3
    scale = max(1.0, chi2 / dof) if dof > 0 else np.nan
    try:
        cov = np.linalg.inv((J.T / var) @ J) * scale
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.nan)
    # mu_2 = mu_s + dmu: its variance with the covariance of the two
    var_mu2 = cov[0, 0] + cov[1, 1] + 2 * cov[0, 1]
    return {"mu_s": mu_s, "mu_2": mu_s + dmu, "I_0": I0, "mu_s_se": np.sqrt(cov[0, 0]),
            "mu_2_se": np.sqrt(var_mu2), "I_0_se": np.sqrt(cov[2, 2]),
            "chi2_dof": chi2 / dof if dof > 0 else np.nan, "n_points": len(I),
            "I0_at_bound": bool(at_bound)}  # fmt: skip


FIT_COLUMNS = ["law", "data", "parameter", "value", "se", "n_points", "chi2_dof", "I_min",
               "I_max", "note"]  # fmt: skip


def rheology_fits(table: pd.DataFrame, linear_I_max: float) -> pd.DataFrame:
    """tables/rheology_fits.parquet: one row per law, data set (``run``: the per-run points;
    ``local``: the local points; ``da_cruz_2005``: their laws in this I) and parameter."""
    require_columns(table, ["stat", "I", "I_se", "mu", "mu_se", "nu", "nu_se"], "rheology table")
    rows = []

    def add(law, data, params, fit, sel, note=""):
        for name, key in params:
            rows.append({"law": law, "data": data, "parameter": name, "value": fit[key],
                         "se": fit.get(f"{key}_se", np.nan), "n_points": fit["n_points"],
                         "chi2_dof": fit["chi2_dof"], "I_min": sel["I"].min(),
                         "I_max": sel["I"].max(), "note": note})  # fmt: skip

    for data in ("run", "local"):
        pts = table[(table["stat"] == data) & np.isfinite(table["I"]) & (table["I"] > 0)]
        lin = pts[pts["I"] <= linear_I_max]
        if len(lin) >= 3:
            note = f"points with I <= {linear_I_max:g}"
            f = linear_fit(lin["I"], lin["mu"], lin["I_se"], lin["mu_se"])
            add("mu_linear", data, [("mu_min", "c0"), ("b", "c1")], f, lin, note)
            f = linear_fit(lin["I"], lin["nu"], lin["I_se"], lin["nu_se"])
            f["c1"], f["c1_se"] = -f["c1"], f["c1_se"]
            add("nu_linear", data, [("nu_max", "c0"), ("a", "c1")], f, lin, note)
        if len(pts) >= 4:
            f = jop_fit(pts["I"], pts["mu"], pts["I_se"], pts["mu_se"])
            note = "I_0 at the edge of the search range: not constrained" * f["I0_at_bound"]
            params = [("mu_s", "mu_s"), ("mu_2", "mu_2"), ("I_0", "I_0")]
            add("mu_jop", data, params, f, pts, note)
    lo, hi = DA_CRUZ["I_range"]
    ref = {"n_points": 0, "chi2_dof": np.nan}
    note = "da Cruz et al. 2005 Eqs. (13), (14), contact friction 0.4; a, b converted to this I"
    sel = pd.DataFrame({"I": [lo, hi]})
    ref = {**DA_CRUZ, **ref}
    add("mu_linear", "da_cruz_2005", [("mu_min", "mu_min"), ("b", "b")], ref, sel, note)
    add("nu_linear", "da_cruz_2005", [("nu_max", "nu_max"), ("a", "a")], ref, sel, note)
    return pd.DataFrame(rows, columns=FIT_COLUMNS)


def fit_value(fits: pd.DataFrame, law: str, data: str, parameter: str) -> float:
    sel = fits[(fits["law"] == law) & (fits["data"] == data) & (fits["parameter"] == parameter)]
    return float(sel["value"].iloc[0]) if len(sel) else np.nan
