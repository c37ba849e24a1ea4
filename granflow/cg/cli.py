"""``granflow average`` and ``granflow layering``: the CLI of :mod:`granflow.cg`.

Both write one Parquet table atomically (:func:`granflow._io.write_parquet_atomic`) and return an
exit code: 0 on success, 2 on a bad run directory or bad option (message on stderr).
"""

import argparse
import sys

from granflow._io import write_parquet_atomic
from granflow.cg.rundir import RunDirError


def _average_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="granflow average",
        description="Coarse-grain a run directory into profiles (Artoni & Richard 2015).",
    )
    ap.add_argument("run_dir", help="run directory (run.json, particles/contacts.parquet)")
    ap.add_argument("--window", type=float, nargs="+", default=[1.0, 2.0, 5.0],
                    help="full widths W of the weighting function (d); default 1 2 5")  # fmt: skip
    ap.add_argument("--method", nargs="+", default=["babic", "artoni"],
                    choices=["babic", "artoni"], help="fluctuation decomposition(s)")  # fmt: skip
    ap.add_argument("--kernel", default="heaviside", choices=["heaviside", "lucy", "gaussian"])
    ap.add_argument("--dy", type=float, default=0.1, help="grid spacing (d); default 0.1")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    ap.add_argument("--out", required=True, help="output Parquet file")
    return ap


def _layering_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="granflow layering",
        description="Solid fraction on lines, slices and windows (paper Fig. 7).",
    )
    ap.add_argument("run_dir")
    ap.add_argument("--dy", type=float, default=0.1, help="grid spacing (d); default 0.1")
    ap.add_argument("--slice-width", type=float, default=1.0, help="slab width (d); default 1")
    ap.add_argument("--window", type=float, default=1.0, help="window width W (d); default 1")
    ap.add_argument("--out", required=True, help="output Parquet file")
    return ap


def _threads(n) -> None:
    if n is not None:
        from granflow._numba import set_threads

        set_threads(n)


def _write(name, compute, out) -> int:
    """Compute the table and write it atomically; on a bad input return 2 with a message."""
    try:
        df = compute()
    except (RunDirError, ValueError) as exc:
        print(f"granflow {name}: {exc}", file=sys.stderr)
        return 2
    write_parquet_atomic(df, out)
    print(f"granflow {name}: {len(df)} rows -> {out}")
    return 0


def average_main(argv=None) -> int:
    """Entry point of ``granflow average``; returns the exit code."""
    args = _average_parser().parse_args(argv)
    from granflow.cg.fields import average

    _threads(args.threads)
    return _write(
        "average",
        lambda: average(args.run_dir, windows=args.window, methods=args.method,
                        kernel=args.kernel, dy=args.dy),
        args.out,
    )  # fmt: skip


def layering_main(argv=None) -> int:
    """Entry point of ``granflow layering``; returns the exit code."""
    args = _layering_parser().parse_args(argv)
    from granflow.cg.layering import layering

    return _write(
        "layering",
        lambda: layering(args.run_dir, dy=args.dy, slice_width=args.slice_width,
                         window=args.window),
        args.out,
    )  # fmt: skip
