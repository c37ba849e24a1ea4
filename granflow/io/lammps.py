r"""``granflow import lammps``: a LAMMPS (or LIGGGHTS) run as a run directory of the contract.

Input: a ``dump custom`` per-atom dump and a ``dump local`` per-contact dump (one file with many
snapshots, or one file per snapshot; plain or ``.gz``), matched by timestep. Output: a run
directory of :mod:`granflow.schema` (``run.json``, ``particles.parquet``, ``contacts.parquet``)
that ``granflow average`` and ``granflow layering`` read unchanged.

**Per atom** the columns are found by the names of the ``ITEM: ATOMS`` header: ``id type``,
the position ``x y`` (or unwrapped ``xu yu``, or scaled ``xs ys``), ``vx vy omegaz``, ``radius``
(or ``diameter``) and ``mass``. A ``z`` column (``zu``, ``zs``) must hold one value in a
snapshot (a 2D run); the box must be orthogonal and periodic in x (``ITEM: BOX BOUNDS pp ..``),
with the same x extent ``L_x = xhi - xlo`` in every snapshot. Positions are
written as ``x - xlo`` wrapped into ``[0, L_x)`` and ``y`` as dumped. Atom types become kinds by
``kinds`` (``{type: "bottom" | "top" | "flowing"}``); every other type is flowing. The mapping is
checked (:func:`_check_kinds`): every type it names must occur in the dump; a wall type may not
hold more than half of the atoms of a snapshot, nor atoms that never move together
(:data:`RIGID_SPREAD`; the flowing type named as a wall); every
snapshot needs bottom and top wall atoms unless ``no_walls`` (``--no-walls``); and no flowing
atom may lie below the lowest bottom-wall atom or above the highest top-wall atom by more than
the largest radius (walls swapped, a wall type left flowing).

**Per contact** the eight contract names ``p q dx dy fnx fny ftx fty`` are mapped to columns of
the ``ITEM: ENTRIES`` header by ``pair_columns`` (``{name: header}``); without it the first
eight columns are taken in that order, which is the recipe of the docs::

    compute pl all pair/local dx dy fx fy p1 p2 cutoff radius
    compute pp all property/local patom1 patom2 cutoff radius
    dump d2 all local N pairs.dump c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4] c_pl[5] c_pl[6]

LAMMPS conventions (``doc/src/compute_pair_local.rst`` and ``PairGranular::single``): ``fx fy``
of ``pair/local`` is the *normal* force on atom i = ``patom1`` by j = ``patom2`` (damping
included), ``p1 p2`` the tangential force on i, ``dx dy`` = x_i - x_j. The contract's contact is
``p`` = i, ``q`` = j, ``(fx, fy)`` = normal + tangential (the force ON p BY q) and the branch
``(lx, ly) = x_q - x_p`` is recomputed from the dumped positions (minimum image in x), so it
agrees with ``particles.parquet`` to the last digit; ``dx dy``, when mapped, must equal
x_p - x_q of the positions, or its negative (LAMMPS before 12 Jun 2025 chose their sign by atom
ids), within 10⁻³ (r_p + r_q). The force columns are checked on quantities the mapping cannot
fool: with ``ftx fty`` mapped, the normal force must lie along the branch of the positions and
the tangential force across it (:data:`ANGLE_TOL`); ``fnx fny`` must not be the branch itself;
and the force must push p away from q for :data:`REPULSIVE_MIN` of the overlapping pairs
(r_p + r_q - |l| > 0, a compressed contact repels; and :data:`REPULSIVE_MIN_SNAPSHOT` in each
snapshot of at least :data:`REPULSIVE_SNAPSHOT_N` of them), which a flipped sign, swapped p and
q or swapped x and y fail. ``ftx fty`` may be left unmapped (total force in ``fnx fny``, as LIGGGHTS
``pair/gran/local ... force`` gives it); ``dx dy`` may be left unmapped. Rows whose force is
exactly zero (pairs within the cutoff but out of contact) are dropped. ``fn`` (repulsive
positive), ``ft`` (along t = (-n_y, n_x), n from p to q) and ``overlap = r_p + r_q - |l|`` are
computed from the total force and the branch. A contact whose disks are farther apart than
(1 + 10⁻³)(r_p + r_q) is refused (it would cross a periodic y boundary, which the contract does
not know: walls in y are made of particles).

**3D runs** (spheres, the 3D contract of :mod:`granflow.schema`): the run is 3D when a z column
(``z``, ``zu`` or ``zs``) varies in the first atoms snapshot, or with ``dimension=3``
(``--dimension 3``, which then requires such a column; ``--dimension 2`` refuses a varying z).
Per atom also ``z`` (``zu``, ``zs``), ``vz``, ``omegax omegay omegaz`` and ``mass`` or
``density`` (mass = density 4/3 pi r^3); the box must be periodic in x and z
(``ITEM: BOX BOUNDS pp .. pp``) with the same extents in every snapshot, ``L_z = zhi - zlo``;
z is written as ``z - zlo`` wrapped into ``[0, L_z)``. Per contact the eleven names
:data:`PAIR_NAMES_3D` ``p q dx dy dz fnx fny fnz ftx fty ftz``, by default the first eleven
columns, the 3D recipe::

    compute pl all pair/local dx dy dz fx fy fz p1 p2 p3 cutoff radius
    compute pp all property/local patom1 patom2 cutoff radius
    dump d2 all local N pairs.dump c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4] &
         c_pl[5] c_pl[6] c_pl[7] c_pl[8] c_pl[9]

``PairGranular::single`` returns in its svector ``p1 p2 p3`` the tangential force on i (the
``fs`` that ``compute`` adds to f[i] with the normal force), ``p4`` its magnitude, ``p5..p8``
the rolling "force" (it exerts only torques), ``p9`` the twisting torque and ``p10..p12`` the
x_i - x_j it used; ``fx fy fz`` of ``pair/local`` is the normal force on i along ``dx dy dz``.
The 2D rules apply with the z components: the branch ``(lx, ly, lz) = x_q - x_p`` from the
positions, minimum image in x and z; ``dx dy dz`` equal to minus it or it; the normal force
along the branch, the tangential one across it; the force pushing p away from q. ``fn = -f . n``
(n = l / |l|), ``(ftx, fty, ftz) = f + fn n`` and ``ft = |(ftx, fty, ftz)|``. A 3D run.json
states ``dimension`` 3 and ``L_z`` (and ``zlo``, ``zhi`` in ``box``); a 2D one is as before.

**LIGGGHTS** ``compute ID all pair/gran/local KEYWORDS`` (dumped by ``dump local ... c_ID[1]
c_ID[2] ...``) writes its columns in the fixed order of :data:`LIGGGHTS_LAYOUT` whatever the
order of the keywords: ``pos`` (x_i, x_j), ``vel``, ``id`` (i, j, a periodic flag), ``force``
(the total force on i: LIGGGHTS adds it to f[i]), ``force_normal`` and ``force_tangential``
(its parts along and across x_j - x_i), ``torque``, ``history``, ``contactArea``, ``delta``,
``heatFlux``; without keywords :data:`LIGGGHTS_DEFAULT`. ``liggghts_pairs="ID KEYWORDS"``
(``--liggghts-pairs``) maps it: p, q the two ids, the force ``force_normal`` +
``force_tangential`` when both are there, else ``force`` (in 2D and 3D). LIGGGHTS atoms dumps
use the LAMMPS names. Mesh walls (``fix wall/gran``) are not particles: the contract's walls
are particles of the wall types.

Memory: both dumps are streamed snapshot by snapshot into Parquet row groups of at most
:data:`ROWS_PER_GROUP` rows. The run directory is built in a temporary directory next to the
target and renamed onto it at the end, so a failed import leaves nothing behind; an existing
non-empty target is refused before anything is read.

The time step (``dt`` or the log's ``timestep``) must lie in :data:`DT_RANGE`.

Every bad input raises :class:`LammpsImportError` (or :class:`~granflow.io.dump.DumpError` for a
malformed dump) naming the file, the line or timestep and what was expected.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from granflow import schema
from granflow._io import atomic_path, write_json_atomic
from granflow.config import TIME_STEP_BOUNDS
from granflow.io.dump import (
    InteropError,
    TruncatedSnapshot,
    expand_paths,
    file_size,
    snapshots,
)


class LammpsImportError(InteropError):
    """A LAMMPS run that cannot be turned into a run directory (see the module doc)."""


KIND_NAMES = {
    "flowing": schema.KIND_FLOWING,
    "bottom": schema.KIND_BOTTOM_WALL,
    "top": schema.KIND_TOP_WALL,
}
#: contract names of the per-contact columns, in the recipe's column order
PAIR_NAMES = ("p", "q", "dx", "dy", "fnx", "fny", "ftx", "fty")
PAIR_REQUIRED = ("p", "q", "fnx", "fny")
#: the same of a 3D run, in the 3D recipe's column order
PAIR_NAMES_3D = ("p", "q", "dx", "dy", "dz", "fnx", "fny", "fnz", "ftx", "fty", "ftz")
PAIR_REQUIRED_3D = ("p", "q", "fnx", "fny", "fnz")
PAIR_NAMES_BY_DIMENSION = {2: PAIR_NAMES, 3: PAIR_NAMES_3D}
PAIR_REQUIRED_BY_DIMENSION = {2: PAIR_REQUIRED, 3: PAIR_REQUIRED_3D}
#: the vectors of the per-contact columns: name -> its components' names in 2D and 3D
PAIR_VECTORS = {v: (f"{v}x", f"{v}y", f"{v}z") for v in ("d", "fn", "ft")}
#: LIGGGHTS ``compute pair/gran/local``: its keywords in the fixed order of its columns, each
#: with its number of columns (``history``: the pair style's, after every column used here)
LIGGGHTS_LAYOUT = (("pos", 6), ("vel", 6), ("id", 3), ("force", 3), ("force_normal", 3),
                   ("force_tangential", 3), ("torque", 3), ("history", None),
                   ("contactArea", 1), ("delta", 1), ("heatFlux", 1))  # fmt: skip
#: its columns without keywords
LIGGGHTS_DEFAULT = ("pos", "vel", "id", "force", "torque", "history", "contactArea")
#: largest Parquet row group (rows) buffered before it is written
ROWS_PER_GROUP = 65_536
#: accepted mismatch of (dx, dy) of the pairs dump vs the positions, in units of r_p + r_q
DX_TOL = 1e-3
#: largest accepted sine of the angle between the normal force and the branch (and the cosine
#: between the tangential force and the branch): 0.05 rad, 500 times the rounding of the
#: fixture's 6-digit dumps (measured at most 1e-4)
ANGLE_TOL = 0.05
#: least fraction of the overlapping contacts whose force pushes p away from q (measured: 99.8 %
#: of the LAMMPS fixture, 87 % of granflow's quick V_top = 100 run; a mapping with x and y of a
#: total force swapped gives about 50 %, a flipped sign or p and q swapped about 0-13 %)
REPULSIVE_MIN = 0.6
#: and per snapshot with at least REPULSIVE_SNAPSHOT_N overlapping contacts, at least this
#: fraction (a sign flipped in some snapshots only; with 30 % attractive contacts, a snapshot of
#: 30 falls below 1/3 with a probability of about 1e-6)
REPULSIVE_MIN_SNAPSHOT = 1 / 3
REPULSIVE_SNAPSHOT_N = 30
#: a wall type whose velocity spread (sqrt(var vx + var vy) over its atoms) is above this
#: fraction of the flowing atoms' spread in every snapshot is refused: wall atoms move together
#: (frozen, driven or rigid; a wall of tethered grains vibrates far less than the flow)
RIGID_SPREAD = 0.5
#: accepted time steps (granflow.config.TIME_STEP_BOUNDS, shared with export)
DT_RANGE = TIME_STEP_BOUNDS
_INT32_MAX = 2**31 - 1


# ----------------------------------------------------------------------------- options


def check_dt(dt, what: str) -> float:
    """``dt`` as a float in :data:`DT_RANGE`, else :class:`LammpsImportError` naming ``what``."""
    try:
        if isinstance(dt, bool):
            raise TypeError
        value = float(dt)
    except (TypeError, ValueError):
        raise LammpsImportError(f"{what} {dt!r}: expected a number") from None
    lo, hi = DT_RANGE
    if not (math.isfinite(value) and lo <= value <= hi):
        raise LammpsImportError(
            f"{what} {value!r}: expected a time step in [{lo:g}, {hi:g}] (a positive finite "
            "number; 1 fs in SI units is 1e-15)"
        )
    return value


def parse_kinds(items) -> dict[int, str]:
    """``["2=bottom", "3=top"]`` -> ``{2: "bottom", 3: "top"}`` (``--kind``)."""
    out = {}
    for item in items or ():
        if isinstance(item, tuple):
            t, name = item
        else:
            t, sep, name = str(item).partition("=")
            if not sep:
                raise LammpsImportError(f"--kind {item!r}: expected TYPE=bottom|top|flowing")
        try:
            t = int(str(t).strip())  # not int(2.5) == 2
        except ValueError:
            raise LammpsImportError(
                f"--kind {item!r}: TYPE must be an integer atom type, got {t!r}"
            ) from None
        if name not in KIND_NAMES:
            raise LammpsImportError(
                f"--kind {item!r}: kind {name!r} unknown, expected bottom, top or flowing"
            )
        if t in out and out[t] != name:
            raise LammpsImportError(f"--kind: type {t} given twice ({out[t]} and {name})")
        out[t] = name
    return out


def parse_pair_columns(text) -> dict[str, str] | None:
    """``"p=c_pp[1],q=c_pp[2],..."`` -> ``{"p": "c_pp[1]", ...}`` (``--pair-columns``)."""
    if text is None:
        return None
    if isinstance(text, dict):
        items = list(text.items())
    else:
        items = []
        for part in str(text).split(","):
            name, sep, header = part.strip().partition("=")
            if not sep or not name or not header:
                raise LammpsImportError(
                    f"--pair-columns: {part.strip()!r} is not NAME=HEADER "
                    f"(NAME one of {', '.join(PAIR_NAMES)})"
                )
            items.append((name.strip(), header.strip()))
    out = {}
    for name, header in items:
        if name not in PAIR_NAMES_3D:
            raise LammpsImportError(
                f"--pair-columns: name {name!r} unknown, expected one of {', '.join(PAIR_NAMES)} "
                "(3D: and dz, fnz, ftz)"
            )
        if name in out:
            raise LammpsImportError(f"--pair-columns: name {name!r} given twice")
        out[name] = header
    seen = {}
    for name, header in out.items():
        if header in seen:
            raise LammpsImportError(
                f"--pair-columns: column {header!r} given for both {seen[header]} and {name}; "
                "expected one column per name"
            )
        seen[header] = name
    missing = [n for n in PAIR_REQUIRED if n not in out]
    if missing:
        raise LammpsImportError(
            f"--pair-columns: {', '.join(missing)} missing (required: {', '.join(PAIR_REQUIRED)})"
        )
    if ("ftx" in out) != ("fty" in out) or ("dx" in out) != ("dy" in out):
        raise LammpsImportError("--pair-columns: give ftx with fty and dx with dy")
    return out


def check_pair_names(mapping: dict, dim: int, what="--pair-columns") -> dict:
    """The contract names of ``mapping`` against the run's dimension: the required ones
    (:data:`PAIR_REQUIRED_BY_DIMENSION`) present, a vector's components all or none, no z
    component in 2D."""
    names = PAIR_NAMES_BY_DIMENSION[dim]
    extra = [n for n in mapping if n not in names]
    if extra:
        raise LammpsImportError(
            f"{what}: {', '.join(extra)} given for a 2D run (the atoms dump's z is one value); "
            f"expected names among {', '.join(names)}"
        )
    missing = [n for n in PAIR_REQUIRED_BY_DIMENSION[dim] if n not in mapping]
    if missing:
        raise LammpsImportError(
            f"{what}: {', '.join(missing)} missing for a {dim}D run (required: "
            f"{', '.join(PAIR_REQUIRED_BY_DIMENSION[dim])})"
        )
    for comps in PAIR_VECTORS.values():
        given = [c in mapping for c in comps[:dim]]
        if any(given) and not all(given):
            raise LammpsImportError(
                f"{what}: give {', '.join(comps[:dim])} together (a {dim}D run; given: "
                f"{', '.join(c for c in comps[:dim] if c in mapping)})"
            )
    return mapping


def parse_liggghts(text) -> tuple[str, tuple] | None:
    """``"cpgl id force force_normal force_tangential"`` (``--liggghts-pairs``: the ID and the
    keywords of a LIGGGHTS ``compute ID all pair/gran/local KEYWORDS``) -> ``(ID, keywords)``."""
    if text is None:
        return None
    words = str(text).replace(",", " ").split()
    if not words:
        raise LammpsImportError("--liggghts-pairs: expected 'COMPUTE_ID [KEYWORD ...]'")
    known = [k for k, _ in LIGGGHTS_LAYOUT]
    bad = [w for w in words[1:] if w not in known]
    if bad:
        raise LammpsImportError(
            f"--liggghts-pairs {text!r}: keyword {bad[0]!r} unknown, expected keywords of "
            f"compute pair/gran/local ({', '.join(known)})"
        )
    keywords = tuple(words[1:]) or LIGGGHTS_DEFAULT
    for need, why in (("id", "the ids of the atoms in contact"), ("force", "the force on i")):
        if need not in keywords:
            raise LammpsImportError(
                f"--liggghts-pairs {text!r}: keyword {need!r} missing (expected it for {why}; "
                f"keywords given: {' '.join(keywords)})"
            )
    return words[0], keywords


def liggghts_pair_columns(spec: tuple[str, tuple], dim: int) -> dict:
    """The ``{name: header}`` mapping of a LIGGGHTS ``compute ID all pair/gran/local
    KEYWORDS`` dumped by ``dump local ... c_ID[1] c_ID[2] ...``: its columns lie in the fixed
    order of :data:`LIGGGHTS_LAYOUT` whatever the keywords' order. ``id`` gives p = i and
    q = j; ``force`` the total force on i (LIGGGHTS adds it to f[i]); with ``force_normal`` and
    ``force_tangential`` both, those (the force on i along and across x_j - x_i) instead."""
    cid, keywords = spec
    start, k = {}, 1
    for name, width in LIGGGHTS_LAYOUT:
        if name in keywords:
            start[name] = k
            if width is None:  # history: nothing used lies after it
                break
            k += width
    axes = "xyz"[:dim]

    def col(name, i):
        return f"c_{cid}[{start[name] + i}]"

    out = {"p": col("id", 0), "q": col("id", 1)}
    if "force_normal" in start and "force_tangential" in start:
        out.update({f"fn{a}": col("force_normal", i) for i, a in enumerate(axes)})
        out.update({f"ft{a}": col("force_tangential", i) for i, a in enumerate(axes)})
    else:
        out.update({f"fn{a}": col("force", i) for i, a in enumerate(axes)})
    return out


_TIMESTEP_CMD = re.compile(r"^\s*timestep\s+(\S+)")


def dt_from_log(path) -> float:
    """The time step of a LAMMPS log: the value of its ``timestep`` command(s)."""
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise LammpsImportError(f"--log {path}: cannot read ({exc})") from None
    values = {}
    for n, line in enumerate(text.splitlines(), 1):
        m = _TIMESTEP_CMD.match(line)
        if m:
            try:
                values.setdefault(float(m.group(1)), n)
            except ValueError:
                continue  # an unexpanded ${dt}: LAMMPS echoes the expanded line as well
    if not values:
        raise LammpsImportError(
            f"--log {path}: no 'timestep VALUE' command found (expected a LAMMPS log; or give --dt)"
        )
    if len(values) > 1:
        where = ", ".join(f"{v:g} (line {n})" for v, n in values.items())
        raise LammpsImportError(
            f"--log {path}: several time steps ({where}); give the production's with --dt"
        )
    ((dt, line),) = values.items()
    return check_dt(dt, f"--log {path}: line {line}: timestep")


# ----------------------------------------------------------------------------- snapshots


def _pick(snap, names, what, why=None):
    for n in names:
        if n in snap.columns:
            return n
    raise LammpsImportError(
        f"{snap.path}: line {snap.line - 1} (timestep {snap.timestep}): column {what} missing "
        f"from 'ITEM: ATOMS' (expected one of {', '.join(names)}; columns present: "
        f"{' '.join(snap.columns)})" + ("" if why is None else f"; {why}")
    )


def _first(mask: np.ndarray):
    """Index of the first True of ``mask``, or None."""
    idx = np.flatnonzero(mask)
    return int(idx[0]) if len(idx) else None


def _as_ids(a: np.ndarray, where: str, col: str) -> np.ndarray:
    r = np.rint(a)
    bad = (r != a) | (r < 0) | (r > _INT32_MAX)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise LammpsImportError(
            f"{where(i)}: column {col!r} holds {float(a[i])!r}, expected a non-negative integer id "
            f"below 2^31"
        )
    return r.astype(np.int64)


_Z_NAMES = ("z", "zu", "zs")


def _z_varies(snap):
    """``(column, row)`` of the first atom whose z differs from the first atom's, or None."""
    for cz in _Z_NAMES:
        if cz in snap.columns:
            z = snap.column(cz)
            if len(z) and (z != z[0]).any():
                return cz, int(np.flatnonzero(z != z[0])[0])
    return None


def _dimension(snap, dimension) -> int:
    """The dimension of the run from its first atoms snapshot: 3 when a z column varies, else 2;
    ``dimension`` (``--dimension``) 2 or 3 states it (a 3D run whose first snapshot is flat in
    z; :func:`_check_z_varied` refuses one flat in every snapshot)."""
    if dimension is None:
        return 3 if _z_varies(snap) else 2
    if dimension not in (2, 3) or isinstance(dimension, bool):
        raise LammpsImportError(f"--dimension {dimension!r}: expected 2 or 3")
    return int(dimension)


def _check_z_varied(varied: bool, apaths) -> None:
    """A 3D run (``--dimension 3``) whose z is one value in every snapshot is a 2D run."""
    if not varied:
        raise LammpsImportError(
            f"{', '.join(map(str, apaths))}: --dimension 3 but column z holds one value for "
            "all atoms in every snapshot; expected the z positions of a 3D run (a 2D run: "
            "drop --dimension 3)"
        )


def _why_3d(snap) -> str:
    """Why a snapshot's run was taken as 3D, for messages."""
    zv = _z_varies(snap)
    if zv is None:
        return "a 3D run (--dimension 3)"
    cz, i = zv
    z = snap.column(cz)
    return (
        f"a 3D run: column {cz!r} is {float(z[i])!r} at line {snap.line + i} where the first atom "
        f"has {float(z[0])!r}"
    )


class _Box:
    """Facts of the first atoms snapshot every later one must share: periodic in x (and in z in
    3D) with the same extents."""

    def __init__(self, snap, dim=2):
        self.flags = snap.flags
        self.dim = dim
        self.xlo, self.xhi = snap.box[0]
        self.L_x = float(self.xhi - self.xlo)
        self.zlo, self.zhi = snap.box[2]
        self.L_z = float(self.zhi - self.zlo) if dim == 3 else None
        if snap.flags[0] != "pp":
            raise LammpsImportError(
                f"{snap.path}: line {snap.start} (timestep {snap.timestep}): box boundary in x "
                f"is {snap.flags[0]!r}, expected periodic 'pp' "
                f"(ITEM: BOX BOUNDS {' '.join(snap.flags)})"
            )
        if not self.L_x > 0:
            raise LammpsImportError(
                f"{snap.path}: timestep {snap.timestep}: box x extent {self.L_x}"
            )
        if dim == 3 and snap.flags[2] != "pp":
            raise LammpsImportError(
                f"{snap.path}: line {snap.start} (timestep {snap.timestep}): box boundary in z "
                f"is {snap.flags[2]!r}, expected periodic 'pp' in {_why_3d(snap)} (ITEM: BOX "
                f"BOUNDS {' '.join(snap.flags)}; the 3D contract is periodic in x and z)"
            )
        if dim == 3 and not self.L_z > 0:
            raise LammpsImportError(
                f"{snap.path}: timestep {snap.timestep}: box z extent {self.L_z}, expected > 0"
            )

    def check(self, snap):
        L = float(snap.box[0, 1] - snap.box[0, 0])
        if snap.flags[0] != "pp" or abs(L - self.L_x) > 1e-12 * self.L_x:
            raise LammpsImportError(
                f"{snap.path}: line {snap.start} (timestep {snap.timestep}): box x is "
                f"{snap.flags[0]} with extent {L!r}, expected periodic with L_x = {self.L_x!r} "
                "as in the first snapshot"
            )
        if self.dim == 3:
            L = float(snap.box[2, 1] - snap.box[2, 0])
            if snap.flags[2] != "pp" or abs(L - self.L_z) > 1e-12 * self.L_z:
                raise LammpsImportError(
                    f"{snap.path}: line {snap.start} (timestep {snap.timestep}): box z is "
                    f"{snap.flags[2]} with extent {L!r}, expected periodic with L_z = "
                    f"{self.L_z!r} as in the first snapshot"
                )


def _wrap(a: np.ndarray, L: float) -> np.ndarray:
    """``a`` wrapped into [0, L)."""
    a = np.mod(a, L)
    a[a >= L] = 0.0  # np.mod of a tiny negative number rounds to L
    return a


class _Particles:
    """One atoms snapshot in contract columns (sorted by id), of the box's dimension."""

    def __init__(self, snap, box: _Box, kinds: dict[int, str]):
        def where(i):
            return snap.where(i)

        dim = box.dim
        why = None if dim == 2 else _why_3d(snap)
        cx = _pick(snap, ("x", "xu", "xs"), "x")
        cy = _pick(snap, ("y", "yu", "ys"), "y")
        cr = _pick(snap, ("radius", "diameter"), "radius")
        if dim == 2:
            cols = {n: _pick(snap, (n,), n) for n in ("id", "type", "vx", "vy", "omegaz", "mass")}
            self.mapping = {"id": cols["id"], "type": cols["type"], "x": cx, "y": cy,
                            "vx": cols["vx"], "vy": cols["vy"], "omega": cols["omegaz"],
                            "radius": cr, "mass": cols["mass"]}  # fmt: skip
        else:
            names = ("id", "type", "vx", "vy", "vz", "omegax", "omegay", "omegaz")
            cols = {n: _pick(snap, (n,), n, why) for n in names}
            cols["mass"] = _pick(snap, ("mass", "density"), "mass", why)
            cz = _pick(snap, _Z_NAMES, "z", why)
            self.mapping = {"id": cols["id"], "type": cols["type"], "x": cx, "y": cy, "z": cz,
                            "vx": cols["vx"], "vy": cols["vy"], "vz": cols["vz"],
                            "omega_x": cols["omegax"], "omega_y": cols["omegay"],
                            "omega_z": cols["omegaz"], "radius": cr,
                            "mass": cols["mass"]}  # fmt: skip
        zv = _z_varies(snap) if dim == 2 else None
        if zv is not None:
            cz, i = zv
            z = snap.column(cz)
            raise LammpsImportError(
                f"{where(i)}: column {cz!r} is {float(z[i])!r} where the first atom "
                f"has {float(z[0])!r}: a 3D run (expected one z value in a snapshot of "
                "a 2D run; the dimension is that of the first snapshot's z, or --dimension)"
            )
        for c in self.mapping.values():
            a = snap.column(c)
            bad = ~np.isfinite(a)
            if bad.any():
                raise LammpsImportError(
                    f"{where(int(np.flatnonzero(bad)[0]))}: column {c!r} is not finite"
                )
        ids = _as_ids(snap.column(cols["id"]), where, cols["id"])
        order = np.argsort(ids, kind="stable")
        ids = ids[order]
        dup = np.flatnonzero(ids[1:] == ids[:-1])
        if len(dup):
            raise LammpsImportError(
                f"{where(int(order[dup[0] + 1]))}: atom id {ids[dup[0]]} appears twice in the "
                "snapshot (expected unique ids)"
            )
        types = _as_ids(snap.column(cols["type"]), where, cols["type"])[order]
        kind = np.zeros(len(ids), np.int8)
        for t, name in kinds.items():
            kind[types == t] = KIND_NAMES[name]
        if not (kind == schema.KIND_FLOWING).any():
            raise LammpsImportError(
                f"{snap.path}: timestep {snap.timestep}: no flowing atom (every type is a wall "
                f"by --kind {kinds}); expected flowing atoms"
            )
        x = snap.column(cx)[order]
        y = snap.column(cy)[order]
        if cx == "xs":
            x = x * box.L_x
        else:
            x = x - box.xlo
        if cy == "ys":
            ylo, yhi = snap.box[1]
            y = ylo + y * (yhi - ylo)
        x = _wrap(x, box.L_x)
        r = snap.column(cr)[order]
        if cr == "diameter":
            r = 0.5 * r
        m = snap.column(cols["mass"])[order]
        for name, a in ((cr, r), (cols["mass"], m)):
            if (a <= 0).any():
                i = int(order[np.flatnonzero(a <= 0)[0]])
                raise LammpsImportError(f"{where(i)}: column {name!r} is not positive")
        mass = m if cols["mass"] == "mass" else m * (4.0 / 3.0 * np.pi) * r**3  # density
        self.snap = snap
        self.ids = ids
        self.types = types
        self.kind = kind
        self.x, self.y, self.r = x, y, r

        def column(name):
            return snap.column(cols[name])[order]

        self.cols = {"id": ids.astype(np.int32), "kind": kind, "x": x, "y": y}
        if dim == 2:
            self.cols.update(vx=column("vx"), vy=column("vy"), omega=column("omegaz"))
        else:
            z = snap.column(cz)[order]
            z = _wrap(z * box.L_z if cz == "zs" else z - box.zlo, box.L_z)
            self.z = z
            self.cols.update(z=z, vx=column("vx"), vy=column("vy"), vz=column("vz"),
                             omega_x=column("omegax"), omega_y=column("omegay"),
                             omega_z=column("omegaz"))  # fmt: skip
        self.cols.update(radius=r, mass=mass)


def _present(types) -> str:
    t, n = np.unique(types, return_counts=True)
    return ", ".join(f"{a} ({b} atoms)" for a, b in zip(t.tolist(), n.tolist(), strict=True))


def _check_kinds(parts: _Particles, kinds: dict[int, str], no_walls: bool, rigid: dict) -> None:
    """The --kind mapping against one snapshot: no wall kind holding most of the atoms (the
    flowing type named as a wall), a bottom and a top wall unless ``no_walls``, and no flowing
    atom below the lowest bottom-wall atom or above the highest top-wall atom by more than the
    largest radius (wall types swapped, or a wall type left flowing). ``rigid`` collects, per wall
    type, None once its atoms moved together (:data:`RIGID_SPREAD`) in a snapshot, else the
    first snapshot's velocity spreads."""
    snap, kind, y = parts.snap, parts.kind, parts.y
    here = f"{snap.path}: timestep {snap.timestep}"
    given = {name: [t for t, k in kinds.items() if k == name] for name in ("bottom", "top")}
    for name, ts in given.items():
        for t in ts:
            n = int((parts.types == t).sum())
            if n > len(kind) / 2:
                raise LammpsImportError(
                    f"{here}: --kind {t}={name}: type {t} holds {n} of the {len(kind)} atoms, "
                    f"more than half; expected wall types to be the minority of a shear cell "
                    f"(types present: {_present(parts.types)}): is {t} the flowing type?"
                )
    present = {name: bool((kind == KIND_NAMES[name]).any()) for name in ("bottom", "top")}
    missing = [name for name, ok in present.items() if not ok]
    if missing and not no_walls:
        said = "; ".join(
            f"--kind {', '.join(f'{t}={n}' for t in given[n])}: no atom of type "
            f"{' or '.join(map(str, given[n]))}" if given[n] else f"no --kind TYPE={n} given"
            for n in missing
        )  # fmt: skip
        raise LammpsImportError(
            f"{here}: no {' and no '.join(missing)} wall atoms ({said}; types present: "
            f"{_present(parts.types)}); expected the wall types named with --kind TYPE=bottom "
            "--kind TYPE=top (wall grains imported as flowing change the solid fraction and "
            "the stresses), or --no-walls for a run without walls"
        )
    tol = float(parts.r.max())
    flowing = kind == schema.KIND_FLOWING
    vel = [parts.cols[c] for c in ("vx", "vy", "vz") if c in parts.cols]
    spread_f = math.sqrt(float(sum(v[flowing].var() for v in vel)))
    for name, ts in given.items():
        for t in ts:
            of_t = parts.types == t
            if of_t.any():
                spread = math.sqrt(float(sum(v[of_t].var() for v in vel)))
                rigid.setdefault(t, (name, spread, spread_f, snap.timestep))
                if spread <= RIGID_SPREAD * spread_f:
                    rigid[t] = None  # moves together in this snapshot: a wall
    for name, sign in (("bottom", 1.0), ("top", -1.0)):
        if not present[name]:
            continue
        edge = sign * float((sign * y[kind == KIND_NAMES[name]]).min())
        out = flowing & (sign * (edge - y) > tol)
        i = _first(out)
        if i is not None:
            raise LammpsImportError(
                f"{here}: atom {parts.ids[i]} (type {parts.types[i]}, flowing) is at y = "
                f"{float(y[i])!r}, {'below the lowest' if sign > 0 else 'above the highest'} "
                f"{name}-wall atom (y = {edge!r}, --kind "
                f"{', '.join(f'{t}={name}' for t in given[name])}) by more than the largest radius "
                f"{tol:g}; expected flowing atoms between the walls: are the --kind types right "
                f"(types present: {_present(parts.types)})?"
            )


def _pair_mapping(snap, pair_columns, dim=2):
    names = PAIR_NAMES_BY_DIMENSION[dim]
    if pair_columns is None:
        if len(snap.columns) < len(names):
            raise LammpsImportError(
                f"{snap.path}: line {snap.line - 1} (timestep {snap.timestep}): 'ITEM: ENTRIES' "
                f"has {len(snap.columns)} columns ({' '.join(snap.columns)}), expected at least "
                f"the {'3D ' if dim == 3 else ''}recipe's {len(names)} ({' '.join(names)}), or "
                "give --pair-columns" + ("" if dim == 2 else f" ({_why_3d_pairs})")
            )
        return dict(zip(names, snap.columns[: len(names)], strict=True))
    for name, header in pair_columns.items():
        if header not in snap.columns:
            raise LammpsImportError(
                f"{snap.path}: line {snap.line - 1} (timestep {snap.timestep}): column "
                f"{header!r} (--pair-columns {name}={header}) missing from 'ITEM: ENTRIES' "
                f"(columns present: {' '.join(snap.columns)})"
            )
    return dict(pair_columns)


#: said of a 3D pairs dump that lacks columns
_why_3d_pairs = "the atoms dump is 3D: its z varies"


def _norm(comps):
    """The length of the vector of components ``comps`` (np.hypot, as in 2D)."""
    out = np.hypot(comps[0], comps[1])
    for c in comps[2:]:
        out = np.hypot(out, c)
    return out


def _dot(a, b):
    """The dot product of two vectors given by their components (summed as in 2D)."""
    out = a[0] * b[0]
    for x, y in zip(a[1:], b[1:], strict=True):
        out = out + x * y
    return out


def _contacts(snap, parts: _Particles, mapping: dict, box: _Box):
    """Contract columns of one pairs snapshot, the number of zero-force rows dropped and the
    overlapping / repulsive counts."""
    dim = box.dim
    axes = "xyz"[:dim]

    def col(name):
        return snap.column(mapping[name]) if name in mapping else None

    fn_cols = [col(f"fn{a}") for a in axes]
    ft_cols = [col(f"ft{a}") for a in axes] if "ftx" in mapping else None
    f = [a + b for a, b in zip(fn_cols, ft_cols, strict=True)] if ft_cols else \
        [a.copy() for a in fn_cols]  # fmt: skip
    allf = fn_cols + (ft_cols or [])
    fnames = [f"fn{a}" for a in axes] + ([f"ft{a}" for a in axes] if ft_cols else [])
    for a, name in zip(allf, fnames, strict=True):
        bad = ~np.isfinite(a)
        if bad.any():
            raise LammpsImportError(
                f"{snap.where(int(np.flatnonzero(bad)[0]))}: column {mapping[name]!r} ({name}) is "
                "not finite"
            )
    keep = np.zeros(len(f[0]), bool)
    for a in allf:
        keep |= a != 0.0
    rows = np.flatnonzero(keep)
    ndrop = len(f[0]) - len(rows)

    def where(i):
        return snap.where(int(rows[i]))

    ip = _as_ids(col("p")[rows], where, mapping["p"])
    iq = _as_ids(col("q")[rows], where, mapping["q"])
    res = {}
    for name, ids in (("p", ip), ("q", iq)):
        k = np.searchsorted(parts.ids, ids)
        kc = np.minimum(k, len(parts.ids) - 1)
        i = _first(parts.ids[kc] != ids)
        if i is not None:
            raise LammpsImportError(
                f"{where(i)}: column {mapping[name]!r} ({name}) names atom id {ids[i]}, unknown in "
                f"the atoms snapshot of timestep {snap.timestep} ({parts.snap.path}); expected "
                "the id of a dumped atom"
            )
        res[name] = kc
    a, b = res["p"], res["q"]
    same = np.flatnonzero(a == b)
    if len(same):
        raise LammpsImportError(
            f"{where(int(same[0]))}: a contact of atom {ip[same[0]]} with itself"
        )
    lo, hi = np.minimum(ip, iq), np.maximum(ip, iq)
    key = lo * (int(parts.ids[-1]) + 1) + hi
    order = np.argsort(key, kind="stable")
    dup = np.flatnonzero(key[order][1:] == key[order][:-1])
    if len(dup):
        i = int(order[dup[0] + 1])
        raise LammpsImportError(
            f"{where(i)}: contact {ip[i]}-{iq[i]} appears twice in the snapshot (expected each "
            "contact once: use 'newton on' or the recipe's computes)"
        )
    lx = parts.x[b] - parts.x[a]
    lx -= box.L_x * np.round(lx / box.L_x)
    ly = parts.y[b] - parts.y[a]
    l = [lx, ly]  # noqa: E741
    if dim == 3:
        lz = parts.z[b] - parts.z[a]
        lz -= box.L_z * np.round(lz / box.L_z)
        l.append(lz)
    rsum = parts.r[a] + parts.r[b]
    f = [c[rows] for c in f]
    dist = _norm(l)
    noun = "disks" if dim == 2 else "spheres"
    far = np.flatnonzero(~(dist <= (1.0 + DX_TOL) * rsum))
    if len(far):
        i = int(far[0])
        raise LammpsImportError(
            f"{where(i)}: contact {ip[i]}-{iq[i]} carries a force but its atoms are "
            f"{float(dist[i])!r} apart, more than r_p + r_q = {float(rsum[i])!r} (expected "
            f"touching {noun}; a contact across a periodic y boundary is not supported: walls "
            "of particles in y)"
        )
    names = {k: f"{k} ({mapping[k]})" for k in mapping}
    if "dx" in mapping:
        # (dx, dy) = x_p - x_q = -l; LAMMPS before 12 Jun 2025 chose the sign by atom ids
        dd = [col(f"d{ax}")[rows] for ax in axes]
        off = np.minimum(_norm([d + c for d, c in zip(dd, l, strict=True)]),
                         _norm([d - c for d, c in zip(dd, l, strict=True)]))  # fmt: skip
        i = _first(~(off <= DX_TOL * rsum))
        if i is not None:
            dcols = ", ".join(names[f"d{ax}"] for ax in axes)
            raise LammpsImportError(
                f"{where(i)}: columns {dcols} = "
                f"({', '.join(repr(float(d[i])) for d in dd)}) but the atoms {ip[i]} and "
                f"{iq[i]} of timestep {snap.timestep} are "
                f"({', '.join(repr(float(-c[i])) for c in l)}) apart (x_p - x_q, minimum image; "
                f"expected ({', '.join(f'd{ax}' for ax in axes)}) equal to it or its negative "
                "within 1e-3 (r_p + r_q)): wrong column or wrong snapshot"
            )
    with np.errstate(invalid="ignore", divide="ignore"):
        n = [c / dist for c in l]
    _check_force_directions(snap, rows, col, names, n, l, rsum, ip, iq, axes)
    fn = -_dot(f, n)
    over = rsum - dist > 0
    first_attractive = _first(over & ~(fn > 0))
    stats = (int(over.sum()), int((over & (fn > 0)).sum()),
             None if first_attractive is None else where(first_attractive))  # fmt: skip
    out = {"p": ip.astype(np.int32), "q": iq.astype(np.int32)}
    out.update({f"f{ax}": c for ax, c in zip(axes, f, strict=True)})
    out.update({f"l{ax}": c for ax, c in zip(axes, l, strict=True)})
    if dim == 2:
        out.update(fn=fn, ft=f[0] * -n[1] + f[1] * n[0], overlap=rsum - dist)
    else:
        ft = [c + fn * nc for c, nc in zip(f, n, strict=True)]  # f + fn n: across the branch
        out.update(fn=fn, ft=_norm(ft), overlap=rsum - dist, ftx=ft[0], fty=ft[1], ftz=ft[2])
    return out, ndrop, stats


def _across(a, n):
    """|a x n| (2D: |a_x n_y - a_y n_x|), the part of ``a`` across the unit vector ``n``."""
    if len(a) == 2:
        return np.abs(a[0] * n[1] - a[1] * n[0])
    return _norm([a[1] * n[2] - a[2] * n[1], a[2] * n[0] - a[0] * n[2], a[0] * n[1] - a[1] * n[0]])


def _check_force_directions(snap, rows, col, names, n, l, rsum, ip, iq, axes) -> None:  # noqa: E741
    """With the normal and tangential forces in separate columns, the normal force must lie
    along the branch and the tangential one across it (:data:`ANGLE_TOL`); the normal force
    must not be the branch itself (a dx, dy column mapped as fnx, fny)."""

    def where(i):
        return snap.where(int(rows[i]))

    fnv = [col(f"fn{ax}")[rows] for ax in axes]
    fncols = ", ".join(names[f"fn{ax}"] for ax in axes)
    if len(rows) and np.all(
        np.minimum(_norm([a + c for a, c in zip(fnv, l, strict=True)]),
                   _norm([a - c for a, c in zip(fnv, l, strict=True)])) <= DX_TOL * rsum
    ):  # fmt: skip
        raise LammpsImportError(
            f"{where(0)}: columns {fncols} equal the branch x_p - x_q of "
            f"every contact of timestep {snap.timestep} (contact {ip[0]}-{iq[0]}: "
            f"({', '.join(repr(float(a[0])) for a in fnv)})): they hold "
            f"{', '.join(f'd{ax}' for ax in axes)}; expected the force on p"
        )
    if "ftx" not in names:
        return
    ftv = [col(f"ft{ax}")[rows] for ax in axes]
    ftcols = ", ".join(names[f"ft{ax}"] for ax in axes)
    p1 = " p1 p2 p3" if len(axes) == 3 else " p1 p2"
    fxyz = " fx fy fz" if len(axes) == 3 else " fx fy"
    for vec, along, what, expect in (
        (fnv, False, "normal", f"along the branch (pair/local{fxyz})"),
        (ftv, True, "tangential", f"across the branch (pair/local{p1})"),
    ):
        size = _norm(vec)
        off = np.abs(_dot(vec, n)) if along else _across(vec, n)
        i = _first(off > ANGLE_TOL * size)
        if i is not None:
            cols = ftcols if along else fncols
            raise LammpsImportError(
                f"{where(i)}: columns {cols}: the {what} force "
                f"({', '.join(repr(float(a[i])) for a in vec)}) of contact {ip[i]}-{iq[i]} is at "
                f"{math.degrees(math.asin(min(1.0, off[i] / size[i]))):.3g} degrees from "
                f"{'across' if along else 'along'} the branch of the atoms' positions; expected "
                f"it {expect} within {math.degrees(ANGLE_TOL):.2g} degrees: wrong or swapped "
                "columns (x and y, or the normal and the tangential force)?"
            )


# ----------------------------------------------------------------------------- writer


class _TableWriter:
    """Parquet file written in row groups of at most ROWS_PER_GROUP buffered rows."""

    def __init__(self, path: Path, columns: dict):
        self.columns = columns
        self.schema = pa.schema([(n, pa.from_numpy_dtype(np.dtype(t))) for n, t in columns.items()])
        self.writer = pq.ParquetWriter(str(path), self.schema)
        self.buf = []
        self.nbuf = 0
        self.rows = 0

    def add(self, cols: dict):
        n = len(next(iter(cols.values())))
        self.buf.append({k: np.asarray(v, dtype=self.columns[k]) for k, v in cols.items()})
        self.nbuf += n
        self.rows += n
        if self.nbuf >= ROWS_PER_GROUP:
            self.flush()

    def flush(self):
        if not self.buf:
            return
        arrays = [pa.array(np.concatenate([b[k] for b in self.buf])) for k in self.columns]
        self.writer.write_table(pa.Table.from_arrays(arrays, schema=self.schema))
        self.buf, self.nbuf = [], 0

    def close(self):
        self.flush()
        self.writer.close()


def _dir_mode() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o777 & ~mask


def _check_target(out: Path):
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise LammpsImportError(
            f"--out {out}: exists and is not an empty directory (expected a new run directory; "
            "nothing was read or written)"
        )


# ----------------------------------------------------------------------------- import


def import_lammps(atoms, pairs, out, kinds=None, dt=None, log=None, pair_columns=None,
                  drop_truncated=False, quiet=True, no_walls=False, dimension=None,
                  liggghts_pairs=None) -> dict:  # fmt: skip
    """Import LAMMPS dumps into the run directory ``out``; returns its run.json as a dict.

    ``atoms`` / ``pairs``: paths (or glob patterns) of the per-atom and per-contact dumps;
    ``kinds``: ``{type: "bottom"|"top"|"flowing"}`` or ``["TYPE=KIND", ...]``; exactly one of
    ``dt`` (time step) and ``log`` (a LAMMPS log whose ``timestep`` command gives it);
    ``pair_columns``: ``{name: header}`` or ``"name=header,..."`` (module doc);
    ``drop_truncated``: drop a truncated last snapshot with a warning instead of refusing it;
    ``no_walls``: accept snapshots without bottom or top wall atoms (refused by default);
    ``dimension``: 2 or 3 (None: 3 when the atoms' z varies in the first snapshot);
    ``liggghts_pairs``: ``"COMPUTE_ID [KEYWORD ...]"`` of a LIGGGHTS ``compute pair/gran/local``
    whose columns the pairs dump holds (:func:`liggghts_pair_columns`; instead of
    ``pair_columns``).
    """
    if isinstance(atoms, str | os.PathLike):
        atoms = [atoms]
    if isinstance(pairs, str | os.PathLike):
        pairs = [pairs]
    kinds = parse_kinds(kinds.items() if isinstance(kinds, dict) else kinds)  # int types
    pair_columns = parse_pair_columns(pair_columns)
    liggghts = parse_liggghts(liggghts_pairs)
    if liggghts is not None and pair_columns is not None:
        raise LammpsImportError("give at most one of --pair-columns and --liggghts-pairs")
    if dimension is not None and (isinstance(dimension, bool) or dimension not in (2, 3)):
        raise LammpsImportError(f"--dimension {dimension!r}: expected 2 or 3")
    if (dt is None) == (log is None):
        raise LammpsImportError("give exactly one of --dt DT and --log LOG (the time step)")
    dt = check_dt(dt, "--dt") if dt is not None else dt_from_log(log)
    out = Path(out)
    _check_target(out)
    apaths = expand_paths(atoms, "atoms dump")
    ppaths = expand_paths(pairs, "--pairs dump")
    if not apaths or not ppaths:
        raise LammpsImportError("no atoms dump or no --pairs dump given")

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        meta = _convert(apaths, ppaths, tmp, kinds, dt, (pair_columns, liggghts, dimension),
                        drop_truncated, quiet, no_walls)  # fmt: skip
        meta["files"]["log"] = None if log is None else {"path": str(log), "size": file_size(log)}
        write_json_atomic(tmp / schema.RUN_JSON, meta)
        os.chmod(tmp, _dir_mode())
        _check_target(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return meta


def _convert(apaths, ppaths, tmp, kinds, dt, layout, drop_truncated, quiet,
             no_walls) -> dict:  # fmt: skip
    pair_columns, liggghts, dimension = layout
    astream = snapshots(apaths, "NUMBER OF ATOMS", "ATOMS")
    pstream = snapshots(ppaths, "NUMBER OF ENTRIES", "ENTRIES")
    box = None
    amap = pmap = None
    timesteps = []
    ndrop = 0
    nflow0 = None
    truncated = None
    overlapping = [0, 0, None]  # overlapping contacts, repulsive ones, first attractive one
    seen = set()  # atom types
    z_varied = False
    rigid = {}  # wall type -> None once its atoms moved together
    wp = wc = None
    with atomic_path(tmp / schema.PARTICLES) as fp, atomic_path(tmp / schema.CONTACTS) as fc:
        try:
            while True:
                sa = sp = None
                try:
                    sa = next(astream, None)
                    sp = next(pstream, None)
                except TruncatedSnapshot as exc:
                    if not drop_truncated:
                        raise LammpsImportError(
                            f"{exc}; refused (pass --drop-truncated to drop it with a warning)"
                        ) from None
                    truncated = {"path": str(exc.path), "timestep": exc.timestep}
                    break
                if sa is None and sp is None:
                    break
                if sa is None or sp is None or sa.timestep != sp.timestep:
                    _mismatch(sa, sp, apaths, ppaths)
                if box is None:
                    dim = _dimension(sa, dimension)
                    box = _Box(sa, dim)
                    if liggghts is not None:
                        pair_columns = liggghts_pair_columns(liggghts, dim)
                    if pair_columns is not None:
                        what = "--liggghts-pairs" if liggghts is not None else "--pair-columns"
                        check_pair_names(pair_columns, dim, what)
                    wp = _TableWriter(fp, schema.PARTICLE_COLUMNS_BY_DIMENSION[dim])
                    wc = _TableWriter(fc, schema.CONTACT_COLUMNS_BY_DIMENSION[dim])
                else:
                    box.check(sa)
                parts = _Particles(sa, box, kinds)
                z_varied = z_varied or (dim == 3 and _z_varies(sa) is not None)
                _check_kinds(parts, kinds, no_walls, rigid)
                seen.update(np.unique(parts.types).tolist())
                amap = amap or parts.mapping
                pm = _pair_mapping(sp, pair_columns, dim)
                if pmap is None:
                    pmap = pm
                cols, nd, (n_over, n_rep, attractive) = _contacts(sp, parts, pm, box)
                ndrop += nd
                overlapping[0] += n_over
                overlapping[1] += n_rep
                overlapping[2] = overlapping[2] or attractive
                if n_over >= REPULSIVE_SNAPSHOT_N:  # also per snapshot, more loosely
                    one = (n_over, n_rep, attractive)
                    at = f" of timestep {sp.timestep}"
                    _check_repulsive(one, pmap, [sp.path], REPULSIVE_MIN_SNAPSHOT, at)
                s = len(timesteps)
                timesteps.append(int(sa.timestep))
                n = len(parts.ids)
                pcols = {"snapshot": np.full(n, s, np.int32), "t": np.full(n, sa.timestep * dt)}
                pcols.update(parts.cols)
                wp.add(pcols)
                nc = len(cols["p"])
                ccols = {"snapshot": np.full(nc, s, np.int32)}
                ccols.update(cols)
                wc.add(ccols)
                if nflow0 is None:
                    nflow0 = int((parts.kind == schema.KIND_FLOWING).sum())
        finally:
            for w in (wp, wc):
                if w is not None:
                    w.close()
    if truncated is not None:
        msg = (
            f"granflow import lammps: dropped the truncated last snapshot (timestep "
            f"{truncated['timestep']} of {truncated['path']}) and everything after it"
        )
        warnings.warn(msg, stacklevel=3)
        if not quiet:
            print(msg, file=sys.stderr)
    if not timesteps:
        raise LammpsImportError(f"{apaths[0]}: no complete snapshot (expected at least one)")
    _check_repulsive(overlapping, pmap, ppaths)
    if box.dim == 3:
        _check_z_varied(z_varied, apaths)
    loose = {t: v for t, v in rigid.items() if v is not None}
    if loose:
        t, (name, spread, spread_f, ts) = next(iter(loose.items()))
        raise LammpsImportError(
            f"{', '.join(map(str, apaths))}: --kind {t}={name}: the atoms of type {t} do not move "
            f"together in any snapshot (velocity spread {spread:.3g} among them against "
            f"{spread_f:.3g} among the flowing atoms in timestep {ts}); expected wall atoms to "
            f"move as a rigid row (frozen or driven), with a spread below {RIGID_SPREAD:g} of "
            f"the flowing one: is {t} a flowing type?"
        )
    unknown = sorted(set(kinds) - seen)
    if unknown:
        raise LammpsImportError(
            f"--kind {', '.join(f'{t}={kinds[t]}' for t in unknown)}: no atom of type "
            f"{' or '.join(map(str, unknown))} in any snapshot of {', '.join(map(str, apaths))} "
            f"(types present: {', '.join(map(str, sorted(seen)))}); expected atom types of the dump"
        )
    from granflow import __version__

    meta = {
        "L_x": box.L_x,
        "N": nflow0,
        "source": "LAMMPS dump (granflow import lammps)",
        "granflow_version": __version__,
        "dt": dt,
        "n_snapshots": len(timesteps),
        "timesteps": timesteps,
        "snapshot_times": [ts * dt for ts in timesteps],
        "box": {"xlo": box.xlo, "xhi": box.xhi, "boundary": " ".join(box.flags)},
        "kinds": {str(t): name for t, name in sorted(kinds.items())},
        "no_walls": bool(no_walls),
        "mapping": {"atoms": amap, "pairs": pmap},
        "dropped": {"zero_force_pairs": ndrop, "truncated_snapshot": truncated},
        "files": {
            "atoms": [{"path": str(p), "size": file_size(p)} for p in apaths],
            "pairs": [{"path": str(p), "size": file_size(p)} for p in ppaths],
        },
    }
    if liggghts is not None:
        meta["mapping"]["liggghts_pairs"] = {"compute": liggghts[0], "keywords": list(liggghts[1])}
    if box.dim == 3:  # a 2D run.json as before
        meta = {schema.DIMENSION_KEY: 3, "L_x": box.L_x, "L_z": box.L_z, **meta}
        meta["box"].update(zlo=box.zlo, zhi=box.zhi)
    return meta


def _check_repulsive(overlapping, pmap, ppaths, least=REPULSIVE_MIN, which="") -> None:
    """Most overlapping contacts must push p away from q (``least``: :data:`REPULSIVE_MIN` over
    the run, :data:`REPULSIVE_MIN_SNAPSHOT` in a snapshot): the force along the branch against
    the overlap, both from quantities the mapping cannot fool except the force itself (wrong
    sign, p and q swapped, x and y swapped)."""
    n, rep, where = overlapping
    if n and rep < least * n:
        force = ", ".join(f"{k} ({pmap[k]})" for k in ("fnx", "fny", "fnz", "ftx", "fty", "ftz")
                          if k in pmap)  # fmt: skip
        raise LammpsImportError(
            f"{', '.join(map(str, ppaths))}: columns {force}: the force on p (p = {pmap['p']}) "
            f"by q (q = {pmap['q']}) pushes p away from q in only {rep} of {n} overlapping "
            f"contacts{which} (r_p + r_q - |x_q - x_p| > 0 from the atoms' positions; first "
            f"attractive one: {where}); expected at least {least:.0%}, as a compressed contact "
            "repels (LAMMPS pair/local: fx fy + p1 p2 is the force on patom1): are p and q, "
            "x and y, or the sign of the force mixed up?"
        )


def _mismatch(sa, sp, apaths, ppaths):
    if sp is None or (sa is not None and sa.timestep < sp.timestep):
        raise LammpsImportError(
            f"{sa.path}: line {sa.start} : timestep {sa.timestep} has no snapshot in the pairs "
            f"dump ({', '.join(map(str, ppaths))}; next there: "
            f"{'end of file' if sp is None else sp.timestep}); expected the same timesteps in both"
        )
    raise LammpsImportError(
        f"{sp.path}: line {sp.start}: timestep {sp.timestep} has no snapshot in the atoms dump "
        f"({', '.join(map(str, apaths))}; next there: "
        f"{'end of file' if sa is None else sa.timestep}); expected the same timesteps in both"
    )
