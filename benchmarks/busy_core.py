"""A run with ``threads: 2`` while another program keeps one core busy.

A 2-thread step runs in lock step and goes at the pace of the slower core, so on a busy core
it is slower than 1 thread. The run loop's governor (``granflow/dem/parallel/governor.py``)
then falls back to 1 thread. This benchmark runs one shortened paper-size simulation (N =
2930, the whole protocol with short phases) for each of: 1 thread, 2 threads, and 2 threads
with the governor off (always 2), first on an idle machine and then with a busy loop in another
process, and prints the particle-steps per second and the steps per thread count of each
run (``run.json``). The trajectories are the same in all of them (the test suite checks that
bit for bit).

Run: ``python benchmarks/busy_core.py [--time-scale 1]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granflow.dem import runner  # noqa: E402


def config(threads: int, scale: float) -> dict:
    return {
        "threads": threads,
        "V_top": 10.0,
        "prep_time": 2.0 * scale,
        "prep_max_time": 4.0 * scale,
        "steady_min_time": 1.0 * scale,
        "steady_max_time": 2.0 * scale,
        "steady_block": 0.5 * scale,
        "t_production": 4.0 * scale,
        "snapshot_interval": 1.0 * scale,
        "progress": False,
    }


class AlwaysConfigured(runner.ThreadGovernor):
    """The governor switched off: every chunk on the configured count."""

    def next_threads(self):
        return self.configured


def one_run(threads: int, governor: bool, scale: float, workdir: Path) -> dict:
    original = runner.ThreadGovernor
    if not governor:
        runner.ThreadGovernor = AlwaysConfigured
    try:
        out = Path(tempfile.mkdtemp(dir=workdir)) / "run"
        t0 = time.perf_counter()
        runner.run(config(threads, scale), out)
        wall = time.perf_counter() - t0
    finally:
        runner.ThreadGovernor = original
    meta = json.loads((out / "run.json").read_text())
    return {
        "threads": threads,
        "governor": governor,
        "wall_s": wall,
        "rate": meta["particle_steps_per_s"],
        "steps": meta["steps"],
        "used": meta["threads_last_session"],
    }


def describe(label: str, r: dict) -> str:
    what = f"{r['threads']} thread{'s' if r['threads'] > 1 else ''}"
    if r["threads"] > 1:
        what += ", governor " + ("on" if r["governor"] else "off")
    used = r["used"]
    return (
        f"{label:9s} {what:24s} {r['rate'] / 1e6:6.2f} M particle-steps/s ({r['steps']} steps, "
        f"{r['wall_s']:.1f} s; steps per thread count {used['steps']}, {used['checks']} checks, "
        f"{used['switches']} switches)"
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--time-scale", type=float, default=1.0, help="scale of every phase [1]")
    args = p.parse_args(argv)
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        p.error("needs 2 numba threads (unset NUMBA_NUM_THREADS or set it to 2)")
    variants = [(1, True), (2, True), (2, False)]
    print(f"busy-core benchmark, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    with tempfile.TemporaryDirectory(prefix="granflow-busy-") as d:
        workdir = Path(d)
        one_run(2, True, 0.05, workdir)  # compile / load both drivers' kernels
        results = {}
        for label in ("idle", "busy core"):
            hog = None
            if label == "busy core":
                hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
            try:
                for threads, governor in variants:
                    r = one_run(threads, governor, args.time_scale, workdir)
                    results[(label, threads, governor)] = r
                    print(describe(label, r), flush=True)
            finally:
                if hog is not None:
                    hog.kill()
                    hog.wait()
    base = results[("busy core", 1, True)]["rate"]
    on = results[("busy core", 2, True)]["rate"]
    off = results[("busy core", 2, False)]["rate"]
    print(
        f"busy core, speed relative to 1 thread: 2 threads with the governor {on / base:.2f}, "
        f"without {off / base:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
