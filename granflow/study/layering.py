"""Layering near the walls (paper Fig. 7): solid fraction on lines, on 1 d slices, by window.

Input: the per-run tables of ``granflow layering`` concatenated, each with a ``y_top`` column.
Output rows (column ``row``):

``profile``
    per ``V_top`` and y: the seed means of the three estimates (``nu_line``, ``nu_slice``,
    ``nu_window``), their seed standard deviations ``<name>_std`` (0 with one seed) and
    ``n_seeds``.
``rms``
    per ``V_top`` and ``region`` (``bottom``/``top``: within ``wall_zone`` of that wall;
    ``bulk``: farther than ``bulk_margin`` from both): the RMS differences
    ``rms_line_window`` and ``rms_slice_window`` of the seed-mean profiles, and ``n_points``.
"""

import numpy as np
import pandas as pd

from granflow.study.regions import Regions, require_columns

ESTIMATES = ("nu_line", "nu_slice", "nu_window")
COLUMNS = ["row", "V_top", "region", "y", "y_top", "n_seeds", "n_points"]
COLUMNS += [*ESTIMATES, *(f"{e}_se" for e in ESTIMATES), *(f"{e}_std" for e in ESTIMATES)]
COLUMNS += ["rms_line_window", "rms_slice_window"]


def _rms(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def layering_table(runs: pd.DataFrame, regions: Regions | None = None) -> pd.DataFrame:
    """Seed-mean layering profiles per V_top and their RMS summaries."""
    regions = regions or Regions()
    require_columns(runs, ["V_top", "seed", "y", "y_top", *ESTIMATES], "layering")
    df = runs.assign(y=runs["y"].round(6))
    g = df.groupby(["V_top", "y"], sort=True)
    prof = g[list(ESTIMATES) + ["y_top"]].mean()
    std = g[list(ESTIMATES)].std(ddof=1).fillna(0.0).add_suffix("_std")
    n = g["seed"].nunique().rename("n_seeds")
    se_cols = [f"{e}_se" for e in ESTIMATES if f"{e}_se" in df.columns]
    se = np.sqrt((df[se_cols] ** 2).groupby([df["V_top"], df["y"]]).sum()).div(n, axis=0)
    prof = prof.join(std).join(se).join(n).reset_index()
    prof["row"], prof["region"], prof["n_points"] = "profile", "", 1
    rms_rows = []
    for v_top, p in prof.groupby("V_top", sort=True):
        y, y_top = p["y"].to_numpy(), float(p["y_top"].mean())
        for region in ("bottom", "top", "bulk"):
            # layering is strongest at the wall: the zones start at the wall (no edge)
            m = Regions(regions.bulk_margin, regions.wall_zone, 0.0).mask(region, y, y_top)
            q = p[m]
            rms_rows.append(
                {
                    "row": "rms",
                    "V_top": v_top,
                    "region": region,
                    "y_top": y_top,
                    "n_seeds": int(p["n_seeds"].max()),
                    "n_points": len(q),
                    "rms_line_window": _rms(q["nu_line"], q["nu_window"]),
                    "rms_slice_window": _rms(q["nu_slice"], q["nu_window"]),
                }
            )
    table = pd.concat([prof, pd.DataFrame(rms_rows)], ignore_index=True)
    return table.reindex(columns=COLUMNS)
