"""granflow vs LAMMPS on the same 2D plane-shear cell, side by side (issue 5).

The cell is the one of ``benchmarks/lammps/shear2d.in`` (parameters of the shared reference
input ``../shared/bench/lammps/shear2d.in``): 4800 free disks, d uniform in [0.8, 1.2], m = d^2,
k_n = 1e5, k_t = 2/7 k_n, gamma_t = 0, mu = 0.5, e_n = 0.5, no gravity, dt = 1e-4, L_x = 60,
dense (nu ~ 0.80, H ~ 79.5), top wall sheared at V_top = 10.

For each repetition and each worker count (1, 2) the script runs granflow (a fresh subprocess
with ``NUMBA_NUM_THREADS`` set: numba compile warm-up, settling run, then ``--steps`` timed
steps) and then LAMMPS (serial, or ``mpirun -np 2``; the "Loop time" of its production run),
so the two codes alternate and see the same machine. Speeds are particle-steps per second
(all particles, walls included, times steps, over the timed seconds). During every timed loop
``/proc/stat`` is read before and after, and the CPU time that other processes used is printed
("others"; of it, "steal" is the time the hypervisor gave to other guests), because the
machines are shared.

LAMMPS comes from PyPI (``lammps[mpi]``) in a benchmark environment outside the repository
(``--bench-dir``, default ``$GRANFLOW_BENCH_DIR`` or ``/tmp/granflow-bench``); it is created
when missing, and if that fails the LAMMPS side is skipped with a message.

    .venv/bin/python benchmarks/vs_lammps.py            # full: 3 repetitions x 20000 steps
    .venv/bin/python benchmarks/vs_lammps.py --quick    # smoke check, a few minutes
    .venv/bin/python benchmarks/vs_lammps.py --skip-lammps --reps 1
    .venv/bin/python benchmarks/vs_lammps.py --memory-only   # peak RSS of a paper-size run
    .venv/bin/python benchmarks/vs_lammps.py --profile       # where a step's time goes

The pieces live beside it: ``lammps_setup.py`` (the LAMMPS installer and one LAMMPS run),
``granflow_bench.py`` (the granflow cell, its cached state and the timed runs, each in a fresh
interpreter), ``machine.py`` (the load of the machine during each timed loop).

Each repetition ends with a paired granflow run: one process times 1 and 2 threads in
alternating chunks of the same trajectory, so that both speeds of the scaling come from the
same seconds of machine time, and between them two independent copies of the cell stepped at
once on the 1-thread driver: their speed over one copy's (C, "machine capacity") is what the
two vCPUs give this code at that moment without any sharing or synchronisation, the ceiling
of the 2-thread scaling.

The last line reads ``ratio granflow/lammps: 1 thread R1, 2 threads R2, scaling S``: medians
over the repetitions of the per-pair ratios, and S = the median over the repetitions of the
paired runs' granflow 2-thread speed / 1-thread speed. The ratio of the separate 1- and
2-thread runs' medians is printed above it: those runs lie ~20 s apart, and this VM's speed
drifts by up to 1.6x on that scale (docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH))
from granflow_bench import print_profile  # noqa: E402
from lammps_setup import (  # noqa: E402, F401  (ensure_lammps: the installer, for other callers)
    DEFAULT_BENCH_DIR,
    LAMMPS_INPUT,
    SHARED_INPUT,
    check_against_shared,
    ensure_lammps,
    run_lammps,
)
from machine import NCPU, cpu_model, load_average  # noqa: E402

REPO = BENCH.parent


# ----------------------------------------------------------------------------- driver


def run_granflow(workers: int, args, mode: str = "time") -> dict:
    """Run one granflow measurement in a fresh interpreter with NUMBA_NUM_THREADS=workers."""
    spec = {
        "mode": mode,
        "threads": workers,
        "steps": args.steps,
        "settle": args.settle,
        "state": str(args.bench_dir / "granflow-state"),
        "quick": args.quick,
    }
    env = dict(os.environ)
    env["NUMBA_NUM_THREADS"] = str(workers)
    env["OMP_NUM_THREADS"] = "1"
    if args.threading_layer != "default":
        env["NUMBA_THREADING_LAYER"] = args.threading_layer
    env.setdefault("PYTHONPATH", str(REPO))
    cmd = [sys.executable, str(BENCH / "granflow_bench.py"), "--worker", json.dumps(spec)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(
            f"granflow worker failed (rc {proc.returncode}):\n{(proc.stdout + proc.stderr)[-3000:]}"
        )
    return json.loads(lines[-1][len("RESULT ") :])


def fmt_rate(r: float) -> str:
    return f"{r / 1e6:6.2f} M"


def describe(res: dict) -> str:
    label = f"{res['code']:8s} {res['workers']} {'thread' if res['code'] == 'granflow' else 'rank'}"
    extra = f", {res['threading_layer']}" if res["code"] == "granflow" else ""
    return (
        f"{label:18s} {fmt_rate(res['rate'])} particle-steps/s  ({res['particles']} particles x "
        f"{res['steps']} steps in {res['seconds']:.2f} s, others {100 * res['others']:.0f} %"
        f" (steal {100 * res.get('steal', float('nan')):.0f} %){extra})"
    )


def describe_paired(res: dict) -> str:
    return (
        f"{'granflow 1+2 paired':18s} 1 thread {fmt_rate(res['rate_1'])}, 2 threads "
        f"{fmt_rate(res['rate_2'])}, scaling {res['scaling']:.2f}  ({res['particles']} particles"
        f" x {res['steps']} steps per thread count in {res['chunks']} alternating chunks, "
        f"{res['seconds']:.2f} s; per chunk pair {spread(res['chunk_scalings'])}; machine "
        f"capacity C = {res['capacity']:.2f} (two 1-thread copies at once / one), S/C = "
        f"{res['scaling'] / res['capacity']:.2f}; "
        f"others {100 * res['others']:.0f} % (steal {100 * res['steal']:.0f} %), "
        f"{res['threading_layer']})"
    )


def spread(values: list[float]) -> str:
    return f"median {statistics.median(values):.2f} (min {min(values):.2f}, max {max(values):.2f})"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20000, help="timed steps per run [20000]")
    p.add_argument(
        "--settle", type=int, default=10000, help="granflow sheared steps before timing [10000]"
    )
    p.add_argument("--lammps-settle", type=int, default=10000, help="LAMMPS nsettle [10000]")
    p.add_argument("--reps", type=int, default=3, help="repetitions of each pair of runs [3]")
    p.add_argument("--workers", default="1,2", help="worker counts, comma-separated [1,2]")
    p.add_argument("--skip-lammps", action="store_true", help="time granflow only")
    p.add_argument("--lammps-model", default="hooke", choices=["hooke", "granular"])
    p.add_argument("--lammps-input", type=Path, default=LAMMPS_INPUT)
    p.add_argument("--bench-dir", type=Path, default=DEFAULT_BENCH_DIR)
    p.add_argument("--quick", action="store_true", help="smoke check: 1 rep of 1000 steps")
    p.add_argument("--no-memory", action="store_true", help="skip the paper-size memory run")
    p.add_argument("--memory-only", action="store_true", help="only the paper-size memory run")
    p.add_argument(
        "--profile", action="store_true", help="only the granflow step profile (phase counters)"
    )
    p.add_argument(
        "--threading-layer",
        default="default",
        choices=["default", "omp", "workqueue", "tbb"],
        help="NUMBA_THREADING_LAYER of the granflow runs [default: numba's choice]",
    )
    p.add_argument("--json", type=Path, help="also write every result to this JSON file")
    args = p.parse_args(argv)
    if args.quick:
        args.steps, args.settle, args.lammps_settle, args.reps = 1000, 500, 500, 1
    args.bench_dir = args.bench_dir.resolve()
    if args.bench_dir == REPO or REPO in args.bench_dir.parents:
        p.error(f"--bench-dir {args.bench_dir} is inside the repository; choose one outside")
    workers = [int(w) for w in args.workers.split(",")]

    print(f"granflow vs LAMMPS, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print(f"machine: {NCPU} CPUs, {cpu_model()}; load average {load_average()}")
    results: list[dict] = []
    if args.profile:
        print("preparing the dense granflow state (once, cached) ...", flush=True)
        print(f"granflow state: {run_granflow(max(workers), args, mode='prepare')['summary']}")
        profiles = [run_granflow(w, args, mode="profile") for w in workers]
        for prof in profiles:
            print_profile(prof)
        if args.json:
            args.json.write_text(json.dumps({"profiles": profiles}, indent=2) + "\n")
        return 0
    if not args.memory_only:
        lmp = None
        if not args.skip_lammps:
            check_against_shared(args.lammps_input, SHARED_INPUT)
            lmp = ensure_lammps(args.bench_dir)
        print("preparing the dense granflow state (once, cached) ...", flush=True)
        prep = run_granflow(max(workers), args, mode="prepare")
        print(f"granflow state: {prep['summary']}", flush=True)
        for rep in range(1, args.reps + 1):
            for w in workers:
                res = run_granflow(w, args)
                res["rep"] = rep
                results.append(res)
                print(f"rep {rep}  {describe(res)}", flush=True)
                if lmp is not None:
                    with tempfile.TemporaryDirectory(dir=args.bench_dir, prefix="lmp-") as d:
                        res = run_lammps(lmp, w, args, Path(d))
                    res["rep"] = rep
                    results.append(res)
                    print(f"rep {rep}  {describe(res)}", flush=True)
            if 1 in workers and 2 in workers:
                res = run_granflow(2, args, mode="paired")
                res["rep"] = rep
                results.append(res)
                print(f"rep {rep}  {describe_paired(res)}", flush=True)
    memory = None
    if args.memory_only or not args.no_memory:
        memory = run_granflow(1, args, mode="memory")
        print(f"memory: {memory['summary']}", flush=True)
    if args.json:
        args.json.write_text(json.dumps({"results": results, "memory": memory}, indent=2) + "\n")
    if args.memory_only:
        return 0
    return summarize(results, workers)


def summarize(results: list[dict], workers: list[int]) -> int:
    def rates(code, w):
        return {r["rep"]: r["rate"] for r in results if r["code"] == code and r["workers"] == w}

    medians = {}
    print("\nsummary (particle-steps/s; ratio = granflow / LAMMPS per pair of runs):")
    for w in workers:
        g, lm = rates("granflow", w), rates("lammps", w)
        line = f"{w} worker(s): granflow {fmt_rate(statistics.median(g.values()))}"
        if lm:
            ratios = [g[k] / lm[k] for k in g if k in lm]
            medians[w] = statistics.median(ratios)
            line += f", LAMMPS {fmt_rate(statistics.median(lm.values()))}, ratio {spread(ratios)}"
        print(line)
    g1, g2 = rates("granflow", 1), rates("granflow", 2)
    if g1 and g2:
        print(
            "granflow 2-thread / 1-thread, separate runs ~20 s apart: "
            f"{spread([g2[k] / g1[k] for k in g1 if k in g2])}; ratio of the medians "
            f"{statistics.median(g2.values()) / statistics.median(g1.values()):.2f}"
        )
    paired = [r["scaling"] for r in results if r["workers"] == "1+2"]
    scaling = None
    if paired:
        scaling = statistics.median(paired)
        print(f"granflow 2-thread / 1-thread, alternating chunks of one run (S): {spread(paired)}")
        capacity = [r["capacity"] for r in results if r["workers"] == "1+2"]
        efficiency = [r["scaling"] / r["capacity"] for r in results if r["workers"] == "1+2"]
        print(
            "machine capacity in the same seconds, two independent 1-thread copies at once / "
            f"one alone (C): {spread(capacity)}; S / C: {spread(efficiency)}"
        )

    def f(x):
        return "n/a" if x is None else f"{x:.2f}"

    print(
        f"ratio granflow/lammps: 1 thread {f(medians.get(1))}, 2 threads {f(medians.get(2))}, "
        f"scaling {f(scaling)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
