"""The energy ledger's cost: thread-CPU time per step of two granflow trees, alternating.

Issue 25's speed budget ("the ledger's per-step sums must fit in" 5 % of the DEM's speed):
the same prepared cell (sheared at V_top = 10) is stepped on one thread by a tree without the
ledger (``--base``, e.g. a worktree of the commit before it) and by this tree (``--tree``),
each measurement in a fresh interpreter (``PYTHONPATH`` = the tree, ``NUMBA_NUM_THREADS=1``:
the serial driver, in the calling thread). The time is ``time.thread_time`` (the thread's CPU
time: other processes on the shared machine slow it through the caches but not by taking the
core). Both trees run the same trajectory (the ledger does not feed back), so chunk ``c`` of
one is the same work as chunk ``c`` of the other. Rounds alternate the order (base, trees),
(trees reversed, base), ... so that a linear drift of the machine cancels in the median; the
script prints every round's ratio tree/base, their median, and the ratio of the per-chunk
minima over the rounds (the least disturbed time of each chunk).

    python benchmarks/ledger_cost.py --base ../wt-base [--tree .] [--tree ...] [--rounds 6]

The cell (``--state FILE.npz``, prepared once with this tree's code and reused): ``--n``
flowing disks (2000) in ``L_x`` = 40, compressed and sheared at V_top = 10 by
:func:`dem_throughput.prepare` (settling ``--settle`` time units); only the disk arrays and H
are stored, so any granflow tree can load it (:meth:`granflow.dem.system.System.from_disks`).
Every measurement first steps ``--warm`` steps (numba cache load, the springs build up).

``--ledger-off`` also measures every tree with ``energy_ledger = false`` (the config switch
that leaves the ledger's sums out of the force pass): what the switch saves.

``--force-pass`` (with e.g. ``--rounds 150``) times the contact law's force pass alone instead,
every tree's ``contact.py`` compiled into one process against this tree's granflow and called in
alternating bursts (:func:`force_pass`): the finer split of the cost.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
ARRAYS = ("x", "y", "vx", "vy", "omega", "radius", "mass")
PARAMS = ("L_x", "k_n", "k_t", "e_n", "mu", "gamma_t", "P0", "g_p", "V_top", "dt", "skin")


def _config(n: int) -> dict:
    from granflow.config import make_config

    return make_config({"N": n, "L_x": 40.0, "V_top": 10.0, "threads": 1, "progress": False})


def prepare(path: Path, n: int, settle: float) -> None:
    import numpy as np

    sys.path.insert(0, str(HERE))
    from dem_throughput import prepare as prepare_cell

    from granflow.dem.simulation import Simulation

    cfg = _config(n)
    sim = Simulation(cfg)
    prepare_cell(sim, settle, log=lambda s: print(s, file=sys.stderr, flush=True))
    s = sim.system
    arrays = {name: getattr(s, name) for name in ARRAYS}
    params = {name: cfg[name] for name in PARAMS}
    np.savez(path, H=s.H, n_flow=s.nf, n_bottom=s.nb, n=n, params=json.dumps(params), **arrays)


def worker(state: Path, warm: int, steps: int, chunks: int, ledger_off: bool = False) -> dict:
    import numba

    import granflow

    s = _system(state, ledger_off)
    s.advance(warm)
    times = []
    for _ in range(chunks):
        t0 = time.thread_time()
        s.advance(steps // chunks)
        times.append(time.thread_time() - t0)
    return {
        "tree": str(Path(granflow.__file__).resolve().parents[1]),
        "threads": numba.get_num_threads(),
        "disks": s.n,
        "steps": steps // chunks * chunks,
        "chunks": times,
        "H": s.H,
        "x0": float(s.P[0, 0]),
    }


def force_pass(state: Path, trees: list[Path], rounds: int, ledger_off: bool = False) -> None:
    """The force pass alone (:func:`granflow.dem.contact._range_forces`) of each tree's
    contact law, all compiled into this one process (each tree's ``granflow/dem/contact.py``
    run as a module against this tree's granflow) and called in alternating bursts of 20 on
    one state: every variant sees the same moments of the machine. Prints the median of the
    per-round ratios to the first tree. ``ledger_off``: also each tree's law with the record's
    ``ledger_off`` set (config ``energy_ledger = false``)."""
    import inspect
    import types

    import numpy as np

    import granflow._numba as gnb

    gnb.OPTIONS["cache"] = False  # the variants are not files numba can cache
    s = _system(state)
    s.advance(2000)
    st = s.state()
    led = np.zeros(4, np.int64)
    calls = {}
    for tree in trees:
        path = tree / "granflow" / "dem" / "contact.py"
        mod = types.ModuleType(f"contact_{len(calls)}")
        mod.__file__ = str(path)
        exec(compile(path.read_text(), str(path), "exec"), mod.__dict__)
        f = mod._range_forces
        args = (0, s.n, s.P, s.F, st.par, st.nl)
        if len(inspect.signature(f.py_func).parameters) == 7:  # with the ledger's sums
            args = (*args, led)
        f(*args)
        calls[str(tree)] = (f, args)
        if ledger_off and len(args) == 7 and "ledger_off" in st.par.dtype.names:
            par = st.par.copy()
            par["ledger_off"] = 1
            calls[f"{tree} (energy_ledger off)"] = (f, (*args[:4], par, *args[5:]))
    times = {k: [] for k in calls}
    for r in range(rounds):
        for name in list(calls) if r % 2 == 0 else list(calls)[::-1]:
            f, args = calls[name]
            t0 = time.thread_time()
            for _ in range(20):
                f(*args)
            times[name].append((time.thread_time() - t0) / 20)
    print(f"force pass, {int(st.nl.rstart[-1])} list entries, {rounds} rounds of 20 calls:")
    ref = np.array(times[str(trees[0])])
    for name, t in times.items():
        t = np.array(t)
        print(f"  {name}: median {np.median(t) * 1e6:.1f} us, "
              f"median ratio to the first {np.median(t / ref):.3f}")  # fmt: skip


def _system(state: Path, ledger_off: bool = False):
    import numpy as np

    from granflow.dem.system import System

    with np.load(state) as z:
        d = {k: z[k] for k in z.files}
    params = json.loads(str(d["params"]))
    if ledger_off:  # (a tree from before the switch has no such argument)
        params["energy_ledger"] = False
    s = System.from_disks(
        **{name: d[name] for name in ARRAYS},
        n_flow=int(d["n_flow"]),
        n_bottom=int(d["n_bottom"]),
        H=float(d["H"]),
        **params,
    )
    s.set_g_p(params["g_p"])
    return s


def measure(tree: Path, args, ledger_off: bool = False) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_NUM_THREADS": "1"}
    cmd = [
        sys.executable, str(Path(__file__).resolve()), "--worker", "--state", str(args.state),
        "--warm", str(args.warm), "--steps", str(args.steps), "--chunks", str(args.chunks),
        *(["--ledger-off"] if ledger_off else []),
    ]  # fmt: skip
    out = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=True)
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT ") :])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, help="the tree without the ledger")
    ap.add_argument(
        "--tree", type=Path, action="append", help="a tree measured (repeatable; default: this)"
    )
    ap.add_argument("--state", type=Path, default=Path("/tmp/ledger_cost_cell.npz"))
    ap.add_argument("--n", type=int, default=2000, help="flowing disks of the prepared cell")
    ap.add_argument("--settle", type=float, default=2.0)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--warm", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--chunks", type=int, default=8)
    ap.add_argument(
        "--force-pass", action="store_true", help="time the force pass alone, in this process"
    )
    ap.add_argument(
        "--ledger-off", action="store_true",
        help="also measure every tree with energy_ledger = false (the switch's saving)",
    )  # fmt: skip
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        res = worker(args.state, args.warm, args.steps, args.chunks, args.ledger_off)
        print("RESULT " + json.dumps(res), flush=True)
        return 0
    if args.base is None:
        ap.error("--base is required")
    if not args.state.exists():
        prepare(args.state, args.n, args.settle)
    if args.force_pass:
        force_pass(args.state, [args.base.resolve()] + [t.resolve() for t in args.tree or [ROOT]],
                   args.rounds, args.ledger_off)  # fmt: skip
        return 0
    trees = {"base": (args.base.resolve(), False)}
    for t in args.tree or [ROOT]:
        trees[str(t)] = (t.resolve(), False)
        if args.ledger_off:
            trees[f"{t} (energy_ledger off)"] = (t.resolve(), True)
    names = list(trees)
    runs = {k: [] for k in names}
    ratios = {k: [] for k in names[1:]}
    for r in range(args.rounds):
        order = names if r % 2 == 0 else names[::-1]
        got = {}
        for name in order:
            got[name] = measure(trees[name][0], args, trees[name][1])
            runs[name].append(got[name])
        n = got["base"]["steps"]
        tb = sum(got["base"]["chunks"])
        parts = [f"base {tb / n * 1e6:.1f} us/step"]
        for name in names[1:]:
            if got[name]["H"] != got["base"]["H"]:
                print(f"warning: {name}: the trajectory differs from the base's")
            tt = sum(got[name]["chunks"])
            ratios[name].append(tt / tb)
            parts.append(f"{name} {tt / n * 1e6:.1f} us/step (ratio {tt / tb:.3f})")
        print(f"round {r + 1} ({order[0]} first): " + ", ".join(parts), flush=True)
    best = {}
    for k, v in runs.items():
        best[k] = [min(c) for c in zip(*(x["chunks"] for x in v), strict=True)]
    d = runs["base"][0]
    print(f"cell: {d['disks']} disks, {d['steps']} steps per measurement in {args.chunks} "
          f"chunks after {args.warm}; base {trees['base'][0]}")  # fmt: skip
    for name in names[1:]:
        rs = ratios[name]
        print(f"{name} ({trees[name][0]}) / base: {' '.join(f'{x:.3f}' for x in rs)}; "
              f"median {statistics.median(rs):.3f}; "
              f"per-chunk minima {sum(best[name]) / sum(best['base']):.3f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
