"""``granflow simulate [CONFIG.yaml] --out RUN_DIR [--set key=value ...]``.

Without a config file the paper's defaults are used; ``--set`` overrides single parameters
(values parsed as YAML scalars). Exit codes: 0 success (or the run directory was already
complete), 2 bad parameters, a bad ``--out``, a damaged run directory or a run that would not
fit in memory (nothing was run), 3 blow-up (the last checkpoint is intact), 130 / 143
interrupted by SIGINT / SIGTERM (a checkpoint of that moment is written; the same command
continues the run). Every error is one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import sys

from granflow.config import PARAMETERS, ConfigError, make_config, parse_value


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
    return p


def parse_overrides(items) -> dict:
    out = {}
    for group in items:
        for item in group:
            if "=" not in item:
                raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
            key, value = item.split("=", 1)
            out[key.strip()] = parse_value(value.strip())
    return out


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from granflow._io import OutputPathError
    from granflow._memory import MemoryEstimateError
    from granflow.dem.simulation import Interrupted, run
    from granflow.dem.system import BlowUpError

    try:
        cfg = make_config(parse_overrides(args.set), path=args.config)
        out = run(cfg, args.out, progress=(cfg["progress"] and not args.no_progress))
    except (ConfigError, OutputPathError, MemoryEstimateError) as exc:
        print(f"granflow simulate: error: {exc}", file=sys.stderr)
        return 2
    except BlowUpError as exc:
        print(f"granflow simulate: error: {exc}; the last checkpoint is intact", file=sys.stderr)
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
