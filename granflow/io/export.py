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
    parquet_columns,
    read_params,
    read_snapshots,
    snapshot_labels,
)

FORMATS = ("extxyz", "lammps", "vtk")
#: columns of the extxyz export's contacts.dump (OVITO maps the first two to its bond topology)
OVITO_CONTACT_COLUMNS = "ParticleIdentifiers.A ParticleIdentifiers.B fx fy fn ft lx ly"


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
    return params, float(params["L_x"]), picked, P, C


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
    lx, ly = c["lx"].to_numpy(), c["ly"].to_numpy()
    fx, fy = c["fx"].to_numpy(), c["fy"].to_numpy()
    d = np.hypot(lx, ly)
    with np.errstate(invalid="ignore", divide="ignore"):
        nx, ny = np.where(d > 0, lx / d, 0.0), np.where(d > 0, ly / d, 0.0)
    fnv = fx * nx + fy * ny
    return fnv * nx, fnv * ny, fx - fnv * nx, fy - fnv * ny, -fnv, fy * nx - fx * ny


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


def _extxyz(out, L_x, P, C, picked):
    frames, local = [], []
    for s, p, c in _groups(P, C, picked):
        ytop = float((p["y"] + p["radius"]).max())
        t = float(p["t"].iloc[0])
        n = len(p)
        z = ["0.0"] * n
        frames.append(
            f'{n}\nLattice="{L_x!r} 0.0 0.0 0.0 {ytop!r} 0.0 0.0 0.0 1.0" '
            "Properties=pos:R:3:velo:R:3:radius:R:1:omega:R:1:kind:I:1:id:I:1:mass:R:1 "
            f'Time={t!r} snapshot={s} pbc="T F F"\n'
        )
        frames.append(_rows(_f(p["x"]), _f(p["y"]), z, _f(p["vx"]), _f(p["vy"]), z,
                            _f(p["radius"]), _f(p["omega"]), [str(k) for k in p["kind"].tolist()],
                            [str(i) for i in p["id"].tolist()], _f(p["mass"])))  # fmt: skip
        local.append(_local_header(s, len(c), L_x, p, OVITO_CONTACT_COLUMNS))
        fnx, fny, ftx, fty, fn, ft = _normal_tangential(c)
        local.append(_rows([str(i) for i in c["p"].tolist()], [str(i) for i in c["q"].tolist()],
                           _f(c["fx"]), _f(c["fy"]), _f(fn), _f(ft), _f(c["lx"]),
                           _f(c["ly"])))  # fmt: skip
    _write(out / "particles.extxyz", "".join(frames))
    _write(out / "contacts.dump", "".join(local))
    return [out / "particles.extxyz", out / "contacts.dump"]


def _box(L_x, p):
    ylo = float((p["y"] - p["radius"]).min())
    yhi = float((p["y"] + p["radius"]).max())
    return f"ITEM: BOX BOUNDS pp ff pp\n0.0 {L_x!r}\n{ylo!r} {yhi!r}\n-0.5 0.5\n"


def _local_header(step, n, L_x, p, columns):
    head = f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ENTRIES\n{n}\n"
    return f"{head}{_box(L_x, p)}ITEM: ENTRIES {columns}\n"


def _lammps(out, L_x, P, C, picked, dt):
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
        z = ["0.0"] * n
        atoms.append(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\n{_box(L_x, p)}"
                     "ITEM: ATOMS id type x y z vx vy vz omegaz radius mass\n")  # fmt: skip
        atoms.append(_rows([str(i) for i in p["id"].tolist()],
                           [str(k + 1) for k in p["kind"].tolist()], _f(p["x"]), _f(p["y"]), z,
                           _f(p["vx"]), _f(p["vy"]), z, _f(p["omega"]), _f(p["radius"]),
                           _f(p["mass"])))  # fmt: skip
        fnx, fny, ftx, fty, _, _ = _normal_tangential(c)
        pairs.append(_local_header(step, len(c), L_x, p, "c_pp[1] c_pp[2] " + " ".join(
            f"c_pl[{k}]" for k in range(1, 7))))  # fmt: skip
        pairs.append(_rows([str(i) for i in c["p"].tolist()], [str(i) for i in c["q"].tolist()],
                           _f(-c["lx"].to_numpy()), _f(-c["ly"].to_numpy()), _f(fnx), _f(fny),
                           _f(ftx), _f(fty)))  # fmt: skip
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


def _vtk(out, L_x, P, C, picked):
    written, pe, ce = [], [], []
    for s, p, c in _groups(P, C, picked):
        t = float(p["t"].iloc[0])
        n = len(p)
        z = ["0.0"] * n
        pts = _inter(_f(p["x"]), _f(p["y"]), z)
        idx = [str(i) for i in range(n)]
        arrays = [
            _array("Radius", _f(p["radius"])),
            _array("Velocity", _inter(_f(p["vx"]), _f(p["vy"]), z), ncomp=3),
            _array("Omega", _f(p["omega"])),
            _array("Mass", _f(p["mass"])),
            _array("Kind", [str(k) for k in p["kind"].tolist()], "Int8"),
            _array("Id", [str(i) for i in p["id"].tolist()], "Int32"),
        ]
        name = f"particles_{s:05d}.vtp"
        _write(out / name, _piece(n, pts, n, 0, idx, [str(i + 1) for i in range(n)],
                                  "PointData", arrays, ' Scalars="Radius"'))  # fmt: skip
        pe.append((t, name))
        written.append(out / name)
        # contacts: each a line from x_p to x_p + l
        rows = np.searchsorted(p["id"].to_numpy(), c["p"].to_numpy())
        x0 = p["x"].to_numpy()[rows] if len(c) else np.empty(0)
        y0 = p["y"].to_numpy()[rows] if len(c) else np.empty(0)
        x1, y1 = x0 + c["lx"].to_numpy(), y0 + c["ly"].to_numpy()
        m = len(c)
        zz = ["0.0"] * m
        cpts = _inter(_f(x0), _f(y0), zz, _f(x1), _f(y1), zz)
        _, _, _, _, fn, ft = _normal_tangential(c)
        fx, fy = c["fx"].to_numpy(), c["fy"].to_numpy()
        carr = [
            _array("Force", _inter(_f(fx), _f(fy), zz), ncomp=3),
            _array("ForceMagnitude", _f(np.hypot(fx, fy))),
            _array("Fn", _f(fn)),
            _array("Ft", _f(ft)),
            _array("P", [str(i) for i in c["p"].tolist()], "Int32"),
            _array("Q", [str(i) for i in c["q"].tolist()], "Int32"),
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
    params, L_x, picked, P, C = _read(run_dir, snapshots)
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
                files = _extxyz(tmp, L_x, P, C, picked)
            elif fmt == "vtk":
                files = _vtk(tmp, L_x, P, C, picked)
            else:
                files = _lammps(tmp, L_x, P, C, picked, step)
    except OutputPathError as exc:
        raise ExportError(f"--out: {exc}") from None
    return [out / f.name for f in files]
