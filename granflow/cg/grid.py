r"""The grid of every table of :mod:`granflow.cg` and the rules its options must follow.

Contract: :func:`grid` places the grid :math:`y_k = y_0 + k\,\Delta y` (``y0`` a multiple of
``dy``) over every disk centre of a :class:`~granflow.rundir.Run`. The checks below raise,
naming the option and the bound, before any work:

* :func:`check_window`, :func:`check_slice_width` (the size rules shared by ``average`` and
  ``layering``; :class:`~granflow.rundir.RunDirError`): the grid spacing ``dy`` must be positive,
  at most the cell height (the extent in y of the disk centres, walls included, in the snapshot
  where it is smallest) and at least :data:`DY_MIN_FRACTION` of the mean flowing-disk diameter;
  a window or slice width must be positive, at most the cell height and at least ``dy``;
* :func:`check_grid_memory` refuses a grid whose arrays (estimated from the number of snapshots
  and grid points) exceed the available memory (:mod:`granflow._memory`);
* :func:`check_methods`, :func:`check_distinct` (``ValueError``): an unknown method, or a method
  or window given twice;
* :func:`check_run` (``TypeError``): the input is not a :class:`~granflow.rundir.Run` (the
  averaging takes what :func:`granflow.rundir.read_run` returns, never a path).
"""

import math

import numpy as np

from granflow import schema
from granflow._memory import check_memory
from granflow.cg.kernels import METHODS
from granflow.rundir import Run, RunDirError


def check_run(run) -> None:
    """``run`` must be a :class:`~granflow.rundir.Run` (or, for the averaging, a
    :class:`granflow.cg.stream.SnapshotChunks`)."""
    from granflow.cg.stream import SnapshotChunks

    if not isinstance(run, Run | SnapshotChunks):
        raise TypeError(
            f"expected a granflow.rundir.Run (granflow.rundir.read_run(run_dir)), got "
            f"{type(run).__name__}"
        )


def y_range(run) -> tuple[float, float]:
    """Lowest and highest disk centre of every snapshot of ``run``."""
    if hasattr(run, "y_range"):  # SnapshotChunks: over every chunk
        return run.y_range
    y = run.arrays.y
    return float(y.min()), float(y.max())


def grid(run: Run, dy: float) -> tuple[float, int]:
    """Grid origin ``y0`` (a multiple of ``dy``) and size covering every disk centre."""
    lo, hi = y_range(run)
    i0 = math.floor(lo / dy)
    i1 = math.ceil(hi / dy)
    return i0 * dy, int(i1 - i0) + 1


def check_methods(methods) -> None:
    """Every method known (:data:`granflow.cg.kernels.METHODS`) and given once."""
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}: expected one of {sorted(METHODS)}")
    check_distinct("method", methods)


def check_distinct(name, values) -> None:
    """Each of ``values`` (the options ``name``) given once."""
    seen = set()
    for v in values:
        if v in seen:
            raise ValueError(f"{name} {v!r} given twice; expected each {name} once")
        seen.add(v)


#: finest accepted grid spacing dy, as a fraction of the mean diameter of the flowing disks
DY_MIN_FRACTION = 1e-3


def _check_dy(run: Run, dy: float) -> float:
    """dy positive, at most the cell height, at least DY_MIN_FRACTION of the mean diameter;
    returns the cell height."""
    fp = run.path / schema.PARTICLES
    if not (np.isfinite(dy) and dy > 0):
        raise RunDirError(f"grid spacing dy = {dy!r} (--dy): expected a positive number")
    H = run.cell_height()
    if dy > H:
        raise RunDirError(
            f"{fp}: grid spacing dy = {dy:g} (--dy) is larger than the cell (column 'y': disk "
            f"centres span {H:.6g} in the narrowest snapshot); expected dy <= {H:.6g}"
        )
    a = run.arrays
    d = 2.0 * float(np.mean(a.radius[a.kind == schema.KIND_FLOWING]))
    if dy < DY_MIN_FRACTION * d:
        raise RunDirError(
            f"{fp}: grid spacing dy = {dy:g} (--dy) is finer than {DY_MIN_FRACTION:g} of the "
            f"mean flowing-disk diameter {d:.6g} (column 'radius'); expected dy >= "
            f"{DY_MIN_FRACTION * d:.6g} (a finer grid resolves nothing more, it only costs "
            "memory and time)"
        )
    return H


def _check_length(run: Run, value: float, dy: float, what: str, option: str) -> None:
    """A window or slice width: positive, at most the cell height, at least dy."""
    if not (np.isfinite(value) and value > 0):
        raise RunDirError(f"{what} = {value!r} ({option}): expected a positive number")
    H = _check_dy(run, dy)
    fp = run.path / schema.PARTICLES
    if value > H:
        raise RunDirError(
            f"{fp}: {what} = {value} ({option}) is wider than the cell (column 'y': disk "
            f"centres span {H:.6g} in the narrowest snapshot); expected {what.split()[-1]} <= "
            f"{H:.6g}"
        )
    if value < dy:
        raise RunDirError(
            f"{what} = {value:g} ({option}) is narrower than the grid spacing dy = {dy:g} "
            f"(--dy); expected {what.split()[-1]} >= dy (the grid would step over it)"
        )


def check_window(run: Run, W: float, dy: float) -> None:
    """Refuse a window or grid spacing that breaks the size rules of the module doc."""
    _check_length(run, W, dy, "window W", "--window")


def check_slice_width(run: Run, b: float, dy: float) -> None:
    """The same rules for the slab width of :func:`granflow.cg.layering`."""
    _check_length(run, b, dy, "slice width b", "--slice-width")


def check_grid_memory(run: Run, dy: float, bytes_per_point: float, what: str) -> None:
    """Refuse a grid whose arrays would not fit in memory (``bytes_per_point`` per snapshot and
    grid point, the grid spanning the disk centres with spacing ``dy``)."""
    lo, hi = y_range(run)
    ny = math.ceil((hi - lo) / dy) + 2
    need = run.n_snapshots * ny * bytes_per_point
    check_memory(
        need,
        f"{what} on a grid of {ny} points (dy = {dy:g}) x {run.n_snapshots} snapshots",
        {f"{bytes_per_point:g} bytes per grid point and snapshot": need},
    )
