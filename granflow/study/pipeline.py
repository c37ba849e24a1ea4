"""File-level steps of the study workflow: read Parquet, call the table/figure functions, write.

Each function is what one rule script in ``workflow/scripts/`` does; every table and figure is
written atomically (:mod:`granflow._io`).
"""

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from granflow._io import write_parquet_atomic
from granflow.rundir import (
    read_columns,
    read_params,
    read_run,
    read_timeseries,
    snapshot_labels,
)
from granflow.schema import PARTICLES
from granflow.study import figures
from granflow.study.dissipation import (
    PressureLaw,
    dissipation_checks,
    region_masks,
    wall_summary,
)
from granflow.study.layering import layering_table
from granflow.study.momentum import run_bulk_momentum
from granflow.study.profiles import profile_table, top_wall_height
from granflow.study.regions import Regions, require_columns
from granflow.study.scale_dependence import scale_dependence
from granflow.study.series import region_series, snapshot_wall_power

log = logging.getLogger("granflow.study")


def _with_y_top(tables, run_dirs) -> list[pd.DataFrame]:
    if len(tables) != len(run_dirs):
        raise ValueError(f"{len(tables)} tables but {len(run_dirs)} run directories")
    out = []
    for path, run in zip(tables, run_dirs, strict=True):
        P = read_columns(run, PARTICLES, ["kind", "y"])
        y_top = top_wall_height(P["y"].to_numpy(), P["kind"].to_numpy(), Path(run) / PARTICLES)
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


def build_series(run_dir, profile_path, out, analysis: dict) -> pd.DataFrame:
    """series/V{V}_seed{s}.parquet: per-snapshot region means of every field of one run, for
    the windows, methods, kernel and grid spacing of its profile table, with the per-snapshot
    top-wall force and contact power (:func:`granflow.study.series.snapshot_wall_power`)."""
    prof = pd.read_parquet(profile_path)
    require_columns(prof, ["y", "window", "method", "kernel", "V_top", "seed"], str(profile_path))
    kernels = prof["kernel"].unique()
    if len(kernels) != 1:
        raise ValueError(f"{profile_path}: expected one kernel, found {list(kernels)}")
    first = prof[(prof["window"] == prof["window"].iloc[0])
                 & (prof["method"] == prof["method"].iloc[0])]  # fmt: skip
    dy = float(np.median(np.diff(np.sort(first["y"].to_numpy()))))
    run = read_run(run_dir)
    y_top = top_wall_height(run.arrays.y, run.arrays.kind, Path(run_dir) / PARTICLES)
    masks = region_masks(Regions.from_config(analysis), y_top)
    windows, methods = sorted(prof["window"].unique()), list(prof["method"].unique())
    series = region_series(run, masks, windows, methods, kernel=kernels[0], dy=dy)
    series = series.merge(snapshot_wall_power(run).drop(columns="t"), on="snapshot")
    p0 = float(prof["P0"].iloc[0]) if "P0" in prof.columns else 1.0
    series = series.assign(V_top=float(prof["V_top"].iloc[0]), seed=int(prof["seed"].iloc[0]),
                           y_top=y_top, L_x=run.L_x, P0=p0, dy=dy)  # fmt: skip
    write_parquet_atomic(series, out)
    log.info("%s: %d rows (y_top = %.3f d)", out, len(series), y_top)
    return series


def _wall(run_dir, regions: Regions | None = None) -> tuple[tuple, dict]:
    """``(V_top, seed)`` and the run's :func:`wall_summary`, with the production's energy
    ledger of run.json (``ledger``) where the simulator wrote one; with ``regions`` also its
    bulk momentum terms (``momentum``, :mod:`granflow.study.momentum`)."""
    params = read_params(run_dir)
    par = params.get("parameters", {})
    v_top = float(par.get("V_top", params.get("V_top")))
    seed = int(params.get("seed", par.get("seed")))
    ts = read_timeseries(run_dir)
    L_x = float(params["L_x"])
    wall = wall_summary(ts, L_x, v_top, PressureLaw.of_run(par, L_x))
    # null for runs without the ledger (the LAMMPS engine), absent for older runs
    ledger = (params.get("energy_ledger") or {}).get("production")
    if ledger is not None:
        wall["ledger"] = ledger
    if regions is not None:
        mom = run_bulk_momentum(run_dir, L_x, regions)
        wall["momentum"], wall["L_x"] = mom, L_x
    return (v_top, seed), wall


def build_dissipation_checks(profiles_path, series_paths, run_dirs, out, analysis: dict):
    """tables/dissipation_checks.parquet from the profile table, the runs' region series and
    their production timeseries."""
    series = pd.concat([pd.read_parquet(p) for p in series_paths], ignore_index=True)
    regions = Regions.from_config(analysis)
    walls = dict(_wall(r, regions) for r in run_dirs)
    table = dissipation_checks(series, pd.read_parquet(profiles_path), walls, regions)
    write_parquet_atomic(table, out)
    counts = table[table["status"].notna()].groupby(["stat", "status"]).size()
    log.info("%s: %d rows; statuses %s", out, len(table), counts.to_dict())
    return table


def build_layering(layering_paths, run_dirs, out, analysis: dict) -> pd.DataFrame:
    runs = pd.concat(_with_y_top(layering_paths, run_dirs), ignore_index=True)
    table = layering_table(runs, Regions.from_config(analysis))
    write_parquet_atomic(table, out)
    return table


def build_rheology(
    series_paths, profile_paths, run_dirs, out, analysis: dict, rheology_cfg: dict
) -> pd.DataFrame:
    """tables/rheology.parquet from the runs' region series, profiles and production
    timeseries (:mod:`granflow.study.rheology`)."""
    from granflow.study.rheology import local_points, rheology_table, run_rheology

    window, method = float(rheology_cfg["window"]), rheology_cfg["method"]
    regions = Regions.from_config(analysis)
    runs, local = [], []
    for s_path, p_path, run in zip(series_paths, profile_paths, run_dirs, strict=True):
        ts = read_timeseries(run)
        row = run_rheology(pd.read_parquet(s_path), ts, window, method)
        runs.append(row)
        local.append(local_points(pd.read_parquet(p_path), row["y_top"], regions, window,
                                  method, float(rheology_cfg["local_spacing"])))  # fmt: skip
    table = rheology_table(runs, local)
    write_parquet_atomic(table, out)
    log.info("%s: %d rows (%d runs)", out, len(table), len(runs))
    return table


def build_rheology_fits(table_path, out, rheology_cfg: dict) -> pd.DataFrame:
    from granflow.study.rheology import rheology_fits

    fits = rheology_fits(pd.read_parquet(table_path), float(rheology_cfg["linear_I_max"]))
    write_parquet_atomic(fits, out)
    log.info("%s: %d rows", out, len(fits))
    return fits


def _last_snapshot(run_dir) -> pd.DataFrame:
    return read_columns(run_dir, PARTICLES, labels=snapshot_labels(run_dir)[-1:])


def build_figure(name: str, v_top: float, outputs, analysis: dict, **inputs) -> None:
    """One figure for one V_top: ``name`` is one of workflow's FIGURES or ``checks_summary``."""
    window = float(analysis["figure_window"])
    if name == "fig1_snapshot":
        run = Path(inputs["run_dir"])
        L_x = float(read_params(run)["L_x"])
        fig = figures.fig_snapshot(_last_snapshot(run), L_x, v_top)
    elif name == "fig3_energy_scale":
        prof, scale = pd.read_parquet(inputs["profiles"]), pd.read_parquet(inputs["scale"])
        fig = figures.fig_energy_scale(prof, scale, v_top, window, float(analysis["edge"]))
    elif name == "fig7_layering":
        lay = pd.read_parquet(inputs["layering"])
        fig = figures.fig_layering(lay, v_top, float(analysis["layering_zone"]))
    elif name == "fig8_shear_balance":
        prof, checks = pd.read_parquet(inputs["profiles"]), pd.read_parquet(inputs["checks"])
        fig = figures.fig_shear_balance(prof, checks, v_top, window)
    elif name == "fig9_tc_tcs":
        prof = pd.read_parquet(inputs["profiles"])
        fig = figures.fig_tc_tcs(prof, v_top, 0.5 * float(analysis["edge"]))
    elif name in ("rheology_mu_I", "rheology_nu_I"):
        table, fits = pd.read_parquet(inputs["table"]), pd.read_parquet(inputs["fits"])
        draw = figures.fig_rheology_mu if name == "rheology_mu_I" else figures.fig_rheology_nu
        fig = draw(table, fits)
    elif name == "rheology_dissipation_I":
        fig = figures.fig_rheology_dissipation(pd.read_parquet(inputs["table"]))
    elif name == "checks_summary":
        fig = figures.fig_checks(pd.read_parquet(inputs["checks"]))
    elif name in figures.PROFILE_FIGURES:
        prof = pd.read_parquet(inputs["profiles"])
        fig = figures.PROFILE_FIGURES[name](prof, v_top, window)
    else:
        raise ValueError(f"unknown figure {name!r}")
    figures.save_figure(fig, outputs)
