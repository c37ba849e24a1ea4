"""Read and validate a run directory (the contract of :mod:`granflow.schema`).

:func:`read_run` returns a :class:`Run`: contiguous NumPy arrays sorted by snapshot (particles by
``(snapshot, id)``), CSR offsets per snapshot, and contacts resolved to particle rows. Every
violation of the contract raises :class:`RunDirError` whose message names the file, the column
and what was expected:

* ``run.json`` missing, not a JSON object, or without a positive number ``L_x``;
* ``particles.parquet`` / ``contacts.parquet`` missing or unreadable;
* a missing required column, or a column whose dtype is not exactly the schema's
  (``particles``: all of :data:`granflow.schema.PARTICLE_COLUMNS`; ``contacts``:
  :data:`granflow.schema.CONTACT_REQUIRED`, other columns optional and ignored);
* no snapshot at all, a snapshot without flowing disk (``kind`` 0), a NaN or infinite value in a
  required column (message gives the snapshot), a ``kind`` outside {0, 1, 2}, a non-positive
  ``radius`` or ``mass``, a duplicated ``id`` within a snapshot;
* a negative ``id``;
* a contact whose ``snapshot`` has no particles, or whose ``p`` or ``q`` names an id absent from
  that snapshot, or with ``p == q``, or whose branch ``(lx, ly)`` is not
  :math:`\vec x_q - \vec x_p` (minimum image in x) within :data:`BRANCH_TOL` (this catches the
  opposite sign convention, which would flip every contact stress).

:func:`check_window` refuses a window wider than the cell (the extent in y of the disk centres,
walls included, in the snapshot where it is smallest) or a non-positive window or grid spacing.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from granflow import schema


class RunDirError(ValueError):
    """A run directory that violates the contract of :mod:`granflow.schema`."""


@dataclass
class Run:
    """A validated run directory as contiguous arrays (particles sorted by snapshot, id)."""

    path: Path
    params: dict
    L_x: float
    snapshots: np.ndarray  # (S,) snapshot labels, ascending
    t: np.ndarray  # (S,) time of each snapshot
    poff: np.ndarray  # (S+1,) particle row offsets
    kind: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    coff: np.ndarray  # (S+1,) contact row offsets
    cp: np.ndarray  # particle row of p
    cq: np.ndarray  # particle row of q
    fx: np.ndarray
    fy: np.ndarray
    lx: np.ndarray
    ly: np.ndarray
    x: np.ndarray = field(default=None)

    @property
    def n_snapshots(self) -> int:
        return len(self.snapshots)

    def cell_height(self) -> float:
        """Smallest, over snapshots, extent in y of the disk centres (walls included)."""
        lo = np.minimum.reduceat(self.y, self.poff[:-1])
        hi = np.maximum.reduceat(self.y, self.poff[:-1])
        return float(np.min(hi - lo))


def _read_params(path: Path) -> dict:
    f = path / schema.RUN_JSON
    if not f.is_file():
        raise RunDirError(f"{f}: file missing (expected a JSON object with at least 'L_x')")
    try:
        params = json.loads(f.read_text())
    except (OSError, ValueError) as exc:
        raise RunDirError(f"{f}: not readable as JSON ({exc})") from None
    if not isinstance(params, dict):
        raise RunDirError(f"{f}: expected a JSON object, got {type(params).__name__}")
    L_x = params.get("L_x")
    if (
        isinstance(L_x, bool)
        or not isinstance(L_x, int | float)
        or not np.isfinite(L_x)
        or L_x <= 0
    ):
        raise RunDirError(f"{f}: key 'L_x' = {L_x!r}, expected a positive finite number")
    return params


def _read_table(path: Path, name: str, columns: dict, required) -> pd.DataFrame:
    f = path / name
    if not f.is_file():
        raise RunDirError(f"{f}: file missing")
    try:
        df = pd.read_parquet(f, engine="pyarrow")
    except Exception as exc:  # pyarrow raises several types
        raise RunDirError(f"{f}: not readable as Parquet ({exc})") from None
    for col in required:
        if col not in df.columns:
            raise RunDirError(
                f"{f}: column {col!r} missing (expected dtype {columns[col]}; "
                f"columns present: {list(df.columns)})"
            )
        if str(df[col].dtype) != columns[col]:
            raise RunDirError(
                f"{f}: column {col!r} has dtype {df[col].dtype}, expected {columns[col]}"
            )
    return df


def _check_finite(df: pd.DataFrame, f: Path, cols) -> None:
    for col in cols:
        a = df[col].to_numpy()
        if a.dtype.kind == "f":
            bad = ~np.isfinite(a)
            if bad.any():
                snap = df["snapshot"].to_numpy()[bad]
                raise RunDirError(
                    f"{f}: column {col!r} holds NaN/inf in snapshot(s) "
                    f"{sorted(set(snap.tolist()))[:5]} (expected finite values)"
                )


#: largest accepted deviation of (lx, ly) from the particle positions (units of d)
BRANCH_TOL = 1e-6


def _check_branches(C, P, rows, L_x, fc) -> None:
    """(lx, ly) must be x_q - x_p (minimum image in x) and y_q - y_p of the same snapshot."""
    x = P["x"].to_numpy()
    y = P["y"].to_numpy()
    p, q = rows["p"], rows["q"]
    dx = x[q] - x[p] - C["lx"].to_numpy()
    dx -= L_x * np.round(dx / L_x)
    dy = y[q] - y[p] - C["ly"].to_numpy()
    for col, d, what in (("lx", dx, "x_q - x_p (minimum image)"), ("ly", dy, "y_q - y_p")):
        bad = np.abs(d) > BRANCH_TOL
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise RunDirError(
                f"{fc}: column {col!r} differs from {what} of the particles by {d[i]:.3g} "
                f"(contact {C['p'].iat[i]}-{C['q'].iat[i]} in snapshot {C['snapshot'].iat[i]}; "
                f"expected {col} = {what} within {BRANCH_TOL:g})"
            )


def read_run(run_dir) -> Run:
    """Read ``run_dir`` and validate it against :mod:`granflow.schema`; see the module doc."""
    path = Path(run_dir)
    if not path.is_dir():
        raise RunDirError(f"{path}: not a directory (expected a run directory)")
    params = _read_params(path)
    fp = path / schema.PARTICLES
    fc = path / schema.CONTACTS
    P = _read_table(path, schema.PARTICLES, schema.PARTICLE_COLUMNS, schema.PARTICLE_COLUMNS)
    C = _read_table(path, schema.CONTACTS, schema.CONTACT_COLUMNS, schema.CONTACT_REQUIRED)
    if len(P) == 0:
        raise RunDirError(f"{fp}: no rows (expected at least one snapshot)")
    _check_finite(P, fp, schema.PARTICLE_COLUMNS)
    _check_finite(C, fc, schema.CONTACT_REQUIRED)

    kind = P["kind"].to_numpy()
    bad = ~np.isin(kind, (schema.KIND_FLOWING, schema.KIND_BOTTOM_WALL, schema.KIND_TOP_WALL))
    if bad.any():
        raise RunDirError(
            f"{fp}: column 'kind' holds {sorted(set(kind[bad].tolist()))}, expected 0, 1 or 2"
        )
    for col in ("radius", "mass"):
        if (P[col].to_numpy() <= 0).any():
            raise RunDirError(f"{fp}: column {col!r} holds non-positive values, expected > 0")

    if (P["id"].to_numpy() < 0).any():
        raise RunDirError(f"{fp}: column 'id' holds negative values, expected ids >= 0")
    P = P.sort_values(["snapshot", "id"], kind="stable", ignore_index=True)
    psnap = P["snapshot"].to_numpy()
    pid = P["id"].to_numpy()
    snapshots, start = np.unique(psnap, return_index=True)
    poff = np.append(start, len(P)).astype(np.int64)
    dup = (psnap[1:] == psnap[:-1]) & (pid[1:] == pid[:-1])
    if dup.any():
        i = int(np.flatnonzero(dup)[0])
        raise RunDirError(
            f"{fp}: column 'id' repeats id {pid[i]} in snapshot {psnap[i]} "
            "(expected unique ids per snapshot)"
        )
    nflow = np.add.reduceat((P["kind"].to_numpy() == schema.KIND_FLOWING).astype(np.int64), start)
    if (nflow == 0).any():
        s = snapshots[np.flatnonzero(nflow == 0)[0]]
        raise RunDirError(
            f"{fp}: snapshot {s} has no flowing disk (column 'kind' == 0 expected in every "
            "snapshot)"
        )
    t = P["t"].to_numpy()[start]

    # contacts: resolve (snapshot, id) -> particle row
    C = C.sort_values("snapshot", kind="stable", ignore_index=True)
    csnap = C["snapshot"].to_numpy()
    sidx = np.searchsorted(snapshots, csnap)
    sidx_c = np.minimum(sidx, len(snapshots) - 1)
    unknown = snapshots[sidx_c] != csnap
    if unknown.any():
        raise RunDirError(
            f"{fc}: column 'snapshot' names snapshot {csnap[unknown][0]} which has no particles "
            f"in {fp.name} (expected one of the particle snapshots)"
        )
    idmax = int(pid.max()) + 1 if len(pid) else 1
    pkey = psnap.astype(np.int64) * idmax + pid  # sorted ascending
    rows = {}
    for col in ("p", "q"):
        ids = C[col].to_numpy().astype(np.int64)
        key = csnap.astype(np.int64) * idmax + ids
        r = np.searchsorted(pkey, key)
        rc = np.minimum(r, len(pkey) - 1)
        miss = (pkey[rc] != key) | (ids < 0) | (ids >= idmax)
        if miss.any():
            i = int(np.flatnonzero(miss)[0])
            raise RunDirError(
                f"{fc}: column {col!r} names id {ids[i]} unknown in snapshot {csnap[i]} "
                f"(expected an id present in {fp.name} for that snapshot)"
            )
        rows[col] = rc.astype(np.int64)
    if (rows["p"] == rows["q"]).any():
        raise RunDirError(f"{fc}: columns 'p' and 'q' name the same disk (expected p != q)")
    _check_branches(C, P, rows, float(params["L_x"]), fc)
    cstart = np.searchsorted(csnap, snapshots, side="left")
    coff = np.append(cstart, len(C)).astype(np.int64)

    def arr(df, col):
        return np.ascontiguousarray(df[col].to_numpy(dtype=np.float64))

    return Run(
        path=path,
        params=params,
        L_x=float(params["L_x"]),
        snapshots=snapshots,
        t=t,
        poff=poff,
        kind=np.ascontiguousarray(P["kind"].to_numpy(dtype=np.int64)),
        y=arr(P, "y"),
        vx=arr(P, "vx"),
        vy=arr(P, "vy"),
        radius=arr(P, "radius"),
        mass=arr(P, "mass"),
        coff=coff,
        cp=rows["p"],
        cq=rows["q"],
        fx=arr(C, "fx"),
        fy=arr(C, "fy"),
        lx=arr(C, "lx"),
        ly=arr(C, "ly"),
        x=arr(P, "x"),
    )


def check_window(run: Run, W: float, dy: float) -> None:
    """Refuse a window wider than the cell, a non-positive window or grid spacing."""
    fp = run.path / schema.PARTICLES
    if not (np.isfinite(dy) and dy > 0):
        raise RunDirError(f"grid spacing dy = {dy!r}: expected a positive number")
    if not (np.isfinite(W) and W > 0):
        raise RunDirError(f"window W = {W!r}: expected a positive number")
    H = run.cell_height()
    if W > H:
        raise RunDirError(
            f"{fp}: window W = {W} is wider than the cell (column 'y': disk centres span "
            f"{H:.6g} in the narrowest snapshot; expected W <= {H:.6g})"
        )
