"""Pieces of the simulation protocol without state: step counts, the steady-state test, the
timeseries table, the Parquet concatenation, the identity of the code and of the result.

Contract: pure functions of their arguments (no DEM state), used by
:mod:`granflow.dem.runner`, :mod:`granflow.dem.checkpoint` and :mod:`granflow.dem.simulation`.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pandas as pd

from granflow import schema
from granflow._io import atomic_path
from granflow.dem.diagnostics import TS_COLUMNS

#: parameters that do not change the trajectory (may differ when resuming)
RESULT_INDEPENDENT = ("threads", "checkpoint_interval_s", "progress")

PREP_TIMESERIES = "timeseries_preparation.parquet"


def _steps(t: float, dt: float) -> int:
    return max(1, int(round(t / dt)))


def timeseries_frame(rows) -> pd.DataFrame:
    """Timeseries rows (kernel layout) as a DataFrame with schema.TIMESERIES_COLUMNS dtypes."""
    a = np.asarray(rows, np.float64).reshape(-1, len(TS_COLUMNS))
    return pd.DataFrame(
        {c: a[:, i].astype(schema.TIMESERIES_COLUMNS[c]) for i, c in enumerate(TS_COLUMNS)}
    )


def steady_state_test(ts: np.ndarray, t_end: float, block: float, nblocks: int):
    """Block statistics of the last ``nblocks`` blocks of length ``block`` ending at ``t_end``.

    Parameters
    ----------
    ts : ndarray (rows, 8)
        Timeseries rows (columns :data:`granflow.dem.diagnostics.TS_COLUMNS`).

    Returns
    -------
    dict or None
        ``spread_ke``, ``spread_H`` (relative spreads (max-min)/mean of block means),
        ``H_drop`` (first minus last block mean of H, relative) and ``P_w`` (mean over the
        blocks); None if the blocks are not all covered by samples.
    """
    t = ts[:, 1]
    ke = ts[:, 4] + ts[:, 5]
    means_ke, means_H = [], []
    sel_all = np.zeros(t.shape, bool)
    for b in range(nblocks):
        hi = t_end - b * block
        lo = hi - block
        sel = (t > lo + 1e-12) & (t <= hi + 1e-12)
        if sel.sum() < 2:
            return None
        sel_all |= sel
        means_ke.append(ke[sel].mean())
        means_H.append(ts[sel, 2].mean())
    means_ke, means_H = np.array(means_ke), np.array(means_H)
    return {
        "H_drop": float((means_H[-1] - means_H[0]) / max(abs(means_H.mean()), 1e-300)),
        "spread_ke": float((means_ke.max() - means_ke.min()) / max(abs(means_ke.mean()), 1e-300)),
        "spread_H": float((means_H.max() - means_H.min()) / max(abs(means_H.mean()), 1e-300)),
        "P_w": float(ts[sel_all, 3].mean()),
    }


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
    return {k: v for k, v in cfg.items() if k not in RESULT_INDEPENDENT}
