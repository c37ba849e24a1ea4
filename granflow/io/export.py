"""``granflow export``: snapshots of a run directory for OVITO, ParaView or LAMMPS tools.

:func:`export` reads ``run.json``, ``particles.parquet`` and ``contacts.parquet`` of a run
directory (the contract of :mod:`granflow.schema`) through :mod:`granflow.rundir`, the one
reader (run.json and the tables' columns checked with its messages; only the selected snapshots
are loaded), and writes into ``out``, every file atomically (:mod:`granflow._io`), floats with 17
significant digits (they read back bit for bit):

``extxyz``
    ``particles.extxyz``: one frame per snapshot, ``Properties=pos:R:3:velo:R:3:radius:R:1:
    omega:R:1:kind:I:1:id:I:1:mass:R:1`` (z = 0), ``Lattice`` L_x by the top of the highest disk,
    ``pbc="T F F"``, ``Time`` and ``snapshot`` in the comment line; ``contacts.dump``: the
    contacts as a LAMMPS ``dump local`` (columns ``ParticleIdentifiers.A ParticleIdentifiers.B
    fx fy fn ft lx ly``: the ids, named so that OVITO maps them to its bond topology, the force
    on A by B, normal force, tangential force, branch x_B - x_A).
``lammps``
    ``atoms.dump`` (``dump custom``: ``id type x y z vx vy vz omegaz radius mass``, type = kind
    + 1, box ``pp ff pp`` from 0 to L_x in x) and ``pairs.dump`` in the recipe's layout
    (``c_pp[1] c_pp[2] c_pl[1..6]`` = p, q, dx = x_p - x_q, dy, the normal force on p, the
    tangential force on p), so that ``granflow import lammps atoms.dump --pairs pairs.dump
    --kind 2=bottom --kind 3=top --dt DT`` gives the run back. Timestep = round(t / dt) with dt
    of run.json (``dt`` or ``parameters.dt``) or the ``dt`` argument.
``vtk``
    VTK XML PolyData (ASCII): ``particles_NNNNN.vtp`` (disks as points and vertices with point
    arrays ``Radius``, ``Velocity``, ``Omega``, ``Mass``, ``Kind``, ``Id``; the Glyph filter
    scales by ``Radius``), ``contacts_NNNNN.vtp`` (one line per contact from x_p to x_p + l, so
    a contact across the periodic boundary stays short; cell arrays ``Force``,
    ``ForceMagnitude``, ``Fn``, ``Ft``, ``P``, ``Q``) and the time series ``particles.pvd``,
    ``contacts.pvd``.

A 3D run (``dimension`` 3 in run.json, the 3D contract of :mod:`granflow.schema`) is written in
the same files with its third dimension: ``extxyz`` with ``pos`` and ``velo`` in x, y, z,
``omega:R:3`` (omega_x, omega_y, omega_z), ``Lattice`` L_x by the top by L_z, ``pbc="T F T"``,
and ``contacts.dump`` with :data:`OVITO_CONTACT_COLUMNS_3D` (fn = -f . n, ft = |f_t|);
``lammps`` with ``atoms.dump`` columns ``id type x y z vx vy vz omegax omegay omegaz radius
mass`` (box z from 0 to L_z) and ``pairs.dump`` in the 3D recipe's layout (``c_pp[1] c_pp[2]
c_pl[1..9]`` = p, q, dx dy dz = x_p - x_q, the normal and the tangential force on p), which
``granflow import lammps`` reads back as the same 3D run; ``vtk`` with the points' z, 3D
velocities, ``Omega`` a 3-vector and contact lines and forces in 3D. A 2D run's files are as
they were, byte for byte.

The files are written into a temporary directory next to ``out`` and moved into place at the
end (:func:`granflow._io.staged_dir`), so that a failure partway (a full disk, a bad snapshot)
leaves ``out`` as it was. ``out`` is checked first (:func:`granflow._io.check_output_dir`: not
a file or a device, writable); a time step (``dt``, or dt of run.json) must lie in
:data:`granflow.config.TIME_STEP_BOUNDS`, and every timestep number fit LAMMPS' 64 bits.

``snapshots`` selects by position in the run's sorted snapshot list with Python's slice syntax
(``"5"``, ``"-1"``, ``"0:10"``, ``"::4"``). Bad input raises :class:`ExportError` naming the
file, column or option.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from granflow import schema
from granflow._io import OutputPathError, atomic_path, check_output_dir, staged_dir
from granflow.config import ConfigError, check_time_step
from granflow.io.dump import InteropError
from granflow.rundir import (
    RunDirError,
    dimension,
    parquet_columns,
    read_params,
    read_snapshots,
    snapshot_labels,
)

FORMATS = ("extxyz", "lammps", "vtk")
#: columns of the extxyz export's contacts.dump (OVITO maps the first two to its bond topology)
OVITO_CONTACT_COLUMNS = "ParticleIdentifiers.A ParticleIdentifiers.B fx fy fn ft lx ly"
#: the same of a 3D run
OVITO_CONTACT_COLUMNS_3D = "ParticleIdentifiers.A ParticleIdentifiers.B fx fy fz fn ft lx ly lz"


class ExportError(InteropError):
    """A run directory or option that :func:`export` cannot use."""


def _f(a) -> list[str]:
    """Floats as shortest round-trip strings."""
    return [repr(float(v)) for v in np.asarray(a, dtype=np.float64).tolist()]


def _rows(*cols) -> str:
    return "".join(" ".join(r) + "\n" for r in zip(*cols, strict=True))


def select(labels: np.ndarray, spec) -> np.ndarray:
    """Snapshot labels picked by ``spec`` (None = all; see the module doc)."""
    if spec is None:
        return labels
    text = str(spec).strip()
    try:
        parts = [int(p) if p.strip() else None for p in text.split(":")]
    except ValueError:
        parts = []
    if not 1 <= len(parts) <= 3 or parts == [None] or (len(parts) == 3 and parts[2] == 0):
        raise ExportError(
            f"--snapshots {text!r}: expected an index or START:STOP[:STEP] (Python slice)"
        )
    if len(parts) == 1:
        i = parts[0]
        if not -len(labels) <= i < len(labels):
            raise ExportError(
                f"--snapshots {text}: index out of range (the run has {len(labels)} snapshots)"
            )
        return labels[[i]]
    picked = labels[slice(*parts)]
    if len(picked) == 0:
        raise ExportError(f"--snapshots {text}: selects no snapshot (the run has {len(labels)})")
    return picked


def _read(run_dir: Path, spec):
    """run.json and the rows of the picked snapshots, read by :mod:`granflow.rundir`."""
    try:
        params = read_params(run_dir)
        for name in (schema.PARTICLES, schema.CONTACTS):
            parquet_columns(run_dir, name)  # both tables' columns before any row is read
        picked = select(snapshot_labels(run_dir), spec)
        P = read_snapshots(run_dir, schema.PARTICLES, picked)
        C = read_snapshots(run_dir, schema.CONTACTS, picked)
    except RunDirError as exc:
        raise ExportError(str(exc)) from None
    return params, _Cell(params), picked, P, C


class _Cell:
    """The periods of a run: ``L_x``, and ``L_z`` of a 3D run (``dim`` 3; None in 2D)."""

    def __init__(self, params):
        self.dim = dimension(params)
        self.L_x = float(params["L_x"])
        self.L_z = float(params["L_z"]) if self.dim == 3 else None

    def axes(self):
        return "xyz"[: self.dim]


def _groups(P, C, picked):
    pb = np.searchsorted(P["snapshot"].to_numpy(), picked, side="left")
    pe = np.searchsorted(P["snapshot"].to_numpy(), picked, side="right")
    cb = np.searchsorted(C["snapshot"].to_numpy(), picked, side="left")
    ce = np.searchsorted(C["snapshot"].to_numpy(), picked, side="right")
    for k, s in enumerate(picked):
        p, c = P.iloc[pb[k] : pe[k]], C.iloc[cb[k] : ce[k]]
        ids = p["id"].to_numpy()
        for col in ("p", "q"):
            known = np.isin(c[col].to_numpy(), ids)
            if not known.all():
                i = int(np.flatnonzero(~known)[0])
                raise ExportError(
                    f"{schema.CONTACTS}: column {col!r} names id {c[col].iat[i]} absent from "
                    f"{schema.PARTICLES} in snapshot {s} (expected an id of that snapshot)"
                )
        yield int(s), p, c


def _normal_tangential(c: pd.DataFrame):
    """Normal and tangential parts of the force on p (vectors), from the branch."""
    if "lz" in c.columns:
        return _normal_tangential_3d(c)
    lx, ly = c["lx"].to_numpy(), c["ly"].to_numpy()
    fx, fy = c["fx"].to_numpy(), c["fy"].to_numpy()
    d = np.hypot(lx, ly)
    with np.errstate(invalid="ignore", divide="ignore"):
        nx, ny = np.where(d > 0, lx / d, 0.0), np.where(d > 0, ly / d, 0.0)
    fnv = fx * nx + fy * ny
    return fnv * nx, fnv * ny, fx - fnv * nx, fy - fnv * ny, -fnv, fy * nx - fx * ny


def _normal_tangential_3d(c: pd.DataFrame):
    """3D: the normal and tangential force vectors on p (3 components each), fn = -f . n and
    ft = |f_t| (the 3D contract's)."""
    lv = [c[f"l{a}"].to_numpy() for a in "xyz"]
    f = [c[f"f{a}"].to_numpy() for a in "xyz"]
    d = np.sqrt(lv[0] ** 2 + lv[1] ** 2 + lv[2] ** 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = [np.where(d > 0, a / d, 0.0) for a in lv]
    fnv = f[0] * n[0] + f[1] * n[1] + f[2] * n[2]
    normal = [fnv * a for a in n]
    tangential = [a - b for a, b in zip(f, normal, strict=True)]
    ft = np.sqrt(sum(a * a for a in tangential))
    return normal, tangential, -fnv, ft


def _write(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)


def _dt(params, dt, fj):
    try:
        if dt is not None:
            return check_time_step(dt, "--dt")
        for key, d in (("dt", params), ("parameters.dt", params.get("parameters") or {})):
            v = d.get("dt") if isinstance(d, dict) else None
            if v is not None:
                return check_time_step(v, f"{fj}: key {key!r}", text_ok=False)
    except ConfigError as exc:
        raise ExportError(str(exc)) from None
    return None


# ----------------------------------------------------------------------------- writers


def _ids(col) -> list[str]:
    return [str(i) for i in col.tolist()]


def _extxyz(out, cell, P, C, picked):
    frames, local = [], []
    L_x = cell.L_x
    for s, p, c in _groups(P, C, picked):
        ytop = float((p["y"] + p["radius"]).max())
        t = float(p["t"].iloc[0])
        n = len(p)
        if cell.dim == 2:
            z = ["0.0"] * n
            frames.append(
                f'{n}\nLattice="{L_x!r} 0.0 0.0 0.0 {ytop!r} 0.0 0.0 0.0 1.0" '
                "Properties=pos:R:3:velo:R:3:radius:R:1:omega:R:1:kind:I:1:id:I:1:mass:R:1 "
                f'Time={t!r} snapshot={s} pbc="T F F"\n'
            )
            frames.append(_rows(_f(p["x"]), _f(p["y"]), z, _f(p["vx"]), _f(p["vy"]), z,
                                _f(p["radius"]), _f(p["omega"]), _ids(p["kind"]), _ids(p["id"]),
                                _f(p["mass"])))  # fmt: skip
            local.append(_local_header(s, len(c), cell, p, OVITO_CONTACT_COLUMNS))
            fnx, fny, ftx, fty, fn, ft = _normal_tangential(c)
            local.append(_rows(_ids(c["p"]), _ids(c["q"]), _f(c["fx"]), _f(c["fy"]), _f(fn),
                               _f(ft), _f(c["lx"]), _f(c["ly"])))  # fmt: skip
            continue
        frames.append(
            f'{n}\nLattice="{L_x!r} 0.0 0.0 0.0 {ytop!r} 0.0 0.0 0.0 {cell.L_z!r}" '
            "Properties=pos:R:3:velo:R:3:radius:R:1:omega:R:3:kind:I:1:id:I:1:mass:R:1 "
            f'Time={t!r} snapshot={s} pbc="T F T"\n'
        )
        cols = ["x", "y", "z", "vx", "vy", "vz", "radius", "omega_x", "omega_y", "omega_z"]
        frames.append(_rows(*(_f(p[k]) for k in cols), _ids(p["kind"]), _ids(p["id"]),
                            _f(p["mass"])))  # fmt: skip
        local.append(_local_header(s, len(c), cell, p, OVITO_CONTACT_COLUMNS_3D))
        _, _, fn, ft = _normal_tangential(c)
        local.append(_rows(_ids(c["p"]), _ids(c["q"]), *(_f(c[f"f{a}"]) for a in "xyz"),
                           _f(fn), _f(ft), *(_f(c[f"l{a}"]) for a in "xyz")))  # fmt: skip
    _write(out / "particles.extxyz", "".join(frames))
    _write(out / "contacts.dump", "".join(local))
    return [out / "particles.extxyz", out / "contacts.dump"]


def _box(cell, p):
    ylo = float((p["y"] - p["radius"]).min())
    yhi = float((p["y"] + p["radius"]).max())
    z = "-0.5 0.5" if cell.dim == 2 else f"0.0 {cell.L_z!r}"
    return f"ITEM: BOX BOUNDS pp ff pp\n0.0 {cell.L_x!r}\n{ylo!r} {yhi!r}\n{z}\n"


def _local_header(step, n, cell, p, columns):
    head = f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ENTRIES\n{n}\n"
    return f"{head}{_box(cell, p)}ITEM: ENTRIES {columns}\n"


def _lammps(out, cell, P, C, picked, dt):
    atoms, pairs = [], []
    for _s, p, c in _groups(P, C, picked):
        t = float(p["t"].iloc[0])
        if not abs(t / dt) < 2**63:
            raise ExportError(
                f"snapshot time t = {t!r} is t / dt = {t / dt:.3g} steps of dt = {dt!r}, beyond "
                "LAMMPS' largest timestep 2^63 - 1 (give --dt with the run's time step)"
            )
        step = int(round(t / dt))
        if not math.isclose(step * dt, t, rel_tol=1e-9, abs_tol=1e-12):
            raise ExportError(
                f"snapshot time t = {t!r} is not a whole number of steps dt = {dt!r} "
                "(give --dt with the run's time step)"
            )
        n = len(p)
        head = f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\n{_box(cell, p)}"
        ids = (_ids(p["id"]), [str(k + 1) for k in p["kind"].tolist()])
        if cell.dim == 2:
            z = ["0.0"] * n
            atoms.append(f"{head}ITEM: ATOMS id type x y z vx vy vz omegaz radius mass\n")
            atoms.append(_rows(*ids, _f(p["x"]), _f(p["y"]), z, _f(p["vx"]), _f(p["vy"]), z,
                               _f(p["omega"]), _f(p["radius"]), _f(p["mass"])))  # fmt: skip
            fnx, fny, ftx, fty, _, _ = _normal_tangential(c)
            normal, tangential = [fnx, fny], [ftx, fty]
        else:
            atoms.append(f"{head}ITEM: ATOMS id type x y z vx vy vz omegax omegay omegaz radius "
                         "mass\n")  # fmt: skip
            cols = ["x", "y", "z", "vx", "vy", "vz", "omega_x", "omega_y", "omega_z", "radius",
                    "mass"]  # fmt: skip
            atoms.append(_rows(*ids, *(_f(p[k]) for k in cols)))
            normal, tangential, _, _ = _normal_tangential(c)
        ncol = 3 * len(cell.axes())
        pairs.append(_local_header(step, len(c), cell, p, "c_pp[1] c_pp[2] " + " ".join(
            f"c_pl[{k}]" for k in range(1, ncol + 1))))  # fmt: skip
        pairs.append(_rows(_ids(c["p"]), _ids(c["q"]),
                           *(_f(-c[f"l{a}"].to_numpy()) for a in cell.axes()),
                           *(_f(v) for v in normal), *(_f(v) for v in tangential)))  # fmt: skip
    _write(out / "atoms.dump", "".join(atoms))
    _write(out / "pairs.dump", "".join(pairs))
    return [out / "atoms.dump", out / "pairs.dump"]


def _array(name, values, vtype="Float64", ncomp=1):
    comp = f' NumberOfComponents="{ncomp}"' if ncomp > 1 else ""
    return (f'        <DataArray type="{vtype}" Name="{name}"{comp} format="ascii">\n'
            f'{" ".join(values)}\n        </DataArray>\n')  # fmt: skip


def _inter(*cols):
    return [v for row in zip(*cols, strict=True) for v in row]


def _piece(npts, points, nverts, nlines, conn, offsets, data_tag, arrays, attrs=""):
    kind = "Verts" if nverts else "Lines"
    return (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n'
        "  <PolyData>\n"
        f'    <Piece NumberOfPoints="{npts}" NumberOfVerts="{nverts}" NumberOfLines="{nlines}" '
        'NumberOfStrips="0" NumberOfPolys="0">\n'
        f"      <{data_tag}{attrs}>\n{''.join(arrays)}      </{data_tag}>\n"
        f"      <Points>\n{_array('Points', points, ncomp=3)}      </Points>\n"
        f"      <{kind}>\n{_array('connectivity', conn, 'Int64')}"
        f"{_array('offsets', offsets, 'Int64')}      </{kind}>\n"
        "    </Piece>\n  </PolyData>\n</VTKFile>\n"
    )


def _pvd(entries):
    rows = "".join(f'    <DataSet timestep="{t!r}" group="" part="0" file="{f}"/>\n'
                   for t, f in entries)  # fmt: skip
    return ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
            f"{rows}  </Collection>\n</VTKFile>\n")  # fmt: skip


def _vtk(out, cell, P, C, picked):
    written, pe, ce = [], [], []
    for s, p, c in _groups(P, C, picked):
        t = float(p["t"].iloc[0])
        n = len(p)
        z = ["0.0"] * n if cell.dim == 2 else _f(p["z"])
        vz = ["0.0"] * n if cell.dim == 2 else _f(p["vz"])
        pts = _inter(_f(p["x"]), _f(p["y"]), z)
        idx = [str(i) for i in range(n)]
        if cell.dim == 2:
            omega = _array("Omega", _f(p["omega"]))
        else:
            omega = _array("Omega", _inter(*(_f(p[f"omega_{a}"]) for a in "xyz")), ncomp=3)
        arrays = [
            _array("Radius", _f(p["radius"])),
            _array("Velocity", _inter(_f(p["vx"]), _f(p["vy"]), vz), ncomp=3),
            omega,
            _array("Mass", _f(p["mass"])),
            _array("Kind", _ids(p["kind"]), "Int8"),
            _array("Id", _ids(p["id"]), "Int32"),
        ]
        name = f"particles_{s:05d}.vtp"
        _write(out / name, _piece(n, pts, n, 0, idx, [str(i + 1) for i in range(n)],
                                  "PointData", arrays, ' Scalars="Radius"'))  # fmt: skip
        pe.append((t, name))
        written.append(out / name)
        # contacts: each a line from x_p to x_p + l
        rows = np.searchsorted(p["id"].to_numpy(), c["p"].to_numpy())
        start = [p[a].to_numpy()[rows] if len(c) else np.empty(0) for a in cell.axes()]
        end = [a + c[f"l{k}"].to_numpy() for a, k in zip(start, cell.axes(), strict=True)]
        m = len(c)
        zz = ["0.0"] * m
        force = [c[f"f{a}"].to_numpy() for a in cell.axes()]
        if cell.dim == 2:
            cpts = _inter(_f(start[0]), _f(start[1]), zz, _f(end[0]), _f(end[1]), zz)
            _, _, _, _, fn, ft = _normal_tangential(c)
            fvec = _inter(_f(force[0]), _f(force[1]), zz)
            fmag = np.hypot(force[0], force[1])
        else:
            cpts = _inter(*(_f(a) for a in start), *(_f(a) for a in end))
            _, _, fn, ft = _normal_tangential(c)
            fvec = _inter(*(_f(a) for a in force))
            fmag = np.sqrt(force[0] ** 2 + force[1] ** 2 + force[2] ** 2)
        carr = [
            _array("Force", fvec, ncomp=3),
            _array("ForceMagnitude", _f(fmag)),
            _array("Fn", _f(fn)),
            _array("Ft", _f(ft)),
            _array("P", _ids(c["p"]), "Int32"),
            _array("Q", _ids(c["q"]), "Int32"),
        ]
        name = f"contacts_{s:05d}.vtp"
        offsets = [str(2 * i + 2) for i in range(m)]
        conn = [str(i) for i in range(2 * m)]
        _write(out / name, _piece(2 * m, cpts, 0, m, conn, offsets, "CellData", carr))
        ce.append((t, name))
        written.append(out / name)
    _write(out / "particles.pvd", _pvd(pe))
    _write(out / "contacts.pvd", _pvd(ce))
    return written + [out / "particles.pvd", out / "contacts.pvd"]


def export(run_dir, fmt: str, out, snapshots=None, dt=None) -> list[Path]:
    """Write snapshots of ``run_dir`` as ``fmt`` into the directory ``out``; returns the files."""
    if fmt not in FORMATS:
        raise ExportError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    run_dir = Path(run_dir)
    try:
        out = check_output_dir(out, "--out")
    except OutputPathError as exc:
        raise ExportError(str(exc)) from None
    params, cell, picked, P, C = _read(run_dir, snapshots)
    step = None
    if fmt == "lammps":
        step = _dt(params, dt, run_dir / schema.RUN_JSON)
        if step is None:
            raise ExportError(
                f"{run_dir / schema.RUN_JSON}: no time step ('dt' or 'parameters.dt'); give "
                "--dt to write LAMMPS timesteps"
            )
    try:
        with staged_dir(out) as tmp:
            if fmt == "extxyz":
                files = _extxyz(tmp, cell, P, C, picked)
            elif fmt == "vtk":
                files = _vtk(tmp, cell, P, C, picked)
            else:
                files = _lammps(tmp, cell, P, C, picked, step)
    except OutputPathError as exc:
        raise ExportError(f"--out: {exc}") from None
    return [out / f.name for f in files]
