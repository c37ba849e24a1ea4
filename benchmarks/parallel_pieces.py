"""What each piece of the parallel machinery buys: variants alternated in one process.

From one dense state of the benchmark cell (``benchmarks/granflow_bench.py``'s cached state,
4900 disks, V_top = 10), each round runs ``--steps`` steps of every variant from the same
starting state, in an order that rotates from round to round, and prints the median over
the rounds of each variant's time per step relative to the default 2-thread driver (per
round, so that the machine's drift between rounds cancels):

* ``2 threads`` - the one-region driver as shipped (block stealing, list build on all threads);
* ``2 threads, no stealing`` - a waiting thread spins instead of taking blocks;
* ``2 threads, list build by thread 0`` - the build's rows and entries by one thread;
* ``1 thread`` - the serial driver (its ratio is 1/S, the 2-thread scaling).

The trajectories of all variants are the same bit for bit (checked at the end of each round).

    .venv/bin/python benchmarks/parallel_pieces.py [--steps 4000] [--rounds 8]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from granflow_bench import load_simulation  # noqa: E402
from machine import cpu_busy_seconds, cpu_steal_seconds, others_fraction, own_cpu_seconds  # noqa: E402, I001

DEFAULT_STATE = "/tmp/granflow-bench/granflow-state"
VARIANTS = ("2 threads", "2 threads, no stealing", "2 threads, list build by thread 0", "1 thread")


def run_variant(name: str, state: dict, steps: int, law):
    import numpy as np

    from granflow.dem.system import System

    s = System.from_state_dict(state)
    threads = 1 if name == "1 thread" else 2
    if "no stealing" in name:
        s.steal = False
    if "thread 0" in name:  # a cell buffer too small to share: thread 0 builds alone
        original = s._work

        def alone(nth, prof=None):
            w = original(nth, prof)
            return w._replace(bs=w.bs._replace(cstart=np.empty(8, np.int64)))

        s._work = alone
    t0 = time.perf_counter()
    s.advance(steps, law=law, threads=threads)
    return time.perf_counter() - t0, s


def main(argv=None) -> int:
    import numba
    import numpy as np

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=4000, help="steps per variant and round")
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--settle", type=int, default=4000, help="steps before the first round")
    p.add_argument("--state", default=DEFAULT_STATE, help="cached state (granflow_bench.py)")
    args = p.parse_args(argv)
    if numba.config.NUMBA_NUM_THREADS < 2:
        p.error("needs 2 numba threads")
    sim = load_simulation({"state": args.state, "threads": 2})
    for threads in (1, 2):
        sim.system.advance(10, threads=threads)  # compile / cache load
    sim.advance(args.settle)
    state = sim.system.state_dict()
    for name in VARIANTS:  # warm-up of each variant's path
        run_variant(name, state, 200, sim.law)
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"parallel pieces, {when}: {sim.n_particles} disks, {args.steps} steps per variant, "
          f"{args.rounds} rounds")  # fmt: skip
    ratios = {name: [] for name in VARIANTS}
    per_step = {name: [] for name in VARIANTS}
    busy0, cpu0, steal0, t00 = (cpu_busy_seconds(), own_cpu_seconds(), cpu_steal_seconds(),
                                time.perf_counter())  # fmt: skip
    for k in range(args.rounds):
        order = VARIANTS[k % len(VARIANTS) :] + VARIANTS[: k % len(VARIANTS)]
        took, ends = {}, {}
        for name in order:
            took[name], ends[name] = run_variant(name, state, args.steps, sim.law)
        ref = ends["2 threads"]
        for name in VARIANTS:
            if not np.array_equal(ends[name].P, ref.P):
                raise RuntimeError(f"{name}: trajectory differs from the default driver")
            ratios[name].append(took[name] / took["2 threads"])
            per_step[name].append(1e6 * took[name] / args.steps)
        print(f"round {k + 1}: " + ", ".join(f"{n} {1e6 * took[n] / args.steps:.1f} us"
                                             for n in VARIANTS), flush=True)  # fmt: skip
    wall = time.perf_counter() - t00
    others = others_fraction(cpu_busy_seconds() - busy0, own_cpu_seconds() - cpu0, wall)
    steal = others_fraction(cpu_steal_seconds() - steal0, 0.0, wall)
    print(f"machine: others {100 * others:.0f} % of the cores, steal {100 * steal:.0f} %")
    for name in VARIANTS:
        r = ratios[name]
        us = statistics.median(per_step[name])
        print(f"{name:36s} {us:7.1f} us/step; time / default: median "
              f"{statistics.median(r):.3f} (min {min(r):.3f}, max {max(r):.3f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
