"""``granflow import lammps`` and ``granflow export``: the CLI of :mod:`granflow.io`.

Exit codes: 0 success, 2 bad input (a message naming the file, line or option on stderr, no
traceback; nothing is left half-written).
"""

from __future__ import annotations

import argparse
import sys
import warnings

from granflow.config import time_step_arg
from granflow.io.dump import InteropError


def _import_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="granflow import lammps",
        description="Turn a LAMMPS/LIGGGHTS run (a 'dump custom' per-atom dump and a 'dump local' "
        "per-contact dump, matched by timestep) into a granflow run directory.",
        epilog="Per-atom columns by name: id type x y (or xu yu, xs ys) vx vy omegaz radius "
        "(or diameter) mass. Per-contact columns: by default the first eight of 'ITEM: ENTRIES' "
        "are p q dx dy fnx fny ftx fty (the recipe: compute pl all pair/local dx dy fx fy p1 p2 "
        "cutoff radius; compute pp all property/local patom1 patom2 cutoff radius; dump d2 all "
        "local N pairs.dump c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4] c_pl[5] c_pl[6]). "
        "3D (spheres; the atoms' z varies, or --dimension 3; box periodic in x and z): per atom "
        "also z vz omegax omegay omegaz and mass or density; per contact the first eleven are "
        "p q dx dy dz fnx fny fnz ftx fty ftz (pair/local dx dy dz fx fy fz p1 p2 p3). "
        "See docs/interop.md.",
    )
    ap.add_argument("atoms", nargs="+", metavar="ATOMS_DUMP",
                    help="per-atom dump file(s) or glob(s), plain or .gz")  # fmt: skip
    ap.add_argument("--pairs", nargs="+", required=True, metavar="PAIRS_DUMP",
                    help="per-contact 'dump local' file(s) or glob(s)")  # fmt: skip
    ap.add_argument("--out", required=True, metavar="RUN_DIR", help="new run directory")
    ap.add_argument("--kind", action="append", default=[], metavar="TYPE=KIND",
                    help="atom type of wall particles: TYPE=bottom|top|flowing (repeat); "
                    "other types are flowing; a run needs a bottom and a top wall")  # fmt: skip
    ap.add_argument("--no-walls", action="store_true",
                    help="accept a run without bottom or top wall atoms (a free surface, a "
                    "periodic box); default: refuse it")  # fmt: skip
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--dt", type=float, help="time step (t = timestep x dt)")
    g.add_argument("--log", help="LAMMPS log file whose 'timestep' command gives dt")
    ap.add_argument("--pair-columns", metavar="NAME=HEADER,...",
                    help="map p,q,dx,dy,fnx,fny,ftx,fty (3D: and dz,fnz,ftz) to 'ITEM: "
                    "ENTRIES' names, e.g. p=c_pp[1],q=c_pp[2],fnx=c_pl[3],fny=c_pl[4],"
                    "ftx=c_pl[5],fty=c_pl[6]; p q fnx fny (3D: fnz) required")  # fmt: skip
    ap.add_argument("--liggghts-pairs", metavar="'COMPUTE_ID [KEYWORD ...]'",
                    help="the pairs dump holds the columns c_ID[k] of a LIGGGHTS 'compute ID "
                    "all pair/gran/local KEYWORD ...' (keywords as in the compute, e.g. "
                    "'cpgl id force force_normal force_tangential'; none: its default set); "
                    "instead of --pair-columns")  # fmt: skip
    ap.add_argument(
        "--dimension",
        type=int,
        choices=[2, 3],
        help="2 or 3 (default: 3 when the atoms' z varies in the first snapshot)",
    )
    ap.add_argument("--drop-truncated", action="store_true",
                    help="drop a truncated last snapshot with a warning "
                    "(default: refuse it)")  # fmt: skip
    return ap


def import_main(argv=None) -> int:
    """Entry point of ``granflow import``; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: granflow import lammps ATOMS_DUMP... --pairs PAIRS_DUMP... --out RUN_DIR "
              "[--kind TYPE=bottom|top|flowing ...] [--no-walls] [--dt DT | --log LOG] "
              "[--pair-columns NAME=HEADER,... | --liggghts-pairs 'ID KEYWORD...'] "
              "[--dimension 2|3]\n\nformats: lammps (LAMMPS and LIGGGHTS text dumps); "
              "'granflow import lammps --help' lists the options.")  # fmt: skip
        return 0 if argv else 2
    if argv[0] != "lammps":
        print(f"granflow import: unknown format {argv[0]!r} (expected 'lammps')", file=sys.stderr)
        return 2
    args = _import_parser().parse_args(argv[1:])
    from granflow.io.lammps import import_lammps

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            meta = import_lammps(args.atoms, args.pairs, args.out, kinds=args.kind, dt=args.dt,
                                 log=args.log, pair_columns=args.pair_columns,
                                 drop_truncated=args.drop_truncated, quiet=False,
                                 no_walls=args.no_walls, dimension=args.dimension,
                                 liggghts_pairs=args.liggghts_pairs)  # fmt: skip
    except InteropError as exc:
        print(f"granflow import lammps: error: {exc}", file=sys.stderr)
        return 2
    ndrop = meta["dropped"]["zero_force_pairs"]
    lz = f", L_z = {meta['L_z']:g} (3D)" if "L_z" in meta else ""
    print(f"granflow import lammps: {meta['n_snapshots']} snapshots, L_x = {meta['L_x']:g}{lz}, "
          f"{ndrop} zero-force pairs dropped -> {args.out}")  # fmt: skip
    return 0


def _export_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="granflow export",
        description="Write snapshots of a run directory for OVITO (extxyz + a dump local of the "
        "contacts, or LAMMPS dumps) or ParaView (VTK XML PolyData + .pvd time series).",
        epilog="See docs/interop.md for what each format holds.",
    )
    ap.add_argument("run_dir", help="run directory (run.json, particles/contacts.parquet)")
    ap.add_argument("--format", required=True, choices=["extxyz", "lammps", "vtk"])
    ap.add_argument("--out", required=True, metavar="DIR", help="output directory")
    ap.add_argument("--snapshots", metavar="RANGE",
                    help="snapshots by position, Python slice syntax: 5, -1, 0:10, ::4 "
                    "(default: all)")  # fmt: skip
    ap.add_argument("--dt", type=time_step_arg,
                    help="time step for LAMMPS timesteps (default: dt of run.json); in "
                    "[1e-15, 1e6]")  # fmt: skip
    return ap


def export_main(argv=None) -> int:
    """Entry point of ``granflow export``; returns the exit code."""
    args = _export_parser().parse_args(argv)
    from granflow.io.export import export

    try:
        files = export(args.run_dir, args.format, args.out, snapshots=args.snapshots, dt=args.dt)
    except InteropError as exc:
        print(f"granflow export: error: {exc}", file=sys.stderr)
        return 2
    print(f"granflow export: {len(files)} files -> {args.out}")
    return 0
