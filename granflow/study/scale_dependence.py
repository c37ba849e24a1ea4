"""Scale dependence of the fluctuating energy and kinetic stress (paper Fig. 3b).

For a field f (``eps``, ``Tk_xx``), ``k - 1 = f(y; method, W) / f(y; artoni, W = 1 d) - 1``,
in percent, computed on the seed-ensemble mean profiles of each ``V_top``.

Rows (column ``stat``):

``profile``
    one per y, field, method, window and V_top, with ``k_minus_1_pct`` and its standard error
    ``k_minus_1_pct_se`` (the two profiles' errors combined as if independent: an upper bound,
    since both come from the same snapshots).
``bulk_mean``
    the mean of the profile over the bulk (farther than ``bulk_margin`` from both walls);
    ``y`` is missing, ``k_minus_1_pct_se`` is the mean of the point errors.
``bulk_max_abs`` / ``max_abs``
    the value of largest magnitude in the bulk / in the interior (at least ``edge`` from both
    walls); ``y`` is where it occurs.
"""

import numpy as np
import pandas as pd

from granflow.study.regions import Regions, require_columns

DEFAULT_FIELDS = ("eps", "Tk_xx")
COLUMNS = [
    "V_top",
    "field",
    "method",
    "window",
    "kernel",
    "stat",
    "y",
    "y_top",
    "k_minus_1_pct",
    "k_minus_1_pct_se",
    "ref_method",
    "ref_window",
]


def _summaries(prof: pd.DataFrame, regions: Regions) -> list[dict]:
    y, k, se, y_top = (
        prof[c].to_numpy() for c in ("y", "k_minus_1_pct", "k_minus_1_pct_se", "y_top")
    )
    finite = np.isfinite(k)
    bulk = regions.mask("bulk", y, y_top) & finite
    interior = regions.mask("interior", y, y_top) & finite
    nan = {"y": np.nan, "k_minus_1_pct": np.nan, "k_minus_1_pct_se": np.nan}
    out = [{"stat": "bulk_mean", **nan}]
    if bulk.any():
        out[0].update(k_minus_1_pct=k[bulk].mean(), k_minus_1_pct_se=se[bulk].mean())
    for stat, m in (("bulk_max_abs", bulk), ("max_abs", interior)):
        out.append({"stat": stat, **nan})
        if m.any():
            i = np.flatnonzero(m)[np.argmax(np.abs(k[m]))]
            out[-1].update(y=y[i], k_minus_1_pct=k[i], k_minus_1_pct_se=se[i])
    return out


def _ratios(rows: pd.DataFrame, fields, ref_method, ref_window, keys) -> pd.DataFrame:
    """k - 1 (%) per y for every profile in ``rows`` against its reference (same ``keys``)."""
    out = []
    for key, group in rows.groupby(keys, sort=True):
        ref = group[(group["method"] == ref_method) & np.isclose(group["window"], ref_window)]
        if ref.empty:
            raise ValueError(
                f"no reference profile (method {ref_method}, W = {ref_window}) for "
                + ", ".join(f"{k}={v}" for k, v in zip(keys, key, strict=True))
            )
        ref = ref.set_index(ref["y"].round(6))
        for (method, window), prof in group.groupby(["method", "window"], sort=True):
            prof = prof.sort_values("y")
            yk = prof["y"].round(6)
            for field in fields:
                f_ref = ref[field].reindex(yk).to_numpy()
                se_ref = ref[f"{field}_se"].reindex(yk).to_numpy()
                f, se = prof[field].to_numpy(), prof[f"{field}_se"].to_numpy()
                with np.errstate(divide="ignore", invalid="ignore"):
                    ratio = np.where(np.abs(f_ref) > 0, f / f_ref, np.nan)
                    rel_se = np.abs(ratio) * np.hypot(se / np.abs(f), se_ref / np.abs(f_ref))
                one = pd.DataFrame(
                    {
                        "y": prof["y"].to_numpy(),
                        "y_top": prof["y_top"].to_numpy(),
                        "k_minus_1_pct": 100.0 * (ratio - 1.0),
                        "k_minus_1_pct_se": 100.0 * rel_se,
                    }
                )
                out.append(
                    one.assign(
                        **dict(zip(keys, key, strict=True)),
                        method=method,
                        window=window,
                        field=field,
                    )
                )
    return pd.concat(out, ignore_index=True)


def scale_dependence(
    profiles: pd.DataFrame,
    fields=DEFAULT_FIELDS,
    regions: Regions | None = None,
    ref_method: str = "artoni",
    ref_window: float = 1.0,
) -> pd.DataFrame:
    """The scale-dependence table of the study profile table (its ``mean`` rows).

    With two seeds or more, ``k_minus_1_pct_se`` is the standard error of the seed mean of
    each seed's own k - 1 (std over seeds / sqrt(n_seeds)); with one seed, the two profiles'
    errors are combined as if independent (an upper bound: both come from the same snapshots).
    """
    regions = regions or Regions()
    need = ["y", "y_top", "V_top", "window", "kernel", "method", "stat"]
    require_columns(profiles, need + [c for f in fields for c in (f, f"{f}_se")], "profiles")
    keys = ["V_top", "kernel"]
    prof = _ratios(profiles[profiles["stat"] == "mean"], fields, ref_method, ref_window, keys)
    runs = profiles[profiles["stat"] == "run"]
    if runs["seed"].nunique() >= 2:
        per_seed = _ratios(runs, fields, ref_method, ref_window, keys + ["seed"])
        by = keys + ["method", "window", "field", per_seed["y"].round(6).rename("y_key")]
        g = per_seed.groupby(by)["k_minus_1_pct"]
        scatter = (g.std(ddof=1) / np.sqrt(g.count())).rename("scatter_se").reset_index()
        prof["y_key"] = prof["y"].round(6)
        prof = prof.merge(scatter, on=keys + ["method", "window", "field", "y_key"], how="left")
        prof["k_minus_1_pct_se"] = prof["scatter_se"].fillna(prof["k_minus_1_pct_se"])
        prof = prof.drop(columns=["y_key", "scatter_se"])
    prof["stat"] = "profile"
    rows = [prof]
    for key, one in prof.groupby(keys + ["method", "window", "field"], sort=True):
        y_top = float(np.nanmean(one["y_top"]))
        regions.check_has_bulk(y_top)
        summary = pd.DataFrame(_summaries(one, regions)).assign(y_top=y_top)
        rows.append(
            summary.assign(**dict(zip(keys + ["method", "window", "field"], key, strict=True)))
        )
    out = pd.concat(rows, ignore_index=True).assign(ref_method=ref_method, ref_window=ref_window)
    return out[COLUMNS]
