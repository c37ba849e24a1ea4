"""The study's profile table: every run's profiles plus seed-ensemble mean and std rows.

Column ``stat`` tells the rows apart:

``run``
    one run's profile as written by ``granflow average`` (its ``_se`` columns are the blocking
    standard errors over that run's snapshots).
``mean``
    the mean over seeds at fixed ``V_top, window, kernel, method, y``; ``<f>_se`` is the
    standard error of that mean propagated from the runs' blocking errors,
    ``sqrt(sum se_i^2) / n_seeds``.
``std``
    the sample standard deviation over seeds (ddof = 1, only where ``n_seeds >= 2``);
    ``<f>_se`` is its own standard error for Gaussian scatter, ``std / sqrt(2 (n_seeds - 1))``.

Ensemble rows carry ``seed = -1``; run parameters that differ between seeds become missing.
``y_top`` (mean height of the top-wall disk centres) is the mean over seeds in ensemble rows.
"""

import numpy as np
import pandas as pd

from granflow.schema import KIND_TOP_WALL
from granflow.study.regions import FIELDS, require_columns

ENSEMBLE_KEYS = ["V_top", "window", "kernel", "method", "y"]
Y_DECIMALS = 6  # y grids of different seeds are matched after rounding to 1e-6 d


def top_wall_height(y, kind, source) -> float:
    """``y_top``: the mean y of the top-wall disk centres (``kind`` KIND_TOP_WALL) over all
    snapshots of a run, from its particle columns ``y`` and ``kind`` (``source`` names them
    in the error)."""
    y = np.asarray(y)[np.asarray(kind) == KIND_TOP_WALL]
    if y.size == 0:
        raise ValueError(f"{source}: no top-wall disks (kind {KIND_TOP_WALL})")
    return float(y.mean())


def field_columns(df: pd.DataFrame) -> list[str]:
    """The profile fields present in ``df`` (those with a value and an ``_se`` column)."""
    return [f for f in FIELDS if f in df.columns and f"{f}_se" in df.columns]


def ensemble(runs: pd.DataFrame) -> pd.DataFrame:
    """Seed-ensemble ``mean`` and ``std`` rows of concatenated per-run profiles."""
    require_columns(runs, ENSEMBLE_KEYS + ["seed", "y_top"], "profiles")
    fields = field_columns(runs)
    se = [f"{f}_se" for f in fields]
    df = runs.assign(y=runs["y"].round(Y_DECIMALS))
    grouped = df.groupby(ENSEMBLE_KEYS, sort=True, dropna=False)
    n = grouped["seed"].nunique().rename("n_seeds")
    mean = grouped[fields + ["y_top"]].mean()
    se_mean = np.sqrt((df[se] ** 2).groupby([df[k] for k in ENSEMBLE_KEYS]).sum())
    se_mean = se_mean.div(n, axis=0)
    std = grouped[fields].std(ddof=1)
    se_std = std.div(np.sqrt(2.0 * (n - 1)).where(n > 1), axis=0)
    se_std.columns = se

    own = fields + se + ENSEMBLE_KEYS + ["seed", "y_top", "stat", "n_seeds"]
    meta_cols = [c for c in df.columns if c not in own]
    if meta_cols:  # keep the run parameters that are the same for every seed
        varying = grouped[meta_cols].nunique(dropna=False).max() > 1
        meta_cols = [c for c in meta_cols if not varying[c]]
    meta = grouped[meta_cols].first() if meta_cols else None

    def block(values, errors, stat):
        out = pd.concat([values, errors, n], axis=1)
        if meta is not None:
            out = out.join(meta)
        out = out.reset_index()
        out["stat"] = stat
        out["seed"] = -1
        return out

    mean_rows = block(mean, se_mean, "mean")
    std_rows = block(std.join(mean[["y_top"]]), se_std, "std")
    std_rows = std_rows[std_rows["n_seeds"] >= 2]
    return pd.concat([mean_rows, std_rows], ignore_index=True)


def profile_table(runs: list[pd.DataFrame]) -> pd.DataFrame:
    """Concatenate per-run profiles (each with a ``y_top`` column) and append ensemble rows."""
    all_runs = pd.concat(runs, ignore_index=True)
    all_runs["stat"] = "run"
    all_runs["n_seeds"] = 1
    table = pd.concat([all_runs, ensemble(all_runs)], ignore_index=True)
    table["seed"] = table["seed"].astype("int64")
    table["n_seeds"] = table["n_seeds"].astype("int64")
    return table.sort_values(["stat", "V_top", "seed", "method", "window", "y"], ignore_index=True)


def select(table: pd.DataFrame, stat: str = "mean", **where) -> pd.DataFrame:
    """Rows of ``table`` with ``stat`` and the given column values, sorted by y."""
    mask = table["stat"] == stat if "stat" in table.columns else np.ones(len(table), bool)
    for col, value in where.items():
        if col == "window":
            mask &= np.isclose(table[col].astype(float), float(value))
        else:
            mask &= table[col] == value
    return table[mask].sort_values("y")
