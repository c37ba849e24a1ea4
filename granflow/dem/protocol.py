"""Pieces of the simulation protocol without state: step counts, the compression and
stationarity tests, the timeseries table, the Parquet concatenation, the identity of the code
and of the result.

Contract: pure functions of their arguments (no DEM state), used by
:mod:`granflow.dem.runner` and :mod:`granflow.dem.outdir`.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pandas as pd

from granflow import schema
from granflow._io import atomic_path
from granflow._stats import drift_test, t_critical
from granflow.config import DEFAULTS, parameters_record, wall_extent, with_added_defaults
from granflow.dem.diagnostics import TS_COLUMNS

#: parameters that do not change the trajectory (may differ when resuming)
RESULT_INDEPENDENT = ("threads", "checkpoint_interval_s", "progress")

PREP_TIMESERIES = "timeseries_preparation.parquet"


def _steps(t: float, dt: float) -> int:
    return max(1, int(round(t / dt)))


def timeseries_frame(rows, columns=TS_COLUMNS) -> pd.DataFrame:
    """Timeseries rows (kernel layout, ``columns``: granflow's :data:`TS_COLUMNS`, or the
    LAMMPS engine's rows without the ledger) as a DataFrame with schema.TIMESERIES_COLUMNS
    dtypes."""
    a = np.asarray(rows, np.float64)
    if a.size and (a.ndim != 2 or a.shape[1] != len(columns)):
        raise ValueError(f"timeseries rows of shape {a.shape}: expected {len(columns)} columns")
    a = a.reshape(-1, len(columns))
    return pd.DataFrame(
        {c: a[:, i].astype(schema.TIMESERIES_COLUMNS[c]) for i, c in enumerate(columns)}
    )


def block_means(t: np.ndarray, y: np.ndarray, t_end: float, block: float, nblocks: int):
    """Means of ``y`` over the ``nblocks`` blocks of length ``block`` ending at ``t_end``
    (oldest first) and the blocks' centre times; None if a block has fewer than 2 samples."""
    means, centres = [], []
    for b in range(nblocks - 1, -1, -1):
        hi = t_end - b * block
        sel = (t > hi - block + 1e-12) & (t <= hi + 1e-12)
        if sel.sum() < 2:
            return None
        means.append(float(y[sel].mean()))
        centres.append(hi - 0.5 * block)
    return np.array(means), np.array(centres)


def compression_test(ts: np.ndarray, t_end: float, block: float):
    """Whether H has stopped decreasing: ``H_drop``, the mean H of the block of length
    ``block`` before ``t_end``'s block minus that of the last block, relative to their mean
    (positive while the wall still comes down), and ``P_w``, the mean of the two block means;
    None if a block has fewer than 2 samples."""
    t = ts[:, 1]
    H = block_means(t, ts[:, 2], t_end, block, 2)
    P = block_means(t, ts[:, 3], t_end, block, 2)
    if H is None or P is None:
        return None
    m = H[0]
    return {"H_drop": float((m[0] - m[1]) / max(abs(m.mean()), 1e-300)),
            "P_w": float(P[0].mean())}  # fmt: skip


def stationarity_test(ts: np.ndarray, t_end: float, block: float, nblocks: int, *,
                      L_over_g: float, P0: float, V_top: float, L_x: float):  # fmt: skip
    """Whether the last ``nblocks`` blocks of length ``block`` of a stage are stationary.

    Parameters
    ----------
    ts : ndarray (rows, len(TS_COLUMNS))
        Timeseries rows of the stage (columns :data:`granflow.dem.diagnostics.TS_COLUMNS`).
    L_over_g : float
        L_x / g (3D: L_x L_z / g, :func:`granflow.config.wall_extent`) of the stage's wall
        law (its slow part): a drift of H at rate s means a mean wall pressure
        P0 + s / L_over_g, so the H drift is reported as that pressure.
    V_top, L_x : float
        Top-wall velocity and cell length (3D: the wall's area L_x L_z): the power the wall
        puts into the cell is ``power = -<F_shear_top> V_top`` (the scale a kinetic-energy
        drift is judged on).

    Returns
    -------
    dict or None
        ``P_w`` (mean over the blocks, relative to P0) with ``P_w_se`` (spread of the block
        means / sqrt(nblocks)); ``ke``: :func:`drift_test` of the block-mean kinetic energy
        (translational + rotational), ``ke_rate`` (dE/dt, its slope) and ``ke_rate_se``;
        ``power`` and ``ke_power_ratio`` = dE/dt / power with ``ke_power_ratio_se`` (NaN
        when no power flows in) and ``ke_power_dof`` (the drift test's degrees of freedom);
        ``ke_drift`` (relative change of E over the window, from the fitted line);
        ``H_slope`` (d per time unit), ``H_drift_P`` (the pressure offset it implies,
        relative to P0), ``H_power_ratio`` (the normal work rate P0 L_x dH/dt it means,
        relative to ``power``) and ``H``: :func:`drift_test`. None if a block has fewer than
        2 samples.
    """
    t = ts[:, 1]
    ke = block_means(t, ts[:, 4] + ts[:, 5], t_end, block, nblocks)
    H = block_means(t, ts[:, 2], t_end, block, nblocks)
    P = block_means(t, ts[:, 3], t_end, block, nblocks)
    F = block_means(t, ts[:, 7], t_end, block, nblocks)
    if ke is None or H is None or P is None or F is None:
        return None
    dke = drift_test(*ke)
    dH = drift_test(*H)
    window = nblocks * block
    ke_mean = max(abs(float(ke[0].mean())), 1e-300)
    pm = P[0]
    power = -float(F[0].mean()) * V_top
    flows = power > 0.0
    return {
        "P_w": float(pm.mean() / P0),
        "P_w_se": float(pm.std(ddof=1) / np.sqrt(nblocks) / P0),
        "ke_rate": dke["slope"],
        "ke_rate_se": dke["slope_se"],
        "power": power,
        "ke_power_ratio": dke["slope"] / power if flows else float("nan"),
        "ke_power_ratio_se": dke["slope_se"] / power if flows else float("nan"),
        "ke_power_dof": dke["dof"],
        "ke_drift": dke["slope"] * window / ke_mean,
        "ke": dke,
        "H_slope": dH["slope"],
        "H_drift_P": dH["slope"] / L_over_g / P0 if L_over_g > 0 else 0.0,
        "H_power_ratio": P0 * L_x * dH["slope"] / power if flows else float("nan"),
        "H": dH,
    }


def is_stationary(stat: dict, cfg: dict) -> bool:
    """Neither the kinetic energy nor H drifts.

    Kinetic energy, judged on the scale of the energy that flows through the cell (the wall
    power W): dE/dt / W at most ``steady_tol_power`` and its 95 % interval (Student's t for
    the drift test's degrees of freedom) inside twice that, so the drift is shown to be small,
    not merely unresolved. Where no power flows in (V_top = 0), the old rule: a drift not
    significant or below ``steady_tol_ke`` relative over the window. H: a drift either not
    significant or implying a pressure offset below ``steady_tol_P`` P0."""
    r, se = stat["ke_power_ratio"], stat["ke_power_ratio_se"]
    if np.isfinite(r):
        tol = cfg["steady_tol_power"]
        bound = abs(r) + t_critical(stat["ke_power_dof"]) * se
        ke_drifts = not (abs(r) <= tol and bound <= 2.0 * tol)
    else:
        ke_drifts = stat["ke"]["significant"] and abs(stat["ke_drift"]) > cfg["steady_tol_ke"]
    H_drifts = stat["H"]["significant"] and abs(stat["H_drift_P"]) > cfg["steady_tol_P"]
    return not (ke_drifts or H_drifts)


#: blocks of a production's own drift test (run.json ``production.drift``)
PRODUCTION_DRIFT_BLOCKS = 16


def production_drift(ts: np.ndarray, cfg: dict):
    """The stationarity test over a whole production (:data:`PRODUCTION_DRIFT_BLOCKS` blocks
    spanning it), with its verdict under :func:`is_stationary` (judged with the paper's g_p
    for H, as the steady stage is); None for a production too short for two rows a block."""
    if len(ts) < 2 * PRODUCTION_DRIFT_BLOCKS:
        return None
    t_end = float(ts[-1, 1])
    span = t_end - float(ts[0, 1]) + (float(ts[1, 1]) - float(ts[0, 1]))
    stat = stationarity_test(ts, t_end, span / PRODUCTION_DRIFT_BLOCKS, PRODUCTION_DRIFT_BLOCKS,
                             L_over_g=wall_extent(cfg) / cfg["g_p"], P0=cfg["P0"],
                             V_top=cfg["V_top"], L_x=wall_extent(cfg))  # fmt: skip
    if stat is not None:
        stat["stationary"] = is_stationary(stat, cfg)
    return stat


def _concat_parquet(items, dest) -> None:
    """Stream Parquet files / DataFrames into one Parquet file (atomic, one chunk in memory)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    with atomic_path(dest) as tmp:
        writer = None
        try:
            for item in items:
                if isinstance(item, pd.DataFrame):
                    table = pa.Table.from_pandas(item, preserve_index=False)
                else:
                    table = pq.read_table(item)
                if writer is None:
                    writer = pq.ParquetWriter(tmp, table.schema)
                writer.write_table(table.cast(writer.schema))
        finally:
            if writer is not None:
                writer.close()


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _result_config(cfg: dict) -> dict:
    """The parameters the result depends on, as the records hold them
    (:func:`granflow.config.parameters_record`: a 2D config without the 3D parameters). A
    record of an earlier granflow lacks the parameters added since (e.g. ``energy_ledger``):
    it ran with their defaults, which fill them, so that its checkpoint resumes and its
    complete run directory matches its configuration under this granflow."""
    full = with_added_defaults(cfg, DEFAULTS)
    return {k: v for k, v in parameters_record(full).items() if k not in RESULT_INDEPENDENT}


def run_metadata(cfg: dict, s, info: dict, snap_done: int, timeseries_interval: float) -> dict:
    """The content of a complete run's ``run.json`` (docs/dem.md lists every key): the
    configuration, the system ``s`` (:class:`granflow.dem.system.System`) at the end, the
    protocol's record ``info`` (stages, steady state, snapshot times, speed)."""
    from granflow import __version__

    return {
        "complete": True,
        "granflow_version": __version__,
        "git_commit": _git_commit(),
        "N": cfg["N"],
        "L_x": cfg["L_x"],
        "seed": cfg["seed"],
        "n_particles": s.n,
        "n_flow": s.nf,
        "n_bottom_wall": s.nb,
        "n_top_wall": s.n - s.it0,
        "parameters": parameters_record(cfg),
        "preparation": {
            "protocol": "compress: g_p = P0 L_x / prep_compress_speed until H stops "
            "decreasing; prep: softened prep_g_p for the running mean of P_w, paper's g_p "
            "for its fluctuations, until no significant drift of kinetic energy and H and "
            "<P_w> = P0; steady: the production wall (production_wall: 'paper' = paper's "
            "g_p, 'filtered' = the preparation law with production_g_p) until no "
            "significant drift (docs/dem.md)",
            **info["phases"],
        },
        "H_initial": info["H_initial"],
        "init_state": info.get("init_state"),
        "steady_state": info["steady_state"],
        "steady_state_time": info["steady_state"].get("t"),
        "steady_state_criterion": {
            "block": cfg["steady_block"],
            "nblocks": cfg["steady_nblocks"],
            "test": "line through block means of kinetic energy and H; the kinetic-energy "
            "drift passes when dE/dt is at most tol_power of the wall power -<F_shear_top> "
            "V_top and its 95 % interval (Student) inside twice that (without shear: when not "
            "significant or below tol_ke relative over the window); the H drift fails when "
            "significant and above tol_P (pressure offset it implies, relative to P0)",
            "tol_power": cfg["steady_tol_power"],
            "tol_ke": cfg["steady_tol_ke"],
            "tol_P": cfg["steady_tol_P"],
        },
        "production": {
            "t_start": info["phases"]["production"]["t_start"],
            "t_end": s.t,
            "n_snapshots": snap_done,
            "drift": info.get("production_drift"),
        },
        "energy_ledger": info.get("energy_ledger"),
        "snapshot_times": info["snapshot_times"],
        "timeseries_interval": timeseries_interval,
        "neighbour_list_builds": s.n_builds,
        "steps": s.step,
        "wall_seconds_last_session": info.get("wall_seconds_last_session"),
        "particle_steps_per_s": info.get("particle_steps_per_s"),
        "threads_last_session": info.get("threads_last_session"),
        "files": {
            "particles": schema.PARTICLES,
            "contacts": schema.CONTACTS,
            "timeseries": schema.TIMESERIES,
            "timeseries_preparation": PREP_TIMESERIES,
        },
    }
