r"""Layering (paper Fig. 7): solid fraction on lines, on slices and by the averaging window.

On the grid :math:`y_k = k\,\Delta y` of :func:`granflow.cg.fields.average`, per snapshot, over the
flowing disks (``kind`` 0), then averaged over snapshots (blocking errors ``<name>_se``):

``nu_line``
    fraction of the horizontal line at :math:`y` covered by disks,
    :math:`\frac{1}{L_x}\sum_p 2\sqrt{r_p^2 - (y - y_p)^2}` over disks with :math:`|y - y_p| < r_p`;
``nu_slice``
    fraction of the slab :math:`|y' - y| < b/2` (``slice_width`` b) covered by disks, with the
    exact disk-slab intersection areas,
    :math:`\frac{1}{L_x b}\sum_p [A_p(y + b/2) - A_p(y - b/2)]`,
    :math:`A_p(h)` the area of disk p below height h (circular segments);
``nu_window``
    the solid fraction of the averaging window, :math:`\sum_p w_p \pi r_p^2` with the Heaviside
    kernel of full width ``window`` (the ``nu`` of :func:`~granflow.cg.fields.average`).
"""

import numpy as np
import pandas as pd

from granflow import schema
from granflow.cg import kernels as K
from granflow.cg.blocking import block_se
from granflow.cg.fields import NO_ENERGY
from granflow.cg.grid import check_grid_memory, check_run, check_slice_width, check_window, grid
from granflow.rundir import RunDirError, with_run_parameters

LAYERING_FIELDS = ("nu_line", "nu_slice", "nu_window")


def layering(run, dy=0.1, slice_width=1.0, window=1.0) -> pd.DataFrame:
    """Solid fraction on lines, slices and windows of a :class:`~granflow.rundir.Run`; one row
    per grid point (see module doc)."""
    check_run(run)
    if run.dimension != 2:
        raise RunDirError(
            f"{run.path / schema.RUN_JSON}: key 'dimension' = {run.dimension}: the layering "
            "(chords and disk slabs) handles 2D runs only; expected a 2D run directory"
        )
    dy, slice_width, window = float(dy), float(slice_width), float(window)
    check_window(run, window, dy)
    check_slice_width(run, slice_width, dy)
    # two kernel outputs (2 + 6 + 8 columns) and the series (3), float64
    check_grid_memory(run, dy, 8 * 19, "the layering")
    y0, ny = grid(run, dy)
    S = run.n_snapshots
    out = K.zeros(S, ny, 2)
    K._layering(run.arrays, y0, dy, ny, 0.5 * slice_width, out)
    outp = K.zeros(S, ny, len(K.P1))
    empty_i = np.zeros(0, dtype=np.int64)
    empty_f = np.zeros(0, dtype=np.float64)
    disks_only = run.arrays._replace(coff=np.zeros(S + 1, dtype=np.int64), cp=empty_i,
                                     cq=empty_i, fx=empty_f, fy=empty_f, lx=empty_f,
                                     ly=empty_f)  # fmt: skip
    K._pass1(disks_only, NO_ENERGY, y0, dy, window, 0, 1.0 / run.L_x,
             K.buffer_size(empty_f, window, dy), False, outp, K.zeros(S, ny, len(K.C1)),
             K.zeros(S, ny, 0))  # fmt: skip
    series = {
        "nu_line": out[:, :, 0] / run.L_x,
        "nu_slice": out[:, :, 1] / (run.L_x * slice_width),
        "nu_window": outp[:, :, K.P1.index("area")],
    }
    cols = {
        "y": np.round(y0 + np.arange(ny) * dy, 10),
        "slice_width": slice_width,
        "window": window,
        "n_snapshots": S,
    }
    for name in LAYERING_FIELDS:
        cols[name] = series[name].mean(axis=0)
    for name in LAYERING_FIELDS:
        cols[f"{name}_se"] = block_se(series[name])[0]
    return with_run_parameters(pd.DataFrame(cols), run.params)
