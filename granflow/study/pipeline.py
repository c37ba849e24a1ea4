"""File-level steps of the study workflow: read Parquet, call the table/figure functions, write.

Each function is what one rule script in ``workflow/scripts/`` does; every table and figure is
written atomically (:mod:`granflow._io`).
"""

import json
import logging
from pathlib import Path

import pandas as pd

from granflow._io import write_parquet_atomic
from granflow.schema import PARTICLES, RUN_JSON
from granflow.study import figures
from granflow.study.dissipation import dissipation_checks
from granflow.study.layering import layering_table
from granflow.study.profiles import profile_table, top_wall_height
from granflow.study.regions import Regions
from granflow.study.scale_dependence import scale_dependence

log = logging.getLogger("granflow.study")


def _with_y_top(tables, run_dirs) -> list[pd.DataFrame]:
    if len(tables) != len(run_dirs):
        raise ValueError(f"{len(tables)} tables but {len(run_dirs)} run directories")
    out = []
    for path, run in zip(tables, run_dirs, strict=True):
        y_top = top_wall_height(run)
        log.info("%s: y_top = %.3f d (from %s)", path, y_top, run)
        out.append(pd.read_parquet(path).assign(y_top=y_top))
    return out


def build_profiles(profile_paths, run_dirs, out) -> pd.DataFrame:
    """tables/profiles.parquet from the per-run profiles (with ``y_top`` of each run)."""
    table = profile_table(_with_y_top(profile_paths, run_dirs))
    write_parquet_atomic(table, out)
    log.info("%s: %d rows", out, len(table))
    return table


def build_scale_dependence(profiles_path, out, analysis: dict) -> pd.DataFrame:
    ref = analysis["reference"]
    table = scale_dependence(
        pd.read_parquet(profiles_path),
        regions=Regions.from_config(analysis),
        ref_method=ref["method"],
        ref_window=float(ref["window"]),
    )
    write_parquet_atomic(table, out)
    return table


def build_dissipation_checks(profiles_path, out, analysis: dict) -> pd.DataFrame:
    table = dissipation_checks(pd.read_parquet(profiles_path), Regions.from_config(analysis))
    write_parquet_atomic(table, out)
    return table


def build_layering(layering_paths, run_dirs, out, analysis: dict) -> pd.DataFrame:
    runs = pd.concat(_with_y_top(layering_paths, run_dirs), ignore_index=True)
    table = layering_table(runs, Regions.from_config(analysis))
    write_parquet_atomic(table, out)
    return table


def _last_snapshot(run_dir) -> pd.DataFrame:
    path = Path(run_dir) / PARTICLES
    snaps = pd.read_parquet(path, columns=["snapshot"])["snapshot"]
    last = int(snaps.max())
    return pd.read_parquet(path, filters=[("snapshot", "==", last)])


def build_figure(name: str, v_top: float, outputs, analysis: dict, **inputs) -> None:
    """One figure for one V_top: ``name`` is one of workflow's FIGURES or ``checks_summary``."""
    window = float(analysis["figure_window"])
    if name == "fig1_snapshot":
        run = Path(inputs["run_dir"])
        L_x = float(json.loads((run / RUN_JSON).read_text())["L_x"])
        fig = figures.fig_snapshot(_last_snapshot(run), L_x, v_top)
    elif name == "fig3_energy_scale":
        prof, scale = pd.read_parquet(inputs["profiles"]), pd.read_parquet(inputs["scale"])
        fig = figures.fig_energy_scale(prof, scale, v_top, window, float(analysis["edge"]))
    elif name == "fig7_layering":
        lay = pd.read_parquet(inputs["layering"])
        fig = figures.fig_layering(lay, v_top, float(analysis["layering_zone"]))
    elif name == "checks_summary":
        fig = figures.fig_checks(pd.read_parquet(inputs["checks"]))
    elif name in figures.PROFILE_FIGURES:
        prof = pd.read_parquet(inputs["profiles"])
        fig = figures.PROFILE_FIGURES[name](prof, v_top, window)
    else:
        raise ValueError(f"unknown figure {name!r}")
    figures.save_figure(fig, outputs)
