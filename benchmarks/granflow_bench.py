"""The granflow side of the benchmarks: the benchmark cell, its cached dense state, timed runs.

Every measurement runs in a fresh interpreter (``python benchmarks/granflow_bench.py --worker
SPEC``, started by ``benchmarks/vs_lammps.py`` with ``NUMBA_NUM_THREADS`` set) and prints one
``RESULT {json}`` line. Modes: ``prepare`` (the dense state of the cell, once, cached),
``time`` (one timed ``advance``), ``paired`` (1 and 2 threads in alternating chunks of one run,
and the machine capacity C), ``profile`` (the per-phase cycle counters of the step sequence),
``memory`` (peak RSS of a paper-size run).
"""

from __future__ import annotations

import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from machine import cpu_busy_seconds, cpu_steal_seconds, others_fraction, own_cpu_seconds  # noqa: E402, I001

#: the benchmark cell in granflow's parameter names (values of shear2d.in); P0 is the pressure
#: on the top wall, chosen so that the sheared packing settles at H ~ 79.5 like LAMMPS's cell
CELL = {
    "N": 4800,
    "L_x": 60.0,
    "V_top": 10.0,
    "dt": 1e-4,
    "k_n": 1e5,
    "k_t": 2e5 / 7,
    "e_n": 0.5,
    "mu": 0.5,
    "gamma_t": 0.0,
    "polydispersity": 0.2,
    "seed": 4321,
    # the LAMMPS initial lattice: 50 disks per row, spacing 1.2, 96 rows
    "init_fill": 1.0,
    "init_spacing": 1.2,
    "progress": False,
}
P0_BENCH = 250.0
#: wall speed (d per time unit) of the unloaded top wall during the compression
COMPRESS_SPEED = 5.0


def granflow_config(threads: int, **extra) -> dict:
    from granflow.config import make_config

    return make_config({**CELL, "P0": P0_BENCH, "threads": threads, **extra})


#: chunks per thread count of the paired (alternating 1-/2-thread) scaling run
PAIRED_CHUNKS = 10

#: disk arrays of the cached state (kernel-layout independent: survives DEM internals changes)
STATE_ARRAYS = ("x", "y", "vx", "vy", "omega", "radius", "mass")


def prepare_state(spec: dict) -> dict:
    """Dense sheared granflow state of the benchmark cell, cached as an .npz file.

    Public API only: pressure control with a softened wall damping g_p (the unloaded wall comes
    down at COMPRESS_SPEED) until H changes by less than 0.02 over 10000 steps, then 20000
    steps with the paper's g_p, all at V_top = 10. Only the disk arrays and H are stored (the
    tangential springs restart from zero, which the settling run of every measurement absorbs).
    """
    import numpy as np

    from granflow.dem.simulation import Simulation

    path = Path(spec["state"] + ".npz")
    info_path = Path(spec["state"] + ".json")
    cfg = granflow_config(spec["threads"])
    used = sorted({*CELL, "P0", "g_p", "skin"} - {"progress"})
    key = json.dumps({k: cfg[k] for k in used}) + f" compress={COMPRESS_SPEED}"
    if path.exists() and info_path.exists():
        info = json.loads(info_path.read_text())
        if info.get("key") == key:
            return info
    t0 = time.perf_counter()
    sim = Simulation(cfg)
    sim.set_g_p(cfg["P0"] * cfg["L_x"] / COMPRESS_SPEED)
    history = [sim.H]
    while sim.step < 400_000:
        sim.advance(2000)
        history.append(sim.H)
        print(f"prepare: step {sim.step} H {sim.H:.3f}", file=sys.stderr, flush=True)
        if len(history) > 6 and abs(history[-1] - history[-6]) < 0.02:
            break
    compress_steps = sim.step
    sim.set_g_p(cfg["g_p"])
    sim.advance(20_000)
    s = sim.system
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    arrays = {name: getattr(s, name) for name in STATE_ARRAYS}
    np.savez(tmp, H=s.H, n_flow=s.nf, n_bottom=s.nb, **arrays)
    os.replace(tmp, path)
    nu = float(np.sum(np.pi * s.radius[: s.nf] ** 2) / (cfg["L_x"] * s.H))
    info = {
        "key": key,
        "summary": (
            f"{sim.n_particles} disks ({s.nf} free), P0 = {cfg['P0']:g}, H = {s.H:.2f}, "
            f"nu = {nu:.3f}, V_top = {cfg['V_top']:g}; compressed in {compress_steps} steps, "
            f"then 20000 sheared steps with g_p = {cfg['g_p']:.4g} "
            f"({time.perf_counter() - t0:.0f} s)"
        ),
        "H": s.H,
        "nu": nu,
    }
    info_path.write_text(json.dumps(info, indent=2) + "\n")
    return info


def load_simulation(spec: dict):
    """A Simulation of the benchmark cell continued from the cached dense state."""
    import numpy as np

    from granflow.dem.simulation import Simulation
    from granflow.dem.system import System

    cfg = granflow_config(spec["threads"])
    sim = Simulation(cfg)
    with np.load(spec["state"] + ".npz") as z:
        d = {k: z[k] for k in z.files}
    params = ("L_x", "k_n", "k_t", "e_n", "mu", "gamma_t", "P0", "g_p", "V_top", "dt", "skin")
    sim.system = System.from_disks(
        **{name: d[name] for name in STATE_ARRAYS},
        n_flow=int(d["n_flow"]),
        n_bottom=int(d["n_bottom"]),
        H=float(d["H"]),
        **{name: cfg[name] for name in params},
    )
    return sim


def time_granflow(spec: dict) -> dict:
    import numba

    sim = load_simulation(spec)
    sim.advance(10)  # numba compile / cache load of every kernel on this path
    sim.advance(spec["settle"])
    steps = spec["steps"]
    builds0 = sim.system.n_builds
    steal0 = cpu_steal_seconds()
    busy0, cpu0, t0 = cpu_busy_seconds(), own_cpu_seconds(), time.perf_counter()
    sim.advance(steps)
    wall = time.perf_counter() - t0
    busy, cpu = cpu_busy_seconds() - busy0, own_cpu_seconds() - cpu0
    steal = cpu_steal_seconds() - steal0

    return {
        "code": "granflow",
        "workers": numba.get_num_threads(),
        "particles": sim.n_particles,
        "steps": steps,
        "seconds": wall,
        "rate": sim.n_particles * steps / wall,
        "others": others_fraction(busy, cpu, wall),
        "steal": others_fraction(steal, 0.0, wall),
        "builds": sim.system.n_builds - builds0,
        "threading_layer": numba.threading_layer(),
        "H": sim.H,
        "maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def _concurrent_serial(systems, steps: int) -> float:
    """Wall time for ``steps`` steps of each of ``systems`` at once, one Python thread each on
    the 1-thread (serial) driver; the kernels release the GIL, so they run in parallel."""
    import threading

    import numba

    errors = []

    def run(system):
        try:
            numba.set_num_threads(1)  # per calling thread: the serial driver
            system.advance(steps)
        except BaseException as exc:  # re-raised in the caller
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(system,)) for system in systems]
    t0 = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    wall = time.perf_counter() - t0
    if errors:
        raise errors[0]
    return wall


def time_granflow_paired(spec: dict) -> dict:
    """1 and 2 threads timed in alternating chunks of one run (the 2-thread/1-thread scaling
    S), and the machine's capacity C for the same code in the same seconds.

    One interpreter with two numba threads; after the warm-up and settling run at both thread
    counts, ``spec["steps"]`` timed steps per thread count are run in ``PAIRED_CHUNKS`` chunks
    each, continuing one trajectory; ``numba.set_num_threads(1)`` selects the serial driver,
    the same code as a 1-thread process. Each round also times two independent copies of the
    cell stepped at once on the serial driver, one per core ("2x1": no shared data, no
    synchronisation): C = 2 x (1-thread chunk time) / (their wall time) is what the two vCPUs
    give this code at that moment, the ceiling of any 2-thread scaling. Rounds alternate the
    order 1, 2, 2x1 and 2x1, 2, 1, so that a linear drift of the machine's speed cancels. Every
    figure comes from the same ~10-20 s: this VM's speed drifts by up to 1.6x between runs
    minutes apart, which decides a ratio of separate runs.
    """
    import numba

    from granflow.dem.system import System

    sim = load_simulation(spec)
    for nth in (1, 2):
        numba.set_num_threads(nth)
        sim.advance(10)  # compile / cache load of both drivers
    sim.advance(spec["settle"])
    twins = [sim.system, System.from_state_dict(sim.system.state_dict())]
    chunk = max(1, spec["steps"] // PAIRED_CHUNKS)
    seconds = {1: 0.0, 2: 0.0, "2x1": 0.0}
    chunk_ratios = []
    capacities = []
    order = []
    steal0 = cpu_steal_seconds()
    busy0, cpu0, t00 = cpu_busy_seconds(), own_cpu_seconds(), time.perf_counter()
    for k in range(PAIRED_CHUNKS):
        took = {}
        for variant in (1, 2, "2x1") if k % 2 == 0 else ("2x1", 2, 1):
            order.append(variant)
            if variant == "2x1":
                took[variant] = _concurrent_serial(twins, chunk)
            else:
                numba.set_num_threads(variant)
                t0 = time.perf_counter()
                sim.advance(chunk)
                took[variant] = time.perf_counter() - t0
            seconds[variant] += took[variant]
        chunk_ratios.append(took[1] / took[2])
        capacities.append(2 * took[1] / took["2x1"])
    wall = time.perf_counter() - t00
    busy, cpu = cpu_busy_seconds() - busy0, own_cpu_seconds() - cpu0
    steal = cpu_steal_seconds() - steal0
    steps = chunk * PAIRED_CHUNKS
    rate = {nth: sim.n_particles * steps / seconds[nth] for nth in (1, 2)}
    return {
        "code": "granflow",
        "workers": "1+2",
        "particles": sim.n_particles,
        "steps": steps,
        "chunks": PAIRED_CHUNKS,
        "order": order,
        "seconds": wall,
        "rate_1": rate[1],
        "rate_2": rate[2],
        "scaling": rate[2] / rate[1],
        "chunk_scalings": chunk_ratios,
        "capacity": 2 * seconds[1] / seconds["2x1"],
        "chunk_capacities": capacities,
        "others": others_fraction(busy, cpu, wall),
        "steal": others_fraction(steal, 0.0, wall),
        "threading_layer": numba.threading_layer(),
    }


def memory_run(spec: dict) -> dict:
    """Peak RSS of a paper-size ``granflow simulate`` run (default N) writing its run directory.

    Preparation phases are shortened (faster compression, at most ``prep_max_time`` = 4 per
    phase) and the snapshot interval reduced so that the run writes as many snapshots
    (particles + contacts) as a default production run in little time: the memory footprint is
    set by the system size and the snapshot count, not by the duration.
    """
    from granflow.config import DEFAULTS
    from granflow.dem.runner import run

    nsnap = int(round(DEFAULTS["t_production"] / DEFAULTS["snapshot_interval"]))
    interval = 0.002 if spec["quick"] else 0.01
    over = {
        "V_top": 10.0,
        "threads": spec["threads"],
        "progress": False,
        "snapshot_interval": interval,
        "t_production": nsnap * interval,
        "prep_compress_speed": 5.0,
        "prep_time": 0.5,
        "prep_max_time": 1.0 if spec["quick"] else 4.0,
        "steady_min_time": 0.5,
        "steady_max_time": 1.0,
    }
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="granflow-mem-") as d:
        run(over, Path(d) / "run")
        meta = json.loads((Path(d) / "run" / "run.json").read_text())
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "maxrss_mib": rss,
        "n_particles": meta.get("n_particles"),
        "snapshots": meta.get("production", {}).get("n_snapshots"),
        "summary": (
            f"peak resident memory {rss:.0f} MiB for a paper-size run "
            f"({meta.get('n_particles')} disks, N = {DEFAULTS['N']}, "
            f"{meta.get('production', {}).get('n_snapshots')} snapshots written, "
            f"{time.perf_counter() - t0:.0f} s)"
        ),
    }


def cycle_rate(seconds: float = 0.2) -> float:
    """Counts per second of the cycle counter the step profile reads."""
    import numba

    from granflow.dem.parallel.sync import _cycles

    now = numba.njit(lambda: _cycles())
    now()
    c0, t0 = now(), time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        pass
    return (now() - c0) / (time.perf_counter() - t0)


def profile_granflow(spec: dict) -> dict:
    """Where a step's time goes: the per-phase cycle counters the step sequence fills
    (:data:`granflow.dem.step.PHASES`, per thread), and the same steps without counters
    for their cost (the two alternated twice from the same state)."""
    import numba
    import numpy as np

    from granflow.dem.step import PHASES
    from granflow.dem.system import System

    sim = load_simulation(spec)
    sim.advance(10)
    sim.advance(spec["settle"])
    s = sim.system
    nth = numba.get_num_threads()
    state = s.state_dict()
    steps = spec["steps"]
    hz = cycle_rate()
    seconds = {"profiled": [], "plain": []}
    counted = []  # the profile of each profiled call
    for _ in range(2):
        for variant in seconds:
            prof = np.zeros((nth, len(PHASES)), np.int64)
            s = System.from_state_dict(state)
            t0 = time.perf_counter()
            s.advance(steps, profile=prof if variant == "profiled" else None)
            seconds[variant].append(time.perf_counter() - t0)
            if variant == "profiled":
                counted.append((prof / hz / steps).tolist())
    best = min(range(2), key=lambda k: seconds["profiled"][k])
    per_step = counted[best]
    return {
        "threads": nth,
        "threading_layer": numba.threading_layer(),
        "particles": s.n,
        "steps": steps,
        "builds": s.n_builds - System.from_state_dict(state).n_builds,
        "contacts_per_disk": float(2 * s.contacts()[0].shape[0] / s.n),
        "list_entries_per_disk": float(len(s.neighbour_pairs()) / s.n),
        "phases": list(PHASES),
        "per_step_s": per_step,
        "profiled_s_per_step": seconds["profiled"][best] / steps,
        "plain_s_per_step": min(seconds["plain"]) / steps,
    }


def print_profile(prof: dict) -> None:
    """The profile as a table: us per step per phase and thread."""
    nth = prof["threads"]
    print(
        f"\nprofile, {nth} thread(s) ({prof['threading_layer']}): {prof['particles']} disks, "
        f"{prof['steps']} steps, {prof['builds']} list builds, "
        f"{prof['list_entries_per_disk']:.2f} list pairs per disk, coordination number "
        f"{prof['contacts_per_disk']:.2f}; us per step"
    )
    print(f"  {'phase':24s}" + "".join(f"  thread {t:<3d}" for t in range(nth)))
    for k, name in enumerate(prof["phases"]):
        row = "".join(f"  {1e6 * prof['per_step_s'][t][k]:10.1f}" for t in range(nth))
        print(f"  {name:24s}{row}")
    total = [sum(prof["per_step_s"][t]) for t in range(nth)]
    print(f"  {'sum':24s}" + "".join(f"  {1e6 * x:10.1f}" for x in total))
    print(
        f"  one call: {1e6 * prof['plain_s_per_step']:.1f} us/step without the counters, "
        f"{1e6 * prof['profiled_s_per_step']:.1f} with them"
    )


def worker(spec: dict) -> int:
    """Entry point of the measurement subprocess: prints one ``RESULT {json}`` line."""
    mode = spec["mode"]
    run = {
        "prepare": prepare_state,
        "memory": memory_run,
        "profile": profile_granflow,
        "paired": time_granflow_paired,
        "time": time_granflow,
    }[mode]
    print("RESULT " + json.dumps(run(spec)), flush=True)
    return 0


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--worker", required=True, help="JSON measurement spec (see vs_lammps.py)")
    return worker(json.loads(p.parse_args(argv).worker))


if __name__ == "__main__":
    sys.exit(main())
