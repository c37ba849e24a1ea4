"""A large run directory averaged by snapshot chunks, in bounded memory.

:func:`granflow.rundir.read_run` loads every snapshot (a 100 k-sphere, 200-snapshot 3D run is
several GB). :class:`SnapshotChunks` reads and validates ``snapshots_per_chunk`` snapshots at a
time (``read_run(..., snapshots=labels)``, the Parquet row groups of those snapshots);
:func:`granflow.cg.average` then makes two sweeps over the chunks (pass 1 of every window, then
pass 2 against its time-averaged profile) and returns the same table as on the whole run read at
once (a snapshot's sums do not depend on its chunk; tests/test_cg_stream.py checks equality).
What stays in memory: one chunk's arrays, the first chunk's (for the option checks: the mean
flowing diameter), the y and snapshot columns of the particles (the grid and the cell height)
and the per-snapshot sums on the grid.

:func:`open_run` picks: the whole run when its tables fit in :data:`READ_BUDGET` bytes (as
estimated from the Parquet footers), else chunks of that size.
"""

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from granflow import schema
from granflow.rundir import (
    RunDirError,
    dimension,
    read_columns,
    read_params,
    read_run,
    snapshot_labels,
)

#: memory budget (bytes) of the run arrays that :func:`open_run` reads at once
READ_BUDGET = 1024**3
#: estimated bytes in memory per Parquet cell while a table is read and validated (the pandas
#: frame, its sorted copy and the contiguous arrays)
BYTES_PER_CELL = 24


class SnapshotChunks:
    """A run directory read ``snapshots_per_chunk`` snapshots at a time (module doc)."""

    def __init__(self, run_dir, snapshots_per_chunk: int, dimensions=(2, 3)):
        self.path = Path(run_dir)
        self.labels = snapshot_labels(self.path)
        self.size = max(1, int(snapshots_per_chunk))
        first = read_run(self.path, dimensions, snapshots=self.labels[: self.size])
        self.params, self.dimension = first.params, first.dimension
        self.L_x, self.L_z = first.L_x, first.L_z
        self.arrays, self.energy = first.arrays, first.energy
        Y = read_columns(self.path, schema.PARTICLES, ["snapshot", "y"])
        s = Y["snapshot"].to_numpy()
        y = Y["y"].to_numpy()
        _, inv = np.unique(s, return_inverse=True)
        lo = np.full(inv.max() + 1, np.inf)
        hi = np.full(inv.max() + 1, -np.inf)
        np.minimum.at(lo, inv, y)
        np.maximum.at(hi, inv, y)
        self.y_range = (float(lo.min()), float(hi.max()))
        self._height = float(np.min(hi - lo))
        self.snapshots = self.labels

    @property
    def n_snapshots(self) -> int:
        return len(self.labels)

    def cell_height(self) -> float:
        """Smallest, over snapshots, extent in y of the disk centres (walls included)."""
        return self._height

    def chunks(self):
        """``(Run, index of its first snapshot)`` for every chunk, in snapshot order."""
        for s0 in range(0, len(self.labels), self.size):
            part = read_run(
                self.path, (self.dimension,), snapshots=self.labels[s0 : s0 + self.size]
            )
            yield part, s0


def table_bytes(run_dir) -> float:
    """Estimated memory of reading the particles and contacts of ``run_dir`` at once."""
    total = 0.0
    for name in (schema.PARTICLES, schema.CONTACTS):
        f = Path(run_dir) / name
        if not f.exists():
            continue
        try:
            meta = pq.read_metadata(f)
        except Exception:  # unreadable: read_run names it
            continue
        total += meta.num_rows * meta.num_columns * BYTES_PER_CELL
    return total


def open_run(run_dir, dimensions=(2, 3), snapshots_per_chunk=None, budget=READ_BUDGET):
    """The whole :class:`~granflow.rundir.Run` when it fits in ``budget`` bytes (or
    ``snapshots_per_chunk`` is 0), else :class:`SnapshotChunks` of ``snapshots_per_chunk``
    snapshots (None: as many as fit in ``budget``)."""
    if snapshots_per_chunk == 0:
        return read_run(run_dir, dimensions)
    need = table_bytes(run_dir)
    if snapshots_per_chunk is None and need <= budget:
        return read_run(run_dir, dimensions)
    dim = dimension(read_params(run_dir))
    if dim not in dimensions:
        return read_run(run_dir, dimensions)  # raises the reader's named error
    if snapshots_per_chunk is None:
        S = len(snapshot_labels(run_dir))
        snapshots_per_chunk = max(1, int(S * budget / need))
    if snapshots_per_chunk < 1:
        raise RunDirError(f"snapshots per chunk = {snapshots_per_chunk}: expected >= 1")
    return SnapshotChunks(run_dir, snapshots_per_chunk, dimensions)
