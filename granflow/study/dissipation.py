"""Local-dissipation and consistency checks of the averaged fields (paper sections III, IV.C).

One row per ``V_top, seed, window, method, kernel`` (``seed = -1``: the seed-ensemble mean
profiles). Regions as in :mod:`granflow.study.regions`; ``<.>`` is a mean over the region.

``mismatch_c``
    bulk: ``|<power_c> - <gamma_gamma>| / |<power_c>|`` (contact stress power dissipated
    locally by the affine motion, Eq. ggg with T^c ~ T^c*).
``mismatch_k``
    bulk: ``|<power_k> - <gamma_k>| / |<power_k>|`` (no energy flux in the bulk).
``*_se``, ``*_z``
    ``sqrt(se_a^2 + se_b^2) / |<a>|`` with ``se`` the mean point error over the region, and
    the z-score ``|<a> - <b>| / sqrt(se_a^2 + se_b^2)`` (conservative: the point errors are
    not divided by the number of independent points).
``balance_k_rel_bottom`` / ``_top``
    within ``wall_zone`` of that wall, where the window lies wholly ``edge`` or more away from
    the wall (distance >= edge + W/2): ``rms(balance_k) / rms_terms`` with
    ``rms_terms = sqrt(<power_k^2 + div_q^2 + gamma_k^2>)``, ``div_q = d(qk_y + qc_y)/dy``
    as implied by ``balance_k = power_k + div_q - gamma_k``; ``balance_k_z_*``:
    ``rms(balance_k / balance_k_se)`` over the same zone (about 1 if the residual is noise).
``Txy_spread`` / ``Tyy_spread``
    over the interior (distance >= edge + W/2): ``std(T) / |mean(T)|`` across y;
    ``*_spread_z``: ``std(T) / rms(T_se)`` (about 1 if the variation is noise).
``Dy_ratio``, ``Dy_ratio_maxdev``
    bulk mean of ``Dy sqrt(12) / W`` (1 for the Heaviside window) and the largest ``|. - 1|``.
``Tc_Tcs_rel`` / ``Tc_Tcs_rel_interior``
    ``sqrt(sum_ij <(Tc_ij - Tcs_ij)^2>) / sqrt(sum_ij <Tc_ij^2>)`` over the bulk / interior.
bulk state
    ``gamma_dot = <dvx_dy>``, ``P = -<T_yy>``, ``P_over_P0``, ``P_z = |P - P0| / <T_yy_se>``,
    inertial number
    ``I = gamma_dot d / sqrt(P / rho_s)`` with ``rho_s = 4/pi`` (m = d^2 per disk),
    ``I_global`` from ``V_top / H`` and ``P0``, ``mu_eff = |<T_xy> / <T_yy>|``, ``nu = <nu>``,
    ``H = y_top`` (mean top-wall height).
"""

import numpy as np
import pandas as pd

from granflow.study.regions import RHO_SOLID, Regions, require_columns

GROUP = ["V_top", "seed", "window", "method", "kernel"]
TENSOR = ("xx", "xy", "yx", "yy")

#: check -> (target, tolerance, z-score column or None, smallest W it applies to). A check
#: passes when ``|value - target| <= tolerance``, or, where a z-score column is given, when the
#: data cannot resolve that tolerance but agree with the relation within ``Z_MAX`` standard
#: errors. T^c ~ T^c* is claimed for windows wider than one diameter only (paper, section III).
#: Asserted on the artoni seed-ensemble rows of the quick case (tests/test_workflow.py).
TOLERANCES = {
    "mismatch_c": (0.0, 0.05, "mismatch_c_z", 0.0),
    "mismatch_k": (0.0, 0.10, "mismatch_k_z", 0.0),
    "balance_k_rel_bottom": (0.0, 0.20, "balance_k_z_bottom", 0.0),
    "balance_k_rel_top": (0.0, 0.20, "balance_k_z_top", 0.0),
    "Txy_spread": (0.0, 0.05, "Txy_spread_z", 0.0),
    "Tyy_spread": (0.0, 0.05, "Tyy_spread_z", 0.0),
    "P_over_P0": (1.0, 0.05, "P_z", 0.0),
    "Dy_ratio": (1.0, 0.02, None, 0.0),
    "Tc_Tcs_rel": (0.0, 0.05, None, 2.0),
}
Z_MAX = 3.0

COLUMNS = GROUP + [
    "stat",
    "n_snapshots",
    "n_bulk",
    "mismatch_c",
    "mismatch_c_se",
    "mismatch_c_z",
    "mismatch_k",
    "mismatch_k_se",
    "mismatch_k_z",
    "balance_k_rel_bottom",
    "balance_k_rel_top",
    "balance_k_z_bottom",
    "balance_k_z_top",
    "Txy_spread",
    "Tyy_spread",
    "Txy_spread_z",
    "Tyy_spread_z",
    "Dy_ratio",
    "Dy_ratio_maxdev",
    "Tc_Tcs_rel",
    "Tc_Tcs_rel_interior",
    "gamma_dot",
    "P",
    "P_over_P0",
    "P_z",
    "I",
    "I_global",
    "mu_eff",
    "nu",
    "H",
]


def _mismatch(p: pd.DataFrame, a: str, b: str) -> tuple[float, float, float]:
    ma, mb = p[a].mean(), p[b].mean()
    se = np.hypot(p[f"{a}_se"].mean(), p[f"{b}_se"].mean())
    return abs(ma - mb) / abs(ma), se / abs(ma), abs(ma - mb) / se


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _balance_rel(p: pd.DataFrame) -> tuple[float, float]:
    if p.empty:
        return np.nan, np.nan
    div_q = p["balance_k"] - p["power_k"] + p["gamma_k"]
    terms = np.sqrt(np.mean(p["power_k"] ** 2 + div_q**2 + p["gamma_k"] ** 2))
    return _rms(p["balance_k"]) / terms, _rms(p["balance_k"] / p["balance_k_se"])


def _spread(p: pd.DataFrame, col: str) -> tuple[float, float]:
    std = p[col].std(ddof=0)
    return float(std / abs(p[col].mean())), float(std / _rms(p[f"{col}_se"]))


def _tc_tcs(p: pd.DataFrame) -> float:
    diff = sum(np.mean((p[f"Tc_{c}"] - p[f"Tcs_{c}"]) ** 2) for c in TENSOR)
    norm = sum(np.mean(p[f"Tc_{c}"] ** 2) for c in TENSOR)
    return float(np.sqrt(diff / norm))


def check_one(prof: pd.DataFrame, regions: Regions) -> dict:
    """The checks of one profile (one run or ensemble, one window, method, kernel)."""
    prof = prof.sort_values("y")
    y, y_top, w = prof["y"].to_numpy(), float(prof["y_top"].mean()), float(prof["window"].iloc[0])
    regions.check_has_bulk(y_top)
    bulk = prof[regions.mask("bulk", y, y_top)]
    inner = prof[regions.mask("interior", y, y_top, extra=w / 2)]
    p0 = float(prof["P0"].iloc[0]) if "P0" in prof.columns else 1.0
    v_top = float(prof["V_top"].iloc[0])
    gamma_dot = bulk["dvx_dy"].mean()
    pressure = -bulk["T_yy"].mean()
    mc, mc_se, mc_z = _mismatch(bulk, "power_c", "gamma_gamma")
    mk, mk_se, mk_z = _mismatch(bulk, "power_k", "gamma_k")
    bal_bottom, z_bottom = _balance_rel(prof[regions.mask("bottom", y, y_top, w / 2)])
    bal_top, z_top = _balance_rel(prof[regions.mask("top", y, y_top, w / 2)])
    txy, txy_z = _spread(inner, "T_xy")
    tyy, tyy_z = _spread(inner, "T_yy")
    dy_ratio = bulk["Dy"] * np.sqrt(12.0) / w
    return {
        "n_snapshots": int(prof["n_snapshots"].min()) if "n_snapshots" in prof else -1,
        "n_bulk": len(bulk),
        "mismatch_c": mc,
        "mismatch_c_se": mc_se,
        "mismatch_c_z": mc_z,
        "mismatch_k": mk,
        "mismatch_k_se": mk_se,
        "mismatch_k_z": mk_z,
        "balance_k_rel_bottom": bal_bottom,
        "balance_k_rel_top": bal_top,
        "balance_k_z_bottom": z_bottom,
        "balance_k_z_top": z_top,
        "Txy_spread": txy,
        "Tyy_spread": tyy,
        "Txy_spread_z": txy_z,
        "Tyy_spread_z": tyy_z,
        "Dy_ratio": float(dy_ratio.mean()),
        "Dy_ratio_maxdev": float(np.abs(dy_ratio - 1.0).max()),
        "Tc_Tcs_rel": _tc_tcs(bulk),
        "Tc_Tcs_rel_interior": _tc_tcs(inner),
        "gamma_dot": gamma_dot,
        "P": pressure,
        "P_over_P0": pressure / p0,
        "P_z": abs(pressure - p0) / bulk["T_yy_se"].mean(),
        "I": gamma_dot / np.sqrt(pressure / RHO_SOLID),
        "I_global": (v_top / y_top) / np.sqrt(p0 / RHO_SOLID),
        "mu_eff": abs(bulk["T_xy"].mean() / bulk["T_yy"].mean()),
        "nu": bulk["nu"].mean(),
        "H": y_top,
    }


def dissipation_checks(profiles: pd.DataFrame, regions: Regions | None = None) -> pd.DataFrame:
    """The check table of the study profile table: its ``run`` rows and ``mean`` rows."""
    regions = regions or Regions()
    need = ["y", "y_top", "stat", "dvx_dy", "T_xy", "T_yy", "Dy", "nu", "balance_k"]
    need += ["power_c", "gamma_gamma", "power_k", "gamma_k"]
    require_columns(profiles, GROUP + need, "profiles")
    rows = []
    sub = profiles[profiles["stat"].isin(["run", "mean"])]
    for (stat, *key), prof in sub.groupby(["stat"] + GROUP, sort=True):
        rows.append(
            {**dict(zip(GROUP, key, strict=True)), "stat": stat, **check_one(prof, regions)}
        )
    return pd.DataFrame(rows)[COLUMNS]


def evaluate(checks: pd.DataFrame, tolerances=None, z_max: float = Z_MAX) -> pd.DataFrame:
    """Long table ``check, target, tolerance, value, z, within_tolerance, passed`` of the rows
    of ``checks`` each check applies to (``window >= `` its smallest W)."""
    tolerances = TOLERANCES if tolerances is None else tolerances
    parts = []
    for name, (target, tol, z_col, min_window) in tolerances.items():
        rows = checks[checks["window"] >= min_window]
        part = rows[GROUP + ["stat"]].copy()
        part["check"], part["target"], part["tolerance"] = name, target, tol
        part["value"] = rows[name].to_numpy()
        part["z"] = rows[z_col].to_numpy() if z_col else np.nan
        part["within_tolerance"] = np.abs(part["value"] - target) <= tol
        part["passed"] = part["within_tolerance"] | (part["z"] <= z_max)
        parts.append(part)
    return pd.concat(parts, ignore_index=True)
