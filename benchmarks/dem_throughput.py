"""DEM throughput: particle-steps per second of the paper-size cell at V_top = 10, 1 and 2 threads.

The cell is the one of ``../shared/bench/lammps/shear2d.in`` (issue 5): 4920 disks (4820 flowing
+ 2 x 50 wall disks), L_x = 60, dense (H about 84), sheared at V_top = 10 with the paper's
pressure control. The packing is prepared quickly (prescribed compression of the lattice
without shear, then the preparation wall law of :mod:`granflow.dem.simulation` with the shear
on), then settled with the paper's g_p; after that the script times ``--steps`` steps at 1 and
at 2 numba threads,
alternating, ``--repeats`` times, and prints the median (min, max) particle-steps per second.

    .venv/bin/python benchmarks/dem_throughput.py [--steps 20000] [--repeats 3]

``--state FILE`` stores the prepared state (and reuses it if it exists). Needs
``NUMBA_NUM_THREADS >= 2`` for the 2-thread figure (the default on a 2-core machine).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from granflow._numba import set_threads
from granflow.dem.simulation import Simulation
from granflow.dem.system import System
from granflow.dem.wall import WallLaw

N_FLOW = 4820  # + 100 wall disks = 4920, the LAMMPS reference cell


def prepare(sim: Simulation, settle: float, log=print) -> None:
    s = sim.system
    dt = s.dt
    vtop = s.param("V_top")
    # 1. prescribed compression at 2 d per time unit, walls not sheared, to solid fraction 0.76
    s.set_shear_speed(0.0)
    s.set_compression_speed(-2.0)
    area = float(np.sum(np.pi * s.radius[: s.nf] ** 2))
    s.set_wall_law(WallLaw.PRESCRIBED)
    while area / (s.L_x * s.H) < 0.76:
        s.advance(1000)
    log(f"compressed: t = {s.t:.2f}, H = {s.H:.2f}")
    # 2. shear with the preparation wall law (soft g_p on the mean P_w), then the paper's g_p
    s.set_shear_speed(vtop)
    s.set_wall_law(
        WallLaw.PREPARATION,
        g_p=sim.config["prep_g_p"],
        g_fast=sim.config["g_p"],
        tau=sim.config["prep_filter_time"],
    )
    s.advance(int(round(settle / dt)))
    s.set_wall_law(WallLaw.PAPER, g_p=sim.config["g_p"])
    s.advance(int(round(2.0 / dt)))
    ts = s.advance(int(round(1.0 / dt)), ts_every=100)
    log(
        f"settled: t = {s.t:.2f}, H = {s.H:.2f}, <P_w> = {ts[:, 3].mean():.2f}, "
        f"contacts/disk = {ts[:, 6].mean() / s.n:.2f}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--settle", type=float, default=5.0, help="time units of softened settling")
    ap.add_argument("--state", type=Path, default=None, help="cache of the prepared state (.npz)")
    args = ap.parse_args(argv)

    sim = Simulation({"N": N_FLOW, "V_top": 10.0, "threads": 2, "progress": False})
    if args.state is not None and args.state.exists():
        with np.load(args.state) as z:
            sim.system = System.from_state_dict({k: z[k] for k in z.files})
        print(f"state loaded from {args.state}: t = {sim.t:.2f}, H = {sim.H:.2f}")
    else:
        prepare(sim, args.settle)
        if args.state is not None:
            np.savez(args.state, **sim.system.state_dict())
    n = sim.n_particles
    sim.advance(2000)  # compile and warm up
    rates = {1: [], 2: []}
    builds = {}
    for _ in range(args.repeats):
        for threads in (1, 2):
            got = set_threads(threads)
            if got != threads:
                continue
            b0 = sim.system.n_builds
            t0 = time.perf_counter()
            sim.advance(args.steps)
            el = time.perf_counter() - t0
            rates[threads].append(n * args.steps / el)
            builds[threads] = (sim.system.n_builds - b0) / args.steps
    print(f"disks: {n} ({sim.n_flow} flowing), H = {sim.H:.2f}, steps per run: {args.steps}")
    for threads, r in rates.items():
        if not r:
            print(f"{threads} thread(s): not available (NUMBA_NUM_THREADS too small)")
            continue
        print(
            f"{threads} thread(s): {statistics.median(r) / 1e6:.2f} M particle-steps/s "
            f"(min {min(r) / 1e6:.2f}, max {max(r) / 1e6:.2f}; "
            f"list rebuilds every {1 / max(builds[threads], 1e-9):.0f} steps)"
        )
    if rates[1] and rates[2]:
        print(
            f"scaling 2/1 threads: {statistics.median(rates[2]) / statistics.median(rates[1]):.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
