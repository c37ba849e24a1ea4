"""Cost of the coarse graining: all three windows x both methods on a paper-size run.

Usage::

    python benchmarks/cg_cost.py [RUN_DIR] [--sim-seconds S] [--threads T] [--kernel K]

Without ``RUN_DIR`` a synthetic paper-size run is built in a temporary directory (3000 flowing
disks in L_x = 60, H = 84, 256 snapshots, ~6000 contacts per snapshot; tests/cg_synthetic.py).
Prints the read time, the first-call time (numba compilation, cached on disk afterwards) and the
steady time of ``average(windows=(1, 2, 5), methods=("babic", "artoni"))``; with the run's
simulation wall time (``--sim-seconds``, or ``wall_seconds_last_session`` of run.json) it prints
the ratio, which issue 3 wants below 10 %.
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", nargs="?")
    ap.add_argument("--sim-seconds", type=float, default=None)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--kernel", default="heaviside")
    ap.add_argument("--snapshots", type=int, default=256, help="synthetic run only")
    args = ap.parse_args(argv)

    from granflow._numba import set_threads
    from granflow.cg import average
    from granflow.rundir import read_run

    if args.threads:
        print(f"threads: {set_threads(args.threads)}")
    tmp = None
    if args.run_dir is None:
        from cg_synthetic import shear_run

        tmp = tempfile.TemporaryDirectory(prefix="cg_cost_")
        t0 = time.perf_counter()
        run_dir = shear_run(Path(tmp.name), n=3000, L_x=60.0, H=84.0, gamma_dot=100 / 84,
                            y_ref=0.0, sigma=(1.0, 1.0), n_snapshots=args.snapshots, seed=0,
                            contacts_per_snapshot=6000, cutoff=1.5)  # fmt: skip
        print(f"synthetic run built in {time.perf_counter() - t0:.1f} s")
    else:
        run_dir = Path(args.run_dir)
    t0 = time.perf_counter()
    run = read_run(run_dir)
    t_read = time.perf_counter() - t0
    n_part = int(run.arrays.poff[-1])
    n_cont = int(run.arrays.coff[-1])
    S = run.n_snapshots
    print(f"run: {S} snapshots, {n_part / S:.0f} disks and {n_cont / S:.0f} contacts per snapshot")
    print(f"read + validate: {t_read:.2f} s")
    kw = {"windows": (1, 2, 5), "methods": ("babic", "artoni"), "kernel": args.kernel}
    t0 = time.perf_counter()
    average(run, **kw)
    t_first = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    df = average(run, **kw)
    t_avg, c_avg = time.perf_counter() - t0, time.process_time() - c0
    print(f"average, first call (incl. numba compile/cache load): {t_first:.2f} s")
    print(f"average, 3 windows x 2 methods: {t_avg:.2f} s wall, {c_avg:.2f} s CPU "
          f"(all threads; {len(df)} rows)")  # fmt: skip
    per = t_avg / (n_part + n_cont) / 6 * 1e9
    print(f"cost per (disk or contact) x snapshot x (window, method): {per:.0f} ns")
    from granflow.cg.fields import fields_with_errors, sums

    for W in (1, 2, 5):
        series = sums(run, W, args.kernel, 0.1, ["artoni"])["artoni"]
        _, _, lev = fields_with_errors(series, 0.1, "artoni")
        summary = ", ".join(
            f"{n} {np.median(lev[n]):.0f} [{np.min(lev[n])}-{np.max(lev[n])}]"
            for n in ("rho", "vx", "eps", "Tc_yy")
        )
        print(f"blocking level (median [range] over y), W = {W}, artoni: {summary}")
    sim = args.sim_seconds
    if sim is None:
        f = Path(run_dir) / "run.json"
        sim = json.loads(f.read_text()).get("wall_seconds_last_session") if f.exists() else None
    if sim:
        total = t_read + t_avg
        print(f"simulation wall time: {sim:.1f} s; (read + average) / simulation = "
              f"{100 * total / sim:.2f} %")  # fmt: skip
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
