"""What two cores of this machine give a tightly coupled 2-thread code, apart from granflow.

The 2-thread / 1-thread scaling of ``vs_lammps.py`` can only be as good as the machine lets
it be. This probe prints three figures that bound it, each from code with no shared data
except where it says so:

1. **compute capacity**: a vectorised multiply-add loop on 4 KiB in L1, one copy alone and two
   copies at once (one per core), alternated: 2 x t(one) / t(two), 2.0 for two independent
   cores.
2. **cross-core round trip**: two threads of one numba parallel region bounce a counter
   through two cache lines (the cost of one barrier or flag handshake between the cores).
3. **vCPU stalls**: both cores spin reading the cycle counter at once and record every gap
   above 5 us (timer interrupts, hypervisor exits, host preemption). A 2-thread step that
   meets its partner once per step waits for the stalls of both cores; a 1-thread run only
   for those of its own.

Run: ``python benchmarks/vm_probe.py [--seconds 3] [--rounds 3]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

import numba
import numpy as np
from numba import prange

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from granflow._numba import jit, pjit  # noqa: E402
from granflow.dem.parallel.sync import (  # noqa: E402
    CHECKIN_SPINS,
    SYNC_SIZE,
    _atomic_load,
    _atomic_store,
    _check_in,
    _cpu_relax,
    _cycles,
)

#: gaps of the spin loop longer than this count as a stall (us)
STALL_US = 5.0


@jit
def _now_cycles():
    return _cycles()


@jit
def _multiply_add(a, reps):
    for _ in range(reps):
        for i in range(a.shape[0]):
            a[i] = a[i] * 0.9999999 + 1e-9
    return a[0]


@jit
def _stall_gaps(ncycles, threshold, out):
    """Spin for ``ncycles`` cycles; write every gap above ``threshold`` cycles into ``out``."""
    t0 = _cycles()
    last = t0
    c = 0
    while last - t0 < ncycles:
        t = _cycles()
        if t - last > threshold and c < out.shape[0]:
            out[c] = t - last
            c += 1
        last = t
    return c


@pjit
def _bounce(flags, sync, n):
    """Round trips of a counter between the two threads; False if they did not run at once."""
    ok = 0
    for t in prange(2):
        if not _check_in(sync, 2, CHECKIN_SPINS):
            continue
        ok += 1
        for k in range(n):
            if t == 0:
                _atomic_store(flags, 0, k + 1)
                while _atomic_load(flags, 8) < k + 1:
                    _cpu_relax()
            else:
                while _atomic_load(flags, 0) < k + 1:
                    _cpu_relax()
                _atomic_store(flags, 8, k + 1)
    return ok == 2


def _at_once(fn, arg_sets) -> float:
    """Wall time of ``fn(*args)`` for every argument set, each in its own thread, at once."""
    threads = [threading.Thread(target=fn, args=args) for args in arg_sets]
    t0 = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return time.perf_counter() - t0


def compute_capacity(reps: int = 2_000_000, pairs: int = 3) -> float:
    """2 x t(one copy) / t(two copies at once), ratio of the medians of ``pairs`` alternations."""
    # two 4 KiB arrays 4 MiB apart: no cache line (or prefetch pair) is shared
    block = np.ones(1 << 20)
    a, b = block[:512], block[1 << 19 : (1 << 19) + 512]
    _multiply_add(a, 10)
    ones, twos = [], []
    for _ in range(pairs):
        t0 = time.perf_counter()
        _multiply_add(a, reps)
        ones.append(time.perf_counter() - t0)
        twos.append(_at_once(_multiply_add, [(a, reps), (b, reps)]))
    return 2 * statistics.median(ones) / statistics.median(twos)


def cross_core_round_trip_ns(n: int = 200_000) -> float:
    """Mean round trip (ns); NaN when the two threads of a region cannot run at once."""
    if not _bounce(np.zeros(16, np.int64), np.zeros(SYNC_SIZE, np.int64), 1000):
        return float("nan")
    flags, sync = np.zeros(16, np.int64), np.zeros(SYNC_SIZE, np.int64)
    t0 = time.perf_counter()
    ok = _bounce(flags, sync, n)
    return (time.perf_counter() - t0) / n * 1e9 if ok else float("nan")


def cycles_per_us() -> float:
    _now_cycles()  # compiled before the clock starts
    t0, c0 = time.perf_counter(), _now_cycles()
    time.sleep(0.2)
    return (_now_cycles() - c0) / (time.perf_counter() - t0) / 1e6


def stalls(seconds: float, f_mhz: float) -> list[np.ndarray]:
    """Stall lengths (us) seen by a spin loop on each core, both cores at once."""
    outs = [np.zeros(1_000_000, np.int64) for _ in range(2)]
    counts = [0, 0]

    def run(k):
        counts[k] = _stall_gaps(int(seconds * f_mhz * 1e6), int(STALL_US * f_mhz), outs[k])

    _at_once(run, [(0,), (1,)])
    return [outs[k][: counts[k]] / f_mhz for k in range(2)]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=3.0, help="length of each stall probe [3]")
    p.add_argument("--rounds", type=int, default=3, help="rounds of the three probes [3]")
    args = p.parse_args(argv)
    if numba.config.NUMBA_NUM_THREADS < 2:
        p.error("needs 2 numba threads (unset NUMBA_NUM_THREADS or set it to 2)")
    numba.set_num_threads(2)
    f_mhz = cycles_per_us()
    print(f"machine probe, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; cycle counter "
          f"{f_mhz:.0f} MHz")  # fmt: skip
    caps, trips, lost = [], [], []
    for r in range(1, args.rounds + 1):
        cap = compute_capacity()
        trip = cross_core_round_trip_ns()
        t0 = time.perf_counter()
        gaps = stalls(args.seconds, f_mhz)
        elapsed = time.perf_counter() - t0  # a stall at the very end runs past args.seconds
        caps.append(cap)
        trips.append(trip)
        per_core = []
        for g in gaps:
            frac = g.sum() / (elapsed * 1e6)
            lost.append(frac)
            per_core.append(
                f"{len(g) / args.seconds:.0f}/s, median {np.median(g) if len(g) else 0:.1f} us, "
                f"max {g.max() if len(g) else 0:.0f} us, {100 * frac:.2f} % of the time"
            )
        print(f"round {r}: compute capacity C = {cap:.2f}; cross-core round trip {trip:.0f} ns; "
              f"stalls > {STALL_US:g} us: core 0 {per_core[0]}; core 1 {per_core[1]}",
              flush=True)  # fmt: skip
    print(
        f"summary: compute capacity median {statistics.median(caps):.2f}, cross-core round trip "
        f"median {statistics.median(trips):.0f} ns, time lost to stalls per core median "
        f"{100 * statistics.median(lost):.2f} % (max {100 * max(lost):.2f} %)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
