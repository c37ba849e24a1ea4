r"""The one reader of a run directory (the contract of :mod:`granflow.schema`).

Every reader of run directories goes through this module: the averaging (:mod:`granflow.cg`
is given a :class:`Run` by its CLI and by :mod:`granflow.study`), the study's own reading of
run.json, the timeseries and some columns, the export (:mod:`granflow.io.export`, the selected
snapshots only) and the tests of the importer. It imports nothing of granflow but the contract.

:func:`read_params` reads and checks ``run.json``; :func:`parquet_columns` checks that a table
holds the required columns of the schema without loading it; :func:`read_columns`,
:func:`snapshot_labels` and :func:`read_snapshots` read some columns or snapshots (unvalidated:
the export of part of a large run, the study's wall height and snapshot figure);
:func:`read_timeseries` reads the simulator's timeseries for the study; :func:`run_parameters`
and :func:`with_run_parameters` flatten run.json into the scalar columns that every table of a
run carries.

:func:`read_run` reads the whole run and returns a :class:`Run`: ``params`` (run.json), ``L_x``,
the snapshot labels (ascending) and times ``t``, ``dimension`` (2 or 3) and ``L_z`` (3D; None
in 2D), and ``arrays``, a :class:`RunArrays` of contiguous NumPy arrays of all snapshots
concatenated, in CSR form: the particles of snapshot ``s`` (index into ``snapshots``) are the
rows ``poff[s] <= i < poff[s+1]``, sorted by id, with ``kind`` (int64), ``x, y, vx, vy, radius,
mass`` and ``z, vz, omega_x, omega_y, omega_z`` (float64); its contacts are the rows
``coff[s] <= c < coff[s+1]``, ``cp[c]``, ``cq[c]`` the particle rows of ``p`` and ``q`` (int64),
``fx, fy, lx, ly`` and ``lz, fz`` (float64). A 2D run has ``omega_z`` = its column ``omega``
and ``z, vz, omega_x, omega_y, lz, fz`` zero (arrays of the right length, so that a kernel
written for 3D reads a 2D run as the plane z = 0; ``np.zeros`` takes no memory until written).
:func:`read_run` reads 2D runs only unless its caller names 3 in ``dimensions`` (a reader
written for disks must not average spheres as disks). Every violation of the contract raises
:class:`RunDirError` whose message names the file, the column and what was expected:

* ``run.json`` missing, not a JSON object, or without a positive number ``L_x``; a
  ``dimension`` other than 2 or 3 (an integer; absent: 2); in 3D, ``L_z`` missing or not a
  positive number; a run of a dimension the caller does not read (``dimensions``);
* ``particles.parquet`` / ``contacts.parquet`` missing or unreadable;
* a missing required column, or a column whose dtype is not exactly the schema's
  (``particles``: all of :data:`granflow.schema.PARTICLE_COLUMNS`, 3D
  :data:`granflow.schema.PARTICLE_COLUMNS_3D`; ``contacts``:
  :data:`granflow.schema.CONTACT_REQUIRED`, 3D :data:`granflow.schema.CONTACT_REQUIRED_3D`,
  other columns optional: the energy terms :data:`granflow.schema.CONTACT_ENERGY_COLUMNS`,
  absent from older and imported runs, are read into ``Run.energy`` (a :class:`ContactEnergy`,
  else None) when all of them are there: some without the others, a dtype other than float64,
  a NaN, or a negative dashpot power or spring energy is refused); the message says so when
  the table holds the other dimension's columns (run.json's ``dimension`` wrong or missing);
* no snapshot at all, a snapshot without flowing disk (``kind`` 0), a NaN or infinite value in a
  required column (message gives the snapshot), a ``kind`` outside {0, 1, 2}, a non-positive
  ``radius`` or ``mass``, a duplicated ``id`` within a snapshot;
* a negative ``id``;
* ``L_x`` (3D: ``L_x``, ``L_z``) of ``run.json`` inconsistent with the particles: an ``x``
  outside ``[0, L_x]`` (3D: or a ``z`` outside ``[0, L_z]``; the contract wants x wrapped into
  ``[0, L_x)``; a too small ``L_x`` shows here), flowing disks covering more than the whole area
  of a snapshot (3D: spheres, 4/3 pi r^3, more than the volume L_x L_z height; solid fraction
  above :data:`NU_MAX`), or, in every snapshot, an empty strip along x (3D: or z) wider than
  any sheared cell can hold (a too large ``L_x``, :func:`_check_periods`);
* a contact whose ``snapshot`` has no particles, or whose ``p`` or ``q`` names an id absent from
  that snapshot, or with ``p == q``, or the same pair twice in a snapshot (``p, q`` or ``q, p``;
  each contact must appear once), or whose branch ``(lx, ly)`` (3D ``(lx, ly, lz)``) is not
  :math:`\vec x_q - \vec x_p` (minimum image in x, 3D: and z) within :data:`BRANCH_TOL` (a
  branch vector of the opposite sign);
* forces of the opposite convention (:func:`_check_force_sign`): with ``f`` the force ON ``p``
  BY ``q`` and ``l = x_q - x_p`` a repulsive contact has ``f . l < 0``; the file is refused when
  that fails for most repulsive contacts (those with ``fn > 0`` if ``fn`` is given, where it
  must hold for :data:`SIGN_MIN_FN` of them, otherwise for more than :data:`SIGN_MIN_ANY` of all
  contacts, since a few contacts of a damped collision are attractive), as a file holding the
  force on ``q`` by ``p`` would flip the sign of every contact stress (3D: ``f . l`` with the z
  components); and, with or without
  ``fn``, when fewer than :data:`SIGN_MIN_ANY` of all contacts are repulsive (a column ``fn``
  computed from the same wrong forces cannot vouch for them);
* physically impossible content (:func:`_check_walls`, :func:`_check_snapshots`,
  :func:`_check_far_contacts`): a flowing disk below the lowest bottom-wall disk or above the
  highest top-wall disk of its snapshot by more than :data:`WALL_TOL` of the snapshot's largest
  radius; a snapshot whose time ``t`` is not one value, or repeats another snapshot's time, or
  whose ids, positions and (not all zero) velocities repeat another snapshot's exactly (moving
  disks that have not moved); a contact between disks
  farther apart than (1 + :data:`CONTACT_TOL`) (r_p + r_q) (a contact is a touching pair).

"""

import json
from collections import namedtuple
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from granflow import schema


class RunDirError(ValueError):
    """A run directory that violates the contract of :mod:`granflow.schema`."""


#: the arrays of a run, every snapshot concatenated (the input of the kernels of
#: :mod:`granflow.cg`, which numba takes as one argument): see the module doc
RunArrays = namedtuple(
    "RunArrays",
    "poff kind x y vx vy radius mass coff cp cq fx fy lx ly z vz omega_x omega_y omega_z lz fz",
)

#: the optional energy terms of the contacts (:data:`granflow.schema.CONTACT_ENERGY_COLUMNS`),
#: float64 arrays aligned with the contact rows of :class:`RunArrays`
ContactEnergy = namedtuple("ContactEnergy", tuple(schema.CONTACT_ENERGY_COLUMNS))


@dataclass
class Run:
    """A validated run directory: its parameters, snapshot labels and times, and
    :class:`RunArrays` (see the module doc)."""

    path: Path
    params: dict
    L_x: float
    snapshots: np.ndarray  # (S,) snapshot labels, ascending
    t: np.ndarray  # (S,) time of each snapshot
    arrays: RunArrays
    dimension: int = schema.DIMENSION_DEFAULT  # 2 or 3 (run.json 'dimension')
    L_z: float | None = None  # the period in z of a 3D run; None in 2D
    energy: ContactEnergy | None = None  # None: the run has no contact energy columns

    @property
    def n_snapshots(self) -> int:
        return len(self.snapshots)

    def cell_height(self) -> float:
        """Smallest, over snapshots, extent in y of the disk centres (walls included)."""
        a = self.arrays
        lo = np.minimum.reduceat(a.y, a.poff[:-1])
        hi = np.maximum.reduceat(a.y, a.poff[:-1])
        return float(np.min(hi - lo))


def _positive_length(params: dict, key: str, f: Path) -> None:
    v = params.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v <= 0:
        raise RunDirError(f"{f}: key {key!r} = {v!r}, expected a positive finite number")


def dimension(params: dict) -> int:
    """The dimension of a run from its checked ``run.json`` (:func:`read_params`): 2 or 3."""
    return int(params.get(schema.DIMENSION_KEY, schema.DIMENSION_DEFAULT))


def read_params(run_dir) -> dict:
    """``run.json`` of the directory ``run_dir`` as a dict, checked: a JSON object with a
    positive finite ``L_x``, a ``dimension`` (if given) of :data:`granflow.schema.DIMENSIONS`,
    and in 3D a positive finite ``L_z``."""
    path = Path(run_dir)
    if not path.is_dir():
        raise RunDirError(f"{path}: not a directory (expected a run directory)")
    f = path / schema.RUN_JSON
    if not f.is_file():
        raise RunDirError(f"{f}: file missing (expected a JSON object with at least 'L_x')")
    try:
        params = json.loads(f.read_text())
    except (OSError, ValueError) as exc:
        raise RunDirError(f"{f}: not readable as JSON ({exc})") from None
    if not isinstance(params, dict):
        raise RunDirError(f"{f}: expected a JSON object, got {type(params).__name__}")
    _positive_length(params, "L_x", f)
    dim = params.get(schema.DIMENSION_KEY, schema.DIMENSION_DEFAULT)
    if isinstance(dim, bool) or dim not in schema.DIMENSIONS or isinstance(dim, float):
        raise RunDirError(
            f"{f}: key {schema.DIMENSION_KEY!r} = {dim!r}, expected one of "
            f"{', '.join(map(str, schema.DIMENSIONS))} (2 when absent)"
        )
    if dim == 3:
        for key in schema.PERIODIC_LENGTHS_3D:
            if key not in params:
                raise RunDirError(
                    f"{f}: key {key!r} missing, expected a positive finite number (the period "
                    f"in {key[-1]} of a 3D run, {schema.DIMENSION_KEY!r} = 3)"
                )
            _positive_length(params, key, f)
    return params


def _tables(dim: int) -> dict:
    """table -> (its columns and dtypes, the columns required) of a run of dimension ``dim``."""
    particles = schema.PARTICLE_COLUMNS_BY_DIMENSION[dim]
    return {
        schema.PARTICLES: (particles, tuple(particles)),
        schema.CONTACTS: (
            {**schema.CONTACT_COLUMNS_BY_DIMENSION[dim], **schema.CONTACT_ENERGY_COLUMNS},
            schema.CONTACT_REQUIRED_BY_DIMENSION[dim],
        ),
    }


#: dimension -> its tables (:func:`_tables`)
_TABLES = {dim: _tables(dim) for dim in schema.DIMENSIONS}


def _table_file(path: Path, name: str) -> Path:
    f = path / name
    if not f.is_file():
        raise RunDirError(f"{f}: file missing")
    return f


def _missing(f: Path, col: str, dtype: str, present) -> RunDirError:
    return RunDirError(
        f"{f}: column {col!r} missing (expected dtype {dtype}; columns present: {list(present)})"
    )


def _not_readable(f: Path, exc: Exception) -> RunDirError:
    return RunDirError(f"{f}: not readable as Parquet ({exc})")


def _footer(f: Path) -> list[str]:
    """The column names of the Parquet file ``f`` (its footer only)."""
    try:
        return pq.read_schema(f).names
    except Exception as exc:  # pyarrow raises several types
        raise _not_readable(f, exc) from None


def _read_parquet(f: Path, **kw) -> pd.DataFrame:
    try:
        return pd.read_parquet(f, engine="pyarrow", **kw)
    except Exception as exc:  # pyarrow raises several types
        raise _not_readable(f, exc) from None


def parquet_columns(run_dir, name: str) -> list[str]:
    """The schema's columns (in its order, of the run's dimension in run.json) that table
    ``name`` of ``run_dir`` holds, read from the Parquet footer only (no row is loaded); a
    missing file, an unreadable footer or a missing required column raise :class:`RunDirError`
    as in :func:`read_run`."""
    dim = dimension(read_params(run_dir))
    f = _table_file(Path(run_dir), name)
    present = _footer(f)
    columns, required = _TABLES[dim][name]
    for col in required:
        if col not in present:
            raise _missing(f, col, columns[col], present)
    return [c for c in columns if c in present]


def _dtype(name: str, col: str) -> str:
    """The schema's dtype of column ``col`` of table ``name`` in either dimension."""
    for dim in schema.DIMENSIONS:
        if col in _TABLES[dim][name][0]:
            return _TABLES[dim][name][0][col]
    return "unknown to the schema"


def read_columns(run_dir, name: str, columns=None, labels=None) -> pd.DataFrame:
    """The ``columns`` (None: all) of table ``name`` of ``run_dir`` in the snapshots ``labels``
    (None: all), rows in file order, not validated (:func:`read_run` validates a whole run); a
    missing file, an unreadable footer or a missing column raise :class:`RunDirError`."""
    f = _table_file(Path(run_dir), name)
    if columns is not None:
        present = _footer(f)
        for col in columns:
            if col not in present:
                raise _missing(f, col, _dtype(name, col), present)
        columns = list(columns)
    filters = None if labels is None else [("snapshot", "in", [int(s) for s in labels])]
    return _read_parquet(f, columns=columns, filters=filters)


def _no_rows(f: Path) -> RunDirError:
    return RunDirError(f"{f}: no rows (expected at least one snapshot)")


def snapshot_labels(run_dir) -> np.ndarray:
    """The snapshot labels of ``particles.parquet``, ascending (only its column ``snapshot`` is
    read); a table without rows raises :class:`RunDirError`."""
    labels = np.unique(read_columns(run_dir, schema.PARTICLES, ["snapshot"])["snapshot"])
    if len(labels) == 0:
        raise _no_rows(Path(run_dir) / schema.PARTICLES)
    return labels


def read_snapshots(run_dir, name: str, labels) -> pd.DataFrame:
    """The rows of table ``name`` of ``run_dir`` in the snapshots ``labels``, with the schema's
    columns that it holds (:func:`parquet_columns`), sorted by snapshot (``particles`` by
    snapshot, id); not validated."""
    rows = read_columns(run_dir, name, parquet_columns(run_dir, name), labels)
    keys = ["snapshot", "id"] if name == schema.PARTICLES else ["snapshot"]
    return rows.sort_values(keys, kind="stable", ignore_index=True)


def read_timeseries(run_dir) -> pd.DataFrame:
    """``timeseries.parquet`` of ``run_dir`` (the simulator's production diagnostics, columns
    :data:`granflow.schema.TIMESERIES_COLUMNS`) as it is; a missing or unreadable file raises
    :class:`RunDirError`."""
    return _read_parquet(_table_file(Path(run_dir), schema.TIMESERIES))


def _read_table(path: Path, name: str, dim: int, labels=None) -> pd.DataFrame:
    f = _table_file(path, name)
    filters = None if labels is None else [("snapshot", "in", [int(s) for s in labels])]
    df = _read_parquet(f, filters=filters)
    columns, required = _TABLES[dim][name]
    for col in required:
        if col not in df.columns:
            err = _missing(f, col, columns[col], df.columns)
            other = [d for d in schema.DIMENSIONS if d != dim
                     and all(c in df.columns for c in _TABLES[d][name][1])]  # fmt: skip
            if other:
                raise RunDirError(
                    f"{err}: the table holds the columns of a {other[0]}D run but "
                    f"{path / schema.RUN_JSON} states {schema.DIMENSION_KEY!r} = {dim}"
                    + (" (2 when absent)" if dim == schema.DIMENSION_DEFAULT else "")
                )
            raise err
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


def _first(mask: np.ndarray) -> int | None:
    """Index of the first True of ``mask``, None if there is none."""
    return int(np.flatnonzero(mask)[0]) if mask.any() else None


#: largest accepted deviation of (lx, ly) from the particle positions (units of d)
BRANCH_TOL = 1e-6


def _axes(dim: int) -> tuple:
    """The coordinate axes of a run of dimension ``dim``."""
    return ("x", "y", "z")[:dim]


def _check_branches(C, P, rows, periods, fc) -> None:
    """(lx, ly[, lz]) must be x_q - x_p (minimum image in x, and in z in 3D), y_q - y_p (and
    z_q - z_p) of the same snapshot; ``periods`` {axis: period} ({"x": L_x[, "z": L_z]})."""
    p, q = rows["p"], rows["q"]
    diffs = []
    for axis in _axes(len(periods) + 1):
        a = P[axis].to_numpy()
        d = a[q] - a[p] - C[f"l{axis}"].to_numpy()
        if axis in periods:
            d -= periods[axis] * np.round(d / periods[axis])
            what = f"{axis}_q - {axis}_p (minimum image)"
        else:
            what = f"{axis}_q - {axis}_p"
        diffs.append((f"l{axis}", d, what))
    for col, d, what in diffs:
        i = _first(np.abs(d) > BRANCH_TOL)
        if i is not None:
            raise RunDirError(
                f"{fc}: column {col!r} differs from {what} of the particles by {d[i]:.3g} "
                f"(contact {C['p'].iat[i]}-{C['q'].iat[i]} in snapshot {C['snapshot'].iat[i]}; "
                f"expected {col} = {what} within {BRANCH_TOL:g})"
            )


#: largest solid fraction of the flowing disks over a snapshot's area L_x (y extent of the disks)
#: that is accepted: disks cannot cover more than the whole area (the densest packing of equal
#: disks is pi / (2 sqrt 3) = 0.907)
NU_MAX = 1.0
#: a largest empty strip along x that an ideal gas of n centres leaves with probability below
#: this is refused (together with a width of 2 diameters), when it occurs in every snapshot
GAP_PROBABILITY = 1e-9


def _check_periods(P, poff, periods, fp, fj) -> None:
    """Each periodic coordinate (x, and z in 3D) inside [0, L], solid fraction <= NU_MAX, no
    empty strip that means a too large period (``periods`` {axis: period})."""
    disks = len(periods) == 1
    noun = "disk" if disks else "sphere"
    for axis, L in periods.items():
        x = P[axis].to_numpy()
        i = _first((x < 0) | (x > L))
        if i is not None:
            raise RunDirError(
                f"{fp}: column {axis!r} holds {x[i]:.6g} (snapshot {P['snapshot'].iat[i]}), "
                f"outside [0, L_{axis}) with L_{axis} = {L:g} of {fj}; expected {axis} wrapped "
                f"into [0, L_{axis}) ({axis} spans {x.min():.6g} to {x.max():.6g}: is L_{axis} in "
                "run.json right?)"
            )
    y, r, kind = P["y"].to_numpy(), P["radius"].to_numpy(), P["kind"].to_numpy()
    start = poff[:-1]
    top = np.maximum.reduceat(y + r, start)
    bottom = np.minimum.reduceat(y - r, start)
    size = np.pi * r * r if disks else 4.0 / 3.0 * np.pi * r**3
    flow_area = np.add.reduceat(np.where(kind == schema.KIND_FLOWING, size, 0.0), start)
    cross = float(np.prod(list(periods.values())))
    nu = flow_area / (cross * (top - bottom))
    if (nu > NU_MAX).any():
        s = int(np.argmax(nu))
        if disks:
            what, of = f"area L_x x height = {periods['x']:g} x", "L_x"
        else:
            what = f"volume L_x x L_z x height = {periods['x']:g} x {periods['z']:g} x"
            of = "L_x, L_z"
        raise RunDirError(
            f"{fp}: the flowing {noun}s cover {nu[s]:.3g} of the {what} "
            f"{top[s] - bottom[s]:.6g} of snapshot {P['snapshot'].iat[start[s]]} ({of} of {fj}); "
            f"expected a solid fraction <= {NU_MAX:g}: is {of} in run.json right?"
        )
    for axis, L in periods.items():
        x = P[axis].to_numpy()
        gaps = []
        for s in range(len(start)):
            xs = np.sort(x[poff[s] : poff[s + 1]])
            n = len(xs)
            gap = max(float(np.max(np.diff(xs))) if n > 1 else 0.0, xs[0] + L - xs[-1])
            # largest gap g L of n uniform centres on a circle: P(gap > g) <= n (1 - g)^(n - 1)
            g_rare = 1.0 - (GAP_PROBABILITY / n) ** (1.0 / (n - 1)) if n > 1 else 1.0
            d_max = 2.0 * float(r[poff[s] : poff[s + 1]].max())
            gaps.append((gap, max(2.0 * d_max, g_rare * L)))
        if all(gap > limit for gap, limit in gaps):
            gap, limit = min(gaps)
            raise RunDirError(
                f"{fp}: column {axis!r}: in every snapshot the {noun} centres leave an empty strip "
                f"along {axis} (at least {gap:.6g} wide, expected below {limit:.3g}) of the period "
                f"L_{axis} = {L:g} of {fj}; expected {noun}s spread over the whole period: is "
                f"L_{axis} in run.json right?"
            )


#: least fraction of the contacts with fn > 0 (repulsive) that must have f . l < 0
SIGN_MIN_FN = 0.9
#: least fraction of all contacts with f . l != 0 that must have f . l < 0 when fn is not given
SIGN_MIN_ANY = 0.5


def _check_force_sign(C, fc, dim) -> None:
    """Repulsive contacts must have f . l < 0 (f on p by q, l = x_q - x_p); see module doc."""
    axes = _axes(dim)
    fl = sum(C[f"f{a}"].to_numpy() * C[f"l{a}"].to_numpy() for a in axes)
    fnames = ", ".join(f"f{a}" for a in axes)
    fcols, lcols = ", ".join(f"'f{a}'" for a in axes), ", ".join(f"l{a}" for a in axes)
    tests = [(fl != 0, SIGN_MIN_ANY, "contacts")]
    if "fn" in C.columns:
        tests.insert(0, (C["fn"].to_numpy() > 0, SIGN_MIN_FN, "repulsive contacts (fn > 0)"))
    for sel, least, which in tests:
        n = int(sel.sum())
        good = int((fl[sel] < 0).sum())
        if n and good < least * n:
            raise RunDirError(
                f"{fc}: columns {fcols}: only {good} of {n} {which} have f . l < 0 (l = "
                f"({lcols}) = x_q - x_p); expected that for at least {least:.0%} of them, as "
                f"{fnames} must be the force ON p BY q (repulsive: pointing from q to p). "
                + ("The file holds the opposite convention (the force on q by p): negate "
                   f"{fnames}." if good < (1 - least) * n else "")
            )  # fmt: skip


#: a contact whose disks are farther apart than (1 + CONTACT_TOL) (r_p + r_q) is refused
CONTACT_TOL = 0.01


def _check_far_contacts(C, P, rows, fp, fc, dim) -> None:
    """A contact is a touching pair: |l| <= (1 + CONTACT_TOL) (r_p + r_q)."""
    r = P["radius"].to_numpy()
    rsum = r[rows["p"]] + r[rows["q"]]
    axes = _axes(dim)
    dist = np.hypot(C["lx"].to_numpy(), C["ly"].to_numpy())
    if dim == 3:
        dist = np.hypot(dist, C["lz"].to_numpy())
    noun = "disks" if dim == 2 else "spheres"
    i = _first(dist > (1.0 + CONTACT_TOL) * rsum)
    if i is not None:
        raise RunDirError(
            f"{fc}: contact {C['p'].iat[i]}-{C['q'].iat[i]} in snapshot {C['snapshot'].iat[i]}: "
            f"its {noun} are {dist[i]:.6g} apart (|({', '.join(f'l{a}' for a in axes)})|), more "
            f"than r_p + r_q = {rsum[i]:.6g} (column 'radius' of {fp.name}); "
            f"expected touching {noun}, |l| <= (1 + {CONTACT_TOL:g}) (r_p + r_q)"
        )


#: tolerance of the walls check, in units of the largest radius of the snapshot
WALL_TOL = 1.0


def outside_walls(y, r, kind, poff):
    """First flowing row outside the walls of its snapshot, as ``(row, side, wall_y, tol)``
    (``side`` "below the lowest bottom-wall" or "above the highest top-wall"), or None.

    Per snapshot (rows ``poff[s]:poff[s+1]``): a flowing disk below the lowest bottom-wall
    centre, or above the highest top-wall centre, by more than :data:`WALL_TOL` of the largest
    radius; a snapshot without a wall of that side is not checked on that side."""
    start = poff[:-1]
    counts = np.diff(poff)
    bottom = np.repeat(np.minimum.reduceat(np.where(kind == schema.KIND_BOTTOM_WALL, y, np.inf),
                                           start), counts)  # fmt: skip
    top = np.repeat(np.maximum.reduceat(np.where(kind == schema.KIND_TOP_WALL, y, -np.inf),
                                        start), counts)  # fmt: skip
    tol = WALL_TOL * np.repeat(np.maximum.reduceat(r, start), counts)
    flowing = kind == schema.KIND_FLOWING
    sides = (  # bottom = inf, top = -inf where a snapshot has no such wall
        (flowing & np.isfinite(bottom) & (y < bottom - tol), "below the lowest bottom-wall",
         bottom),
        (flowing & np.isfinite(top) & (y > top + tol), "above the highest top-wall", top),
    )  # fmt: skip
    for bad, side, wall in sides:
        i = _first(bad)
        if i is not None:
            return i, side, float(wall[i]), float(tol[i])
    return None


def _check_walls(P, poff, fp) -> None:
    """No flowing disk outside the walls of its snapshot (:func:`outside_walls`)."""
    y, r, kind = P["y"].to_numpy(), P["radius"].to_numpy(), P["kind"].to_numpy()
    bad = outside_walls(y, r, kind, poff)
    if bad is not None:
        i, side, wall, tol = bad
        raise RunDirError(
            f"{fp}: flowing disk {P['id'].iat[i]} of snapshot {P['snapshot'].iat[i]} is at y = "
            f"{y[i]:.6g}, {side} disk (y = {wall:.6g}) by more than {tol:.3g} (the largest "
            "radius); expected every flowing disk (column 'kind' 0) between the walls: is "
            "column 'kind' right?"
        )


def _check_snapshots(P, poff, fp, dim) -> np.ndarray:
    """One time per snapshot, no two snapshots at one time, no snapshot repeating another
    (identical ids, positions and velocities, some velocity not zero: a state at rest may
    repeat, a moving one cannot); returns the time of each snapshot."""
    start = poff[:-1]
    t = P["t"].to_numpy()
    snap = P["snapshot"].to_numpy()[start]
    ts = t[start]
    vary = np.minimum.reduceat(t, start) != np.maximum.reduceat(t, start)
    if vary.any():
        s = int(np.flatnonzero(vary)[0])
        ts_s = t[poff[s] : poff[s + 1]]
        raise RunDirError(
            f"{fp}: column 't' varies within snapshot {snap[s]} (from {float(ts_s.min())!r} to "
            f"{float(ts_s.max())!r}); expected one time per snapshot"
        )
    order = np.argsort(ts, kind="stable")
    same = np.flatnonzero(ts[order][1:] == ts[order][:-1])
    if len(same):
        a, b = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        raise RunDirError(
            f"{fp}: snapshots {snap[a]} and {snap[b]} have the same time t = {ts[a]:.9g} "
            "(column 't'); expected each snapshot at its own time (a snapshot written twice?)"
        )
    # a fingerprint per snapshot (rows sorted by id), then an exact comparison of candidates
    pos = list(_axes(dim))
    vel = [f"v{a}" for a in pos]
    names = pos[:2] + vel[:2] + pos[2:] + vel[2:]  # 2D: x, y, vx, vy
    cols = [P[c].to_numpy() for c in names]
    noun = "disk" if dim == 2 else "sphere"
    w = 1.0 + (P["id"].to_numpy() % 101) / 101.0
    mix = cols[0] + 1.3 * cols[1] + 1.7 * cols[2] + 2.3 * cols[3]
    for c, coef in zip(cols[4:], (2.9, 3.1), strict=False):
        mix = mix + coef * c
    key = np.add.reduceat(mix * w, start)
    n = np.diff(poff)
    order = np.lexsort((key, n))
    cand = np.flatnonzero((key[order][1:] == key[order][:-1]) & (n[order][1:] == n[order][:-1]))
    ids = P["id"].to_numpy()
    for k in cand:
        a, b = sorted((int(order[k]), int(order[k + 1])))
        ra, rb = slice(poff[a], poff[a + 1]), slice(poff[b], poff[b + 1])
        moving = any(np.any(P[c].to_numpy()[ra] != 0) for c in vel)
        if (
            moving
            and np.array_equal(ids[ra], ids[rb])
            and all(np.array_equal(c[ra], c[rb]) for c in cols)
        ):
            raise RunDirError(
                f"{fp}: snapshot {snap[b]} (t = {ts[b]:.9g}) repeats snapshot {snap[a]} (t = "
                f"{ts[a]:.9g}): the same ids, positions {', '.join(pos)} and velocities "
                f"{', '.join(vel)}, not all zero; expected moving {noun}s to have moved (a "
                "snapshot written twice would be averaged twice)"
            )
    return ts


def _check_duplicate_contacts(C, rows, n_rows, fc) -> None:
    """Each contact once per snapshot: no pair (p, q) twice, nor as (p, q) and (q, p)."""
    lo = np.minimum(rows["p"], rows["q"]).astype(np.int64)
    hi = np.maximum(rows["p"], rows["q"]).astype(np.int64)
    key = np.sort(lo * n_rows + hi)  # rows are unique across snapshots
    dup = key[1:] == key[:-1]
    if dup.any():
        k = int(key[1:][dup][0])
        i = int(np.flatnonzero(lo * n_rows + hi == k)[0])
        raise RunDirError(
            f"{fc}: contact {C['p'].iat[i]}-{C['q'].iat[i]} appears {int((key == k).sum())} "
            f"times in snapshot {C['snapshot'].iat[i]} (as p, q or q, p); expected each "
            "contact once per snapshot"
        )


def read_run(run_dir, dimensions=(schema.DIMENSION_DEFAULT,), snapshots=None) -> Run:
    """Read ``run_dir`` and validate it against :mod:`granflow.schema`; see the module doc.

    ``dimensions``: the dimensions the caller handles (default 2D only: a 3D run raises
    :class:`RunDirError` unless 3 is among them, so that a reader written for disks never
    averages spheres as disks). ``snapshots``: read and validate only these snapshot labels
    (None: all; a reader streaming a large run by snapshot chunks, :mod:`granflow.cg.stream`)."""
    path = Path(run_dir)
    params = read_params(path)
    dim = dimension(params)
    fj = path / schema.RUN_JSON
    if dim not in dimensions:
        raise RunDirError(
            f"{fj}: key {schema.DIMENSION_KEY!r} = {dim}: a {dim}D run, but this reader handles "
            f"dimension {' or '.join(map(str, dimensions))} only (expected a "
            f"{' or '.join(map(str, dimensions))}D run directory)"
        )
    fp = path / schema.PARTICLES
    fc = path / schema.CONTACTS
    P = _read_table(path, schema.PARTICLES, dim, snapshots)
    C = _read_table(path, schema.CONTACTS, dim, snapshots)
    if len(P) == 0:
        raise _no_rows(fp)
    _check_finite(P, fp, schema.PARTICLE_COLUMNS_BY_DIMENSION[dim])
    _check_finite(C, fc, schema.CONTACT_REQUIRED_BY_DIMENSION[dim])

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
    periods = {"x": float(params["L_x"])}
    if dim == 3:
        periods["z"] = float(params["L_z"])
    _check_periods(P, poff, periods, fp, fj)
    t = _check_snapshots(P, poff, fp, dim)
    _check_walls(P, poff, fp)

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
    _check_duplicate_contacts(C, rows, len(P), fc)
    _check_branches(C, P, rows, periods, fc)
    _check_far_contacts(C, P, rows, fp, fc, dim)
    _check_force_sign(C, fc, dim)
    cstart = np.searchsorted(csnap, snapshots, side="left")
    coff = np.append(cstart, len(C)).astype(np.int64)

    def arr(df, col, dtype=np.float64):
        return np.ascontiguousarray(df[col].to_numpy(dtype=dtype))

    if dim == 3:
        third = {c: arr(P, c) for c in ("z", "vz", "omega_x", "omega_y", "omega_z")}
        third.update(lz=arr(C, "lz"), fz=arr(C, "fz"))
    else:  # z = 0 (np.zeros: pages untouched until written, no memory of their own)
        third = {c: np.zeros(len(P)) for c in ("z", "vz", "omega_x", "omega_y")}
        third.update(omega_z=arr(P, "omega"), lz=np.zeros(len(C)), fz=np.zeros(len(C)))
    arrays = RunArrays(
        poff=poff,
        kind=arr(P, "kind", np.int64),
        x=arr(P, "x"),
        y=arr(P, "y"),
        vx=arr(P, "vx"),
        vy=arr(P, "vy"),
        radius=arr(P, "radius"),
        mass=arr(P, "mass"),
        coff=coff,
        cp=np.ascontiguousarray(rows["p"]),
        cq=np.ascontiguousarray(rows["q"]),
        fx=arr(C, "fx"),
        fy=arr(C, "fy"),
        lx=arr(C, "lx"),
        ly=arr(C, "ly"),
        **third,
    )
    return Run(path=path, params=params, L_x=float(params["L_x"]), snapshots=snapshots, t=t,
               arrays=arrays, dimension=dim,
               L_z=float(params["L_z"]) if dim == 3 else None,
               energy=_contact_energy(C, fc))  # fmt: skip


def _contact_energy(C: pd.DataFrame, fc: Path) -> ContactEnergy | None:
    """The energy columns of the (snapshot-sorted) contacts: all of them or none."""
    names = tuple(schema.CONTACT_ENERGY_COLUMNS)
    present = [n for n in names if n in C.columns]
    if not present:
        return None
    if len(present) < len(names):
        missing = [n for n in names if n not in C.columns]
        raise RunDirError(
            f"{fc}: energy column(s) {missing} missing while {present} are given (expected "
            f"all of {list(names)} or none)"
        )
    for n in names:
        if str(C[n].dtype) != "float64":
            raise RunDirError(f"{fc}: column {n!r} has dtype {C[n].dtype}, expected float64")
    _check_finite(C, fc, names)
    for n in ("power_n", "power_t", "energy_n", "energy_t"):
        if (C[n].to_numpy() < 0).any():
            raise RunDirError(
                f"{fc}: column {n!r} holds negative values (expected >= 0: a dashpot's "
                "dissipated power or a spring's energy)"
            )
    return ContactEnergy(*(np.ascontiguousarray(C[n].to_numpy()) for n in names))


def _scalar(v) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


def run_parameters(params: dict, reserved) -> dict:
    """Scalar entries of run.json as columns, so that tables of many runs concatenate.

    Top-level scalars keep their name; the scalars of a nested ``parameters`` (or ``params``)
    object keep theirs too unless taken (``V_top``, ``P0``, ... of granflow's simulator); other
    nested scalars are named by their dotted path (``steady_state.t``); lists are left out. A
    ``parameters`` entry equal to the top-level one of the same name is not repeated. A
    name already used by the table gets the prefix ``run_``.
    """
    out = {}

    def put(name, v):
        if name in reserved:
            name = f"run_{name}"
        out.setdefault(name, v)

    def walk(prefix, d):
        for k, v in d.items():
            if _scalar(v):
                put(f"{prefix}{k}", v)
            elif isinstance(v, dict):
                walk(f"{prefix}{k}.", v)

    for k, v in params.items():
        if _scalar(v):
            put(k, v)
    for k, v in params.items():
        if not isinstance(v, dict):
            continue
        if k in ("parameters", "params"):
            for kk, vv in v.items():
                if _scalar(vv) and not (kk in out and out[kk] == vv):
                    put(kk if kk not in out and kk not in reserved else f"{k}.{kk}", vv)
                elif isinstance(vv, dict):
                    walk(f"{k}.{kk}.", vv)
        else:
            walk(f"{k}.", v)
    return out


def with_run_parameters(df: pd.DataFrame, params: dict) -> pd.DataFrame:
    """``df`` with the scalar run parameters (:func:`run_parameters`) as constant columns,
    added in one step (column by column, pandas warns of a fragmented frame)."""
    cols = run_parameters(params, set(df.columns))
    if not cols:
        return df
    extra = pd.DataFrame({k: [v] * len(df) for k, v in cols.items()}, index=df.index)
    return pd.concat([df, extra], axis=1)
