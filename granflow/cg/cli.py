"""``granflow average`` and ``granflow layering``: the CLI of :mod:`granflow.cg`.

Both read the run directory with :func:`granflow.rundir.read_run` (the one reader of the
contract), write one Parquet table atomically (:func:`granflow._io.write_parquet_atomic`) and
return an exit code: 0 on success, 2 on a bad run directory or bad option (one line on stderr
naming the file, column or option and what was expected; nothing is written). ``--out`` is
checked before any work: not empty, not a directory, writable, and not a file of the input run
directory.
"""

import argparse
import math
import sys

from granflow._io import check_output_file, write_parquet_atomic


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _int_at_least(lowest: int):
    """An argparse type: an integer >= ``lowest``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < lowest:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lowest}, got {text!r}")
        return value

    return parse


_positive_int = _int_at_least(1)
_nonnegative_int = _int_at_least(0)


def _average_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="granflow average",
        description="Coarse-grain a run directory into profiles (Artoni & Richard 2015).",
    )
    ap.add_argument("run_dir", help="run directory (run.json, particles/contacts.parquet)")
    ap.add_argument("--window", type=_positive_float, nargs="+", default=[1.0, 2.0, 5.0],
                    help="full widths W of the weighting function (d); default 1 2 5")  # fmt: skip
    ap.add_argument("--method", nargs="+", default=["babic", "artoni"],
                    choices=["babic", "artoni"], help="fluctuation decomposition(s)")  # fmt: skip
    ap.add_argument("--kernel", default="heaviside", choices=["heaviside", "lucy", "gaussian"])
    ap.add_argument("--dy", type=_positive_float, default=0.1,
                    help="grid spacing (d); default 0.1")  # fmt: skip
    ap.add_argument("--threads", type=_positive_int, default=None,
                    help="numba threads (default: all)")  # fmt: skip
    ap.add_argument("--chunk-snapshots", type=_nonnegative_int, default=None,
                    help="read the run this many snapshots at a time (two sweeps, bounded "
                         "memory); default: all at once when it fits in 1 GB, else chunks "
                         "that do; 0: all at once")  # fmt: skip
    ap.add_argument("--out", required=True, help="output Parquet file")
    return ap


def _layering_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="granflow layering",
        description="Solid fraction on lines, slices and windows (paper Fig. 7).",
    )
    ap.add_argument("run_dir")
    ap.add_argument("--dy", type=_positive_float, default=0.1,
                    help="grid spacing (d); default 0.1")  # fmt: skip
    ap.add_argument("--slice-width", type=_positive_float, default=1.0,
                    help="slab width (d); default 1")  # fmt: skip
    ap.add_argument("--window", type=_positive_float, default=1.0,
                    help="window width W (d); default 1")  # fmt: skip
    ap.add_argument("--out", required=True, help="output Parquet file")
    return ap


def _threads(name, n) -> None:
    if n is not None:
        from granflow._numba import set_threads

        used = set_threads(n)
        if used < n:
            import numba

            print(f"granflow {name}: warning: --threads {n} but numba has "
                  f"{numba.config.NUMBA_NUM_THREADS} (NUMBA_NUM_THREADS): running with {used}",
                  file=sys.stderr)  # fmt: skip


def _write(name, compute, args) -> int:
    """Check --out, compute the table and write it atomically; on a bad input return 2 with a
    one-line message."""
    try:
        check_output_file(args.out, "--out", protect=[args.run_dir])
        _threads(name, getattr(args, "threads", None))
        df = compute()
    except ValueError as exc:  # RunDirError, OutputPathError, MemoryEstimateError, bad option
        print(f"granflow {name}: error: {exc}", file=sys.stderr)
        return 2
    write_parquet_atomic(df, args.out)
    print(f"granflow {name}: {len(df)} rows -> {args.out}")
    return 0


def average_main(argv=None) -> int:
    """Entry point of ``granflow average``; returns the exit code."""
    args = _average_parser().parse_args(argv)
    from granflow.cg.fields import average
    from granflow.cg.stream import open_run

    return _write(
        "average",
        lambda: average(open_run(args.run_dir, (2, 3), args.chunk_snapshots), windows=args.window,
                        methods=args.method,
                        kernel=args.kernel, dy=args.dy),
        args,
    )  # fmt: skip


def layering_main(argv=None) -> int:
    """Entry point of ``granflow layering``; returns the exit code."""
    args = _layering_parser().parse_args(argv)
    from granflow.cg.layering import layering
    from granflow.rundir import read_run

    return _write(
        "layering",
        lambda: layering(read_run(args.run_dir), dy=args.dy, slice_width=args.slice_width,
                         window=args.window),
        args,
    )  # fmt: skip
