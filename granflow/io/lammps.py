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
        if name not in PAIR_NAMES:
            raise LammpsImportError(
                f"--pair-columns: name {name!r} unknown, expected one of {', '.join(PAIR_NAMES)}"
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


def _pick(snap, names, what):
    for n in names:
        if n in snap.columns:
            return n
    raise LammpsImportError(
        f"{snap.path}: line {snap.line - 1} (timestep {snap.timestep}): column {what} missing "
        f"from 'ITEM: ATOMS' (expected one of {', '.join(names)}; columns present: "
        f"{' '.join(snap.columns)})"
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


class _Box:
    """Facts of the first atoms snapshot every later one must share."""

    def __init__(self, snap):
        self.flags = snap.flags
        self.xlo, self.xhi = snap.box[0]
        self.L_x = float(self.xhi - self.xlo)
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

    def check(self, snap):
        L = float(snap.box[0, 1] - snap.box[0, 0])
        if snap.flags[0] != "pp" or abs(L - self.L_x) > 1e-12 * self.L_x:
            raise LammpsImportError(
                f"{snap.path}: line {snap.start} (timestep {snap.timestep}): box x is "
                f"{snap.flags[0]} with extent {L!r}, expected periodic with L_x = {self.L_x!r} "
                "as in the first snapshot"
            )


class _Particles:
    """One atoms snapshot in contract columns (sorted by id)."""

    def __init__(self, snap, box: _Box, kinds: dict[int, str]):
        def where(i):
            return snap.where(i)

        cx = _pick(snap, ("x", "xu", "xs"), "x")
        cy = _pick(snap, ("y", "yu", "ys"), "y")
        cr = _pick(snap, ("radius", "diameter"), "radius")
        cols = {n: _pick(snap, (n,), n) for n in ("id", "type", "vx", "vy", "omegaz", "mass")}
        self.mapping = {"id": cols["id"], "type": cols["type"], "x": cx, "y": cy,
                        "vx": cols["vx"], "vy": cols["vy"], "omega": cols["omegaz"],
                        "radius": cr, "mass": cols["mass"]}  # fmt: skip
        for cz in ("z", "zu", "zs"):
            if cz in snap.columns:
                z = snap.column(cz)
                if len(z) and (z != z[0]).any():
                    i = int(np.flatnonzero(z != z[0])[0])
                    raise LammpsImportError(
                        f"{where(i)}: column {cz!r} is {float(z[i])!r} where the first atom "
                        f"has {float(z[0])!r}: a 3D run (expected one z value in a snapshot of "
                        "a 2D run)"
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
        x = np.mod(x, box.L_x)
        x[x >= box.L_x] = 0.0  # np.mod of a tiny negative number rounds to L_x
        r = snap.column(cr)[order]
        if cr == "diameter":
            r = 0.5 * r
        mass = snap.column(cols["mass"])[order]
        for name, a in (("radius" if cr == "radius" else "diameter", r), ("mass", mass)):
            if (a <= 0).any():
                i = int(order[np.flatnonzero(a <= 0)[0]])
                raise LammpsImportError(f"{where(i)}: column {name!r} is not positive")
        self.snap = snap
        self.ids = ids
        self.types = types
        self.kind = kind
        self.x, self.y, self.r = x, y, r
        self.cols = {
            "id": ids.astype(np.int32),
            "kind": kind,
            "x": x,
            "y": y,
            "vx": snap.column(cols["vx"])[order],
            "vy": snap.column(cols["vy"])[order],
            "omega": snap.column(cols["omegaz"])[order],
            "radius": r,
            "mass": mass,
        }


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
    vx, vy = parts.cols["vx"], parts.cols["vy"]
    spread_f = math.sqrt(float(vx[flowing].var() + vy[flowing].var()))
    for name, ts in given.items():
        for t in ts:
            of_t = parts.types == t
            if of_t.any():
                spread = math.sqrt(float(vx[of_t].var() + vy[of_t].var()))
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


def _pair_mapping(snap, pair_columns):
    if pair_columns is None:
        if len(snap.columns) < len(PAIR_NAMES):
            raise LammpsImportError(
                f"{snap.path}: line {snap.line - 1} (timestep {snap.timestep}): 'ITEM: ENTRIES' "
                f"has {len(snap.columns)} columns ({' '.join(snap.columns)}), expected at least "
                f"the recipe's 8 ({' '.join(PAIR_NAMES)}), or give --pair-columns"
            )
        return dict(zip(PAIR_NAMES, snap.columns[: len(PAIR_NAMES)], strict=True))
    for name, header in pair_columns.items():
        if header not in snap.columns:
            raise LammpsImportError(
                f"{snap.path}: line {snap.line - 1} (timestep {snap.timestep}): column "
                f"{header!r} (--pair-columns {name}={header}) missing from 'ITEM: ENTRIES' "
                f"(columns present: {' '.join(snap.columns)})"
            )
    return dict(pair_columns)


def _contacts(snap, parts: _Particles, mapping: dict, L_x: float):
    """Contract columns of one pairs snapshot, and the number of zero-force rows dropped."""

    def col(name):
        return snap.column(mapping[name]) if name in mapping else None

    fnx, fny = col("fnx"), col("fny")
    ftx, fty = col("ftx"), col("fty")
    fx = fnx + ftx if ftx is not None else fnx.copy()
    fy = fny + fty if fty is not None else fny.copy()
    allf = [fnx, fny] + ([ftx, fty] if ftx is not None else [])
    for a, name in zip(allf, ("fnx", "fny", "ftx", "fty"), strict=False):
        bad = ~np.isfinite(a)
        if bad.any():
            raise LammpsImportError(
                f"{snap.where(int(np.flatnonzero(bad)[0]))}: column {mapping[name]!r} ({name}) is "
                "not finite"
            )
    keep = np.zeros(len(fx), bool)
    for a in allf:
        keep |= a != 0.0
    rows = np.flatnonzero(keep)
    ndrop = len(fx) - len(rows)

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
    lx -= L_x * np.round(lx / L_x)
    ly = parts.y[b] - parts.y[a]
    rsum = parts.r[a] + parts.r[b]
    fx, fy = fx[rows], fy[rows]
    dist = np.hypot(lx, ly)
    far = np.flatnonzero(~(dist <= (1.0 + DX_TOL) * rsum))
    if len(far):
        i = int(far[0])
        raise LammpsImportError(
            f"{where(i)}: contact {ip[i]}-{iq[i]} carries a force but its atoms are "
            f"{float(dist[i])!r} apart, more than r_p + r_q = {float(rsum[i])!r} (expected "
            "touching disks; a contact across a periodic y boundary is not supported: walls "
            "of particles in y)"
        )
    names = {k: f"{k} ({mapping[k]})" for k in mapping}
    if "dx" in mapping:
        # (dx, dy) = x_p - x_q = -l; LAMMPS before 12 Jun 2025 chose the sign by atom ids
        ddx, ddy = col("dx")[rows], col("dy")[rows]
        off = np.minimum(np.hypot(ddx + lx, ddy + ly), np.hypot(ddx - lx, ddy - ly))
        i = _first(~(off <= DX_TOL * rsum))
        if i is not None:
            raise LammpsImportError(
                f"{where(i)}: columns {names['dx']}, {names['dy']} = ({float(ddx[i])!r}, "
                f"{float(ddy[i])!r}) but the atoms {ip[i]} and {iq[i]} of timestep "
                f"{snap.timestep} are ({float(-lx[i])!r}, {float(-ly[i])!r}) apart (x_p - x_q, "
                "minimum image; expected (dx, dy) equal to it or its negative within 1e-3 "
                "(r_p + r_q)): wrong column or wrong snapshot"
            )
    with np.errstate(invalid="ignore", divide="ignore"):
        nx, ny = lx / dist, ly / dist
    _check_force_directions(snap, rows, col, names, nx, ny, lx, ly, rsum, ip, iq)
    fn = -(fx * nx + fy * ny)
    ft = fx * -ny + fy * nx
    over = rsum - dist > 0
    first_attractive = _first(over & ~(fn > 0))
    stats = (int(over.sum()), int((over & (fn > 0)).sum()),
             None if first_attractive is None else where(first_attractive))  # fmt: skip
    return (
        {
            "p": ip.astype(np.int32),
            "q": iq.astype(np.int32),
            "fx": fx,
            "fy": fy,
            "lx": lx,
            "ly": ly,
            "fn": fn,
            "ft": ft,
            "overlap": rsum - dist,
        },
        ndrop,
        stats,
    )


def _check_force_directions(snap, rows, col, names, nx, ny, lx, ly, rsum, ip, iq) -> None:
    """With the normal and tangential forces in separate columns, the normal force must lie
    along the branch and the tangential one across it (:data:`ANGLE_TOL`); the normal force
    must not be the branch itself (a dx, dy column mapped as fnx, fny)."""

    def where(i):
        return snap.where(int(rows[i]))

    fnx, fny = col("fnx")[rows], col("fny")[rows]
    if len(rows) and np.all(
        np.minimum(np.hypot(fnx + lx, fny + ly), np.hypot(fnx - lx, fny - ly)) <= DX_TOL * rsum
    ):
        raise LammpsImportError(
            f"{where(0)}: columns {names['fnx']}, {names['fny']} equal the branch x_p - x_q of "
            f"every contact of timestep {snap.timestep} (contact {ip[0]}-{iq[0]}: "
            f"({float(fnx[0])!r}, {float(fny[0])!r})): they hold dx, dy; expected the force on p"
        )
    if "ftx" not in names:
        return
    ftx, fty = col("ftx")[rows], col("fty")[rows]
    for (ax, ay), along, what, expect in (
        ((fnx, fny), False, "normal", "along the branch (pair/local fx fy)"),
        ((ftx, fty), True, "tangential", "across the branch (pair/local p1 p2)"),
    ):
        size = np.hypot(ax, ay)
        off = np.abs(ax * nx + ay * ny) if along else np.abs(ax * ny - ay * nx)
        i = _first(off > ANGLE_TOL * size)
        if i is not None:
            cols = (names["ftx"], names["fty"]) if along else (names["fnx"], names["fny"])
            raise LammpsImportError(
                f"{where(i)}: columns {cols[0]}, {cols[1]}: the {what} force "
                f"({float(ax[i])!r}, {float(ay[i])!r}) of contact {ip[i]}-{iq[i]} is at "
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
                  drop_truncated=False, quiet=True, no_walls=False) -> dict:  # fmt: skip
    """Import LAMMPS dumps into the run directory ``out``; returns its run.json as a dict.

    ``atoms`` / ``pairs``: paths (or glob patterns) of the per-atom and per-contact dumps;
    ``kinds``: ``{type: "bottom"|"top"|"flowing"}`` or ``["TYPE=KIND", ...]``; exactly one of
    ``dt`` (time step) and ``log`` (a LAMMPS log whose ``timestep`` command gives it);
    ``pair_columns``: ``{name: header}`` or ``"name=header,..."`` (module doc);
    ``drop_truncated``: drop a truncated last snapshot with a warning instead of refusing it;
    ``no_walls``: accept snapshots without bottom or top wall atoms (refused by default).
    """
    if isinstance(atoms, str | os.PathLike):
        atoms = [atoms]
    if isinstance(pairs, str | os.PathLike):
        pairs = [pairs]
    kinds = parse_kinds(kinds.items() if isinstance(kinds, dict) else kinds)  # int types
    pair_columns = parse_pair_columns(pair_columns)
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
        meta = _convert(apaths, ppaths, tmp, kinds, dt, pair_columns, drop_truncated, quiet,
                        no_walls)  # fmt: skip
        meta["files"]["log"] = None if log is None else {"path": str(log), "size": file_size(log)}
        write_json_atomic(tmp / schema.RUN_JSON, meta)
        os.chmod(tmp, _dir_mode())
        _check_target(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return meta


def _convert(apaths, ppaths, tmp, kinds, dt, pair_columns, drop_truncated, quiet,
             no_walls) -> dict:  # fmt: skip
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
    rigid = {}  # wall type -> None once its atoms moved together
    with atomic_path(tmp / schema.PARTICLES) as fp, atomic_path(tmp / schema.CONTACTS) as fc:
        wp = _TableWriter(fp, schema.PARTICLE_COLUMNS)
        wc = _TableWriter(fc, schema.CONTACT_COLUMNS)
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
                    box = _Box(sa)
                else:
                    box.check(sa)
                parts = _Particles(sa, box, kinds)
                _check_kinds(parts, kinds, no_walls, rigid)
                seen.update(np.unique(parts.types).tolist())
                amap = amap or parts.mapping
                pm = _pair_mapping(sp, pair_columns)
                if pmap is None:
                    pmap = pm
                cols, nd, (n_over, n_rep, attractive) = _contacts(sp, parts, pm, box.L_x)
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
            wp.close()
            wc.close()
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

    return {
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


def _check_repulsive(overlapping, pmap, ppaths, least=REPULSIVE_MIN, which="") -> None:
    """Most overlapping contacts must push p away from q (``least``: :data:`REPULSIVE_MIN` over
    the run, :data:`REPULSIVE_MIN_SNAPSHOT` in a snapshot): the force along the branch against
    the overlap, both from quantities the mapping cannot fool except the force itself (wrong
    sign, p and q swapped, x and y swapped)."""
    n, rep, where = overlapping
    if n and rep < least * n:
        force = ", ".join(f"{k} ({pmap[k]})" for k in ("fnx", "fny", "ftx", "fty") if k in pmap)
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
