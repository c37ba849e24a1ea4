"""``granflow simulate [CONFIG.yaml] --out RUN_DIR [--set key=value ...] [--engine lammps
[--ranks N] [--lmp PATH] [--launcher CMD]]``.

``--engine lammps`` runs the same protocol with LAMMPS (:mod:`granflow.engines.lammps`).

Without a config file the paper's defaults are used; ``--set`` overrides single parameters
(values parsed as YAML scalars; a key given twice is refused). Exit codes: 0 success (or the
run directory was already complete), 2 bad parameters, a bad ``--out`` (also one in use by
another ``granflow simulate``), a damaged run directory or a run that would not fit in memory
(nothing was run), 3 blow-up (the message says whether a checkpoint of before it is kept)
or, with ``--engine lammps``, a failed LAMMPS process (the message has its log's tail),
130 / 143 interrupted by SIGINT / SIGTERM (a checkpoint of that moment is written; the same
command continues the run). Every error is one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import sys

from granflow.config import PARAMETERS, ConfigError, make_config, parse_value
from granflow.engines import ENGINES


def _parameter_table() -> str:
    lines = ["parameters (name, default, unit: description; allowed):"]
    for name, (default, unit, desc, check) in PARAMETERS.items():
        d = (
            "null"
            if default is None
            else (f"{default:g}" if isinstance(default, float) else str(default))
        )
        lines.append(f"  {name:<22} {d:<12} [{unit}]  {desc}; {check.describe()}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="granflow simulate",
        description="Constant-pressure plane shear of frictional disks between bumpy walls "
        "(Artoni & Richard 2015, section IV.A): preparation, steady state, production; writes "
        "a run directory (run.json, particles/contacts/timeseries.parquet).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=_parameter_table(),
    )
    p.add_argument("config", nargs="?", help="YAML file with parameters (default: paper values)")
    p.add_argument(
        "--out", required=True, help="run directory to write (resumed if it holds a checkpoint)"
    )
    p.add_argument(
        "--set",
        nargs="+",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override parameters, e.g. --set N=300 L_x=20",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="granflow",
        help="granflow's DEM (default) or LAMMPS (pip install -e '.[lammps]'; docs/interop.md): "
        "the same protocol and run directory",
    )
    p.add_argument(
        "--ranks",
        type=int,
        metavar="N",
        help="--engine lammps: MPI ranks (mpirun -np N; default: the threads parameter)",
    )
    p.add_argument(
        "--lmp",
        metavar="PATH",
        help="--engine lammps: your own LAMMPS executable (a path or a name on PATH, e.g. a "
        "cluster module's lmp; default: $GRANFLOW_LMP, else the lammps extra's wheel)",
    )
    p.add_argument(
        "--launcher",
        metavar="CMD",
        help="--engine lammps: the command that starts the ranks, {ranks} replaced by N, e.g. "
        "'srun -n {ranks}' (default: mpirun -launcher fork -np N; lmp alone for one rank)",
    )
    return p


def parse_overrides(items) -> dict:
    """``--set`` words (one list per ``--set``) as a dict; a key given twice is refused, as in
    a config file (keeping the last value would hide the first)."""
    out, given = {}, {}
    for group in items:
        for item in group:
            if "=" not in item:
                raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
            key, value = item.split("=", 1)
            key = key.strip()
            if key in given:
                raise ConfigError(
                    f"--set: key {key!r} given twice ({given[key]!r} and {item!r}); expected "
                    "each key once"
                )
            given[key] = item
            out[key] = parse_value(value.strip())
    return out


def _blow_up_note(out) -> str:
    """What a blow-up left in the run directory ``out``: the truth about its checkpoint."""
    from pathlib import Path

    from granflow.dem.checkpoint import CHECKPOINT_DIR

    ck = Path(out) / CHECKPOINT_DIR
    if (ck / "meta.json").is_file():
        return (f"the checkpoint {ck} of before the blow-up is intact, but continuing it with "
                "the same parameters repeats the blow-up: delete it or use another --out "
                "with other parameters (a smaller dt, ...)")  # fmt: skip
    return f"no checkpoint had been written, so {out} holds nothing to continue from"


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from granflow._io import OutputPathError
    from granflow._memory import MemoryEstimateError
    from granflow.dem.runner import Interrupted, run
    from granflow.dem.system import BlowUpError
    from granflow.engines import lammps

    if args.ranks is not None and (args.engine != "lammps" or args.ranks < 1):
        print("granflow simulate: error: --ranks N (N >= 1) is an option of --engine lammps",
              file=sys.stderr)  # fmt: skip
        return 2
    for option, value in (("--lmp", args.lmp), ("--launcher", args.launcher)):
        if value is not None and args.engine != "lammps":
            print(f"granflow simulate: error: {option} is an option of --engine lammps",
                  file=sys.stderr)  # fmt: skip
            return 2
    try:
        cfg = make_config(parse_overrides(args.set), path=args.config)
        show = cfg["progress"] and not args.no_progress
        if args.engine == "lammps":
            out = lammps.run(
                cfg,
                args.out,
                ranks=args.ranks,
                launcher=args.launcher,
                executable=args.lmp,
                progress=show,
            )
        else:
            out = run(cfg, args.out, progress=show)
    except (ConfigError, OutputPathError, MemoryEstimateError) as exc:
        print(f"granflow simulate: error: {exc}", file=sys.stderr)
        return 2
    except lammps.LammpsFailed as exc:  # the newest restart is kept
        print(f"granflow simulate: error: {exc}", file=sys.stderr)
        return 3
    except BlowUpError as exc:
        print(f"granflow simulate: error: {exc}; {_blow_up_note(args.out)}", file=sys.stderr)
        return 3
    except Interrupted as exc:
        print(f"granflow simulate: {exc}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print("granflow simulate: interrupted (SIGINT); the last checkpoint, if any, is intact:"
              " run the same command again to continue", file=sys.stderr)  # fmt: skip
        return 130
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
