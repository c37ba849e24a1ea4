"""Per-snapshot series of one run, for the errors of the study's region means and its energy
budget (:mod:`granflow.study.stats`, :mod:`granflow.study.dissipation`).

Contract: both functions take a :class:`~granflow.rundir.Run` (read by
:func:`granflow.rundir.read_run`) and return one row per snapshot (per window, method and region
for :func:`region_series`); :func:`region_series` takes the per-snapshot sums and their
linearisation from :mod:`granflow.cg.fields`, so that its time means are exactly the region
means of the profiles of :func:`granflow.cg.average`.
"""

import numpy as np
import pandas as pd

from granflow import schema
from granflow.cg.fields import linearised, sums
from granflow.cg.grid import check_methods, check_run, check_window, grid
from granflow.cg.weights import kernel_code
from granflow.rundir import Run


def snapshot_wall_power(run: Run) -> pd.DataFrame:
    """Per snapshot: ``F_top_x``, the x force of the flowing disks on the top-wall disks
    (``kind`` 2), and ``contact_power``, the power of all contact forces on the relative
    motion, ``-sum_c f_pq . (v_p - v_q)`` over every contact of the snapshot (divide by L_x for
    the dissipation per unit length; its time mean is the total dissipation rate in a steady
    state, elastic storage averaging out); for a run with the contacts' energy terms
    (:data:`granflow.schema.CONTACT_ENERGY_COLUMNS`) also ``dissipated``, the sum of every
    contact's dissipated power (``power_n + power_t + power_slip``)."""
    check_run(run)
    S = run.n_snapshots
    a = run.arrays
    snap = np.repeat(np.arange(S), np.diff(a.coff))
    p, q = a.cp, a.cq
    power = -(a.fx * (a.vx[p] - a.vx[q]) + a.fy * (a.vy[p] - a.vy[q]))
    top = schema.KIND_TOP_WALL
    on_q = (a.kind[q] == top) & (a.kind[p] != top)  # force on q by p is -f
    on_p = (a.kind[p] == top) & (a.kind[q] != top)
    fx_top = np.where(on_q, -a.fx, 0.0) + np.where(on_p, a.fx, 0.0)
    out = pd.DataFrame(
        {
            "snapshot": run.snapshots,
            "t": run.t,
            "F_top_x": np.bincount(snap, weights=fx_top, minlength=S),
            "contact_power": np.bincount(snap, weights=power, minlength=S),
        }
    )
    if run.energy is not None:
        e = run.energy
        dissipated = e.power_n + e.power_t + e.power_slip
        out["dissipated"] = np.bincount(snap, weights=dissipated, minlength=S)
    return out


def region_series(run, masks, windows=(1, 2, 5), methods=("babic", "artoni"),
                  kernel="heaviside", dy=0.1) -> pd.DataFrame:  # fmt: skip
    """Per-snapshot series of the region means of every field, for errors of region means.

    ``masks(y, W)`` returns ``{region: boolean array over the grid y}`` for a window ``W``.
    For every window, method, region and snapshot ``s`` the column of field ``F`` holds
    ``mean_R F + mean_R F'_s``: the region mean of the time-averaged profile plus the region
    mean of its linearised series (:mod:`granflow.cg.fields`). Its time mean is exactly the
    region mean of the profile that :func:`granflow.cg.average` returns, and the blocking error
    of the column (:func:`granflow.cg.blocking.block_se`) is the standard error of that region
    mean, with the correlations between grid points and between snapshots included.
    ``n_points`` is the number of grid points of the region; a field undefined at a point (NaN:
    no flowing disk ever in the window) counts as zero there, so ``n_points * dy * mean`` is the
    integral over the region.
    """
    check_run(run)
    kernel_code(kernel)
    check_methods(methods)
    dy = float(dy)
    y0, ny = grid(run, dy)
    y = np.round(y0 + np.arange(ny) * dy, 10)
    frames = []
    for W in [float(w) for w in windows]:
        check_window(run, W, dy)
        regions = masks(y, W)
        for method, series in sums(run, W, kernel, dy, methods).items():
            values, lin = linearised(series, dy, method)
            for region, mask in regions.items():
                mask = np.asarray(mask, dtype=bool)
                if mask.shape != y.shape or not mask.any():
                    raise ValueError(f"region {region!r}: no grid point (window W = {W})")
                cols = {"window": W, "kernel": kernel, "method": method, "region": region,
                        "n_points": int(mask.sum()), "snapshot": run.snapshots,
                        "t": run.t}  # fmt: skip
                for name in values:
                    v = np.where(np.isfinite(values[name]), values[name], 0.0)[mask]
                    d = np.nan_to_num(lin[name][:, mask], nan=0.0, posinf=0.0, neginf=0.0)
                    cols[name] = v.mean() + d.mean(axis=1)
                frames.append(pd.DataFrame(cols))
    return pd.concat(frames, ignore_index=True)
