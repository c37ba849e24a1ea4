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
import glob
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LAMMPS_INPUT = REPO / "benchmarks" / "lammps" / "shear2d.in"
SHARED_INPUT = REPO.parent / "shared" / "bench" / "lammps" / "shear2d.in"
DEFAULT_BENCH_DIR = Path(os.environ.get("GRANFLOW_BENCH_DIR", "/tmp/granflow-bench"))
CLK_TCK = os.sysconf("SC_CLK_TCK")
NCPU = os.cpu_count() or 1


# ----------------------------------------------------------------------------- machine load


def cpu_busy_seconds() -> float:
    """Busy CPU seconds of the whole machine since boot (all cores, from /proc/stat)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()
    except OSError:
        return float("nan")
    return cpu_busy_from_fields(fields)


def cpu_steal_seconds() -> float:
    """CPU seconds the hypervisor gave to other guests since boot (``steal``, /proc/stat)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()
    except OSError:
        return float("nan")
    return int(fields[8]) / CLK_TCK


def cpu_busy_from_fields(fields) -> float:
    user, nice, system, idle, iowait, irq, softirq, steal = (int(v) for v in fields[1:9])
    return (user + nice + system + irq + softirq + steal) / CLK_TCK


def others_fraction(busy: float, own: float, wall: float) -> float:
    """Share of the machine's cores used by other processes during ``wall`` seconds."""
    if not wall > 0:
        return float("nan")
    return max(0.0, (busy - own) / (NCPU * wall))


# ----------------------------------------------------------------------------- LAMMPS side


def lammps_input_parameters(path: Path) -> dict[str, str]:
    """``variable NAME index|equal VALUE`` lines of a LAMMPS input."""
    pat = re.compile(r"^variable\s+(\w+)\s+(?:index|equal)\s+(\S+)")
    out = {}
    for line in path.read_text().splitlines():
        m = pat.match(line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def check_against_shared(ours: Path, shared: Path) -> None:
    """Warn if our LAMMPS input's parameters drifted from the shared reference input."""
    if not shared.is_file() or ours.resolve() == shared.resolve():
        return
    a, b = lammps_input_parameters(ours), lammps_input_parameters(shared)
    diff = {k: (a.get(k), b[k]) for k in b if k in a and a[k] != b[k]}
    if diff:
        print(f"WARNING: {ours} differs from {shared} in {diff}")


def ensure_lammps(bench_dir: Path) -> dict | None:
    """Find (or pip-install) ``lammps[mpi]`` in ``bench_dir/lmpvenv``; None if unavailable."""
    venv = bench_dir / "lmpvenv"

    def locate():
        lmp = sorted(glob.glob(str(venv / "lib" / "python3*" / "site-packages" / "lammps" / "lmp")))
        mpirun = venv / "bin" / "mpirun"
        return (lmp[0], str(mpirun)) if lmp else (None, None)

    lmp, mpirun = locate()
    if lmp is None:
        print(f"LAMMPS not found in {venv}: installing lammps[mpi] from PyPI ...", flush=True)
        try:
            bench_dir.mkdir(parents=True, exist_ok=True)
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
            log = bench_dir / "pip-lammps.log"
            with open(log, "w") as fh:
                subprocess.run(
                    [str(venv / "bin" / "pip"), "install", "lammps[mpi]"],
                    check=True,
                    stdout=fh,
                    stderr=subprocess.STDOUT,
                )
        except (OSError, subprocess.CalledProcessError) as exc:
            print(f"SKIPPING LAMMPS: could not install lammps[mpi] into {venv} ({exc})")
            return None
        lmp, mpirun = locate()
        if lmp is None:
            print(f"SKIPPING LAMMPS: lammps installed into {venv} but no lmp executable found")
            return None
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = os.pathsep.join(
        p for p in (str(venv / "lib"), env.get("LD_LIBRARY_PATH", "")) if p
    )
    env["OMP_NUM_THREADS"] = "1"
    if not Path(mpirun).exists():
        mpirun = None
    return {"lmp": lmp, "mpirun": mpirun, "env": env, "venv": str(venv)}


def parse_production_loop(log_text: str) -> tuple[float, int, int, int]:
    """(loop seconds, procs, steps, atoms) of the production run (after PRODUCTION START)."""
    start = log_text.rfind("PRODUCTION START")
    if start < 0:
        raise RuntimeError("no PRODUCTION START in the LAMMPS log")
    m = re.search(
        r"^Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms",
        log_text[start:],
        re.M,
    )
    if m is None:
        raise RuntimeError("no Loop time line after PRODUCTION START in the LAMMPS log")
    return float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))


def run_lammps(lmp: dict, workers: int, args, workdir: Path) -> dict:
    """One LAMMPS run of the input with ``workers`` MPI ranks; its production-loop speed."""
    workdir.mkdir(parents=True, exist_ok=True)
    cmd = [lmp["lmp"], "-in", str(args.lammps_input), "-log", "log.lammps", "-screen", "none"]
    cmd += ["-var", "nprod", str(args.steps), "-var", "nsettle", str(args.lammps_settle)]
    cmd += ["-var", "model", args.lammps_model, "-var", "stat", "1", "-var", "statdir", "."]
    if workers > 1:
        if lmp["mpirun"] is None:
            raise RuntimeError("no mpirun in the LAMMPS environment")
        cmd = [lmp["mpirun"], "-np", str(workers), *cmd]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=workdir, env=lmp["env"], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    log = workdir / "log.lammps"
    if proc.returncode != 0 or not log.exists():
        tail = (proc.stdout + proc.stderr)[-2000:]
        raise RuntimeError(f"LAMMPS failed (rc {proc.returncode}) in {workdir}:\n{tail}")
    text = log.read_text()
    loop, procs, steps, atoms = parse_production_loop(text)
    # own CPU time: LAMMPS's "% CPU use" of the production run (MPI ranks busy-wait, so the
    # share they actually got is what tells whether others took CPU)
    m = re.search(r"^([\d.]+)% CPU use with", text[text.rfind("PRODUCTION START") :], re.M)
    own = procs * loop * (float(m.group(1)) / 100 if m else 1.0)
    stat = [(workdir / f).read_text().split() for f in ("stat.start", "stat.end")]
    busy = [cpu_busy_from_fields(fields) for fields in stat]
    steal = (int(stat[1][8]) - int(stat[0][8])) / CLK_TCK
    return {
        "code": "lammps",
        "workers": procs,
        "particles": atoms,
        "steps": steps,
        "seconds": loop,
        "rate": atoms * steps / loop,
        "others": others_fraction(busy[1] - busy[0], own, loop),
        "steal": others_fraction(steal, 0.0, loop),
        "wall_total": wall,
    }


# ----------------------------------------------------------------------------- granflow side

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


def _now_cpu() -> float:
    t = os.times()
    return t.user + t.system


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
    sim.system = System(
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
    busy0, cpu0, t0 = cpu_busy_seconds(), _now_cpu(), time.perf_counter()
    sim.advance(steps)
    wall = time.perf_counter() - t0
    busy, cpu = cpu_busy_seconds() - busy0, _now_cpu() - cpu0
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


def _concurrent_serial(systems, steps: int, mode: int) -> float:
    """Wall time for ``steps`` steps of each of ``systems`` at once, one Python thread each on
    the 1-thread (serial) driver; the kernels release the GIL, so they run in parallel."""
    import threading

    import numba

    errors = []

    def run(system):
        try:
            numba.set_num_threads(1)  # per calling thread: the serial driver
            system.advance(steps, mode=mode)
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
    busy0, cpu0, t00 = cpu_busy_seconds(), _now_cpu(), time.perf_counter()
    for k in range(PAIRED_CHUNKS):
        took = {}
        for variant in (1, 2, "2x1") if k % 2 == 0 else ("2x1", 2, 1):
            order.append(variant)
            if variant == "2x1":
                took[variant] = _concurrent_serial(twins, chunk, sim.mode)
            else:
                numba.set_num_threads(variant)
                t0 = time.perf_counter()
                sim.advance(chunk)
                took[variant] = time.perf_counter() - t0
            seconds[variant] += took[variant]
        chunk_ratios.append(took[1] / took[2])
        capacities.append(2 * took[1] / took["2x1"])
    wall = time.perf_counter() - t00
    busy, cpu = cpu_busy_seconds() - busy0, _now_cpu() - cpu0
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
    from granflow.dem.simulation import run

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


#: kernel argument names that differ from the System attribute holding the array
KERNEL_ALIASES = {"om": "omega", "rad": "radius", "tq": "torque", "mass": "smass"}


def bind_kernel(kernel, system, skip: int = 0, **extra) -> tuple:
    """Arguments of a granflow kernel, looked up by parameter name on the System.

    The first ``skip`` parameters are left out (the caller passes them); ``extra`` overrides.
    Binding by name keeps the profile working when the DEM's kernels gain or lose arguments.
    """
    import inspect

    names = list(inspect.signature(kernel.py_func).parameters)[skip:]
    return tuple(
        extra[nm] if nm in extra else getattr(system, KERNEL_ALIASES.get(nm, nm)) for nm in names
    )


def profile_granflow(spec: dict) -> dict:
    """Where a step's time goes: the kernels of one ``_advance`` step, called one by one.

    Replays the fused path of :func:`granflow.dem.kernels._advance` from Python (same kernels,
    same order), timing every call; the cost of a Python -> numba call with as many arguments
    is measured on a no-op kernel and subtracted. Output costs (a timeseries row every
    ``timeseries_interval``, a snapshot every ``snapshot_interval``) are timed separately and
    spread over the steps between them.
    """
    import numba
    import numpy as np

    from granflow.dem import kernels as K

    sim = load_simulation(spec)
    sim.advance(10)
    sim.advance(spec["settle"])
    s = sim.system
    mode = sim.mode

    @numba.njit
    def noop(*args):
        return 0

    pc = time.perf_counter
    names = (
        "wall update",
        "force completion+kicks+drift",
        "neighbour build",
        "pair forces+history+sums",
    )
    acc = dict.fromkeys(names, 0.0)
    nth = numba.get_num_threads()
    tf = bind_kernel(K._top_forces, s)
    nret = len(K._top_forces(*tf))
    wu = bind_kernel(K._wall_update, s, skip=nret, mode=mode)
    kd = bind_kernel(K._step_disks, s, nth=nth, gather=False, drift=True)
    gkd = bind_kernel(K._step_disks, s, nth=nth, gather=True, drift=True)
    gk = bind_kernel(K._step_disks, s, nth=nth, gather=True, drift=False)
    rb = bind_kernel(K._rebuild, s, nth=nth)
    pf = bind_kernel(K._pair_forces, s, nth=nth)
    ov = {}
    for key, a in (
        ("tf", tf), ("wu", (0.0,) * nret + wu), ("gkd", gkd), ("rb", rb), ("pf", pf)
    ):  # fmt: skip
        noop(*a)
        t0 = pc()
        for _ in range(2000):
            noop(*a)
        ov[key] = (pc() - t0) / 2000
    # the first half kick + drift (later ones are fused with the previous second half kick)
    K._wall_update(*K._top_forces(*tf), *wu)
    nmove, _nnan = K._step_disks(*kd)
    steps = spec["steps"]
    builds = 0
    t_all = pc()
    for i in range(steps):
        if nmove > 0:
            t0 = pc()
            st = K._rebuild(*rb)
            acc["neighbour build"] += pc() - t0 - ov["rb"]
            builds += 1
            if st != K.OK:
                raise RuntimeError(f"rebuild failed with status {st}")
        t0 = pc()
        K._pair_forces(*pf)
        acc["pair forces+history+sums"] += pc() - t0 - ov["pf"]
        s.ctr[K.C_STEP] += 1
        if i == steps - 1:  # leave x, v, F of a whole step, as _advance does
            K._step_disks(*gk)
            break
        t0 = pc()
        ret = K._top_forces(*tf)
        t1 = pc()
        K._wall_update(*ret, *wu)
        t2 = pc()
        nmove, _nnan = K._step_disks(*gkd)
        t3 = pc()
        acc["wall update"] += (t1 - t0 - ov["tf"]) + (t2 - t1 - ov["wu"])
        acc["force completion+kicks+drift"] += t3 - t2 - ov["gkd"]
    t_replay = pc() - t_all
    # the same number of steps in one call of each driver, for comparison: one parallel region
    # per phase (_advance, the replayed path) and, with threads, one region per call
    # (_advance_par, the default), alternated twice from the same state
    from granflow.dem import system as system_module

    state = s.state_dict()
    drivers = {"advance": [], "advance_par": []}
    for _ in range(2):
        for name in drivers if nth > 1 else ("advance",):
            sim.system = type(s).from_state_dict(state)
            system_module._ONE_REGION[0] = name == "advance_par"
            t0 = pc()
            sim.advance(steps)
            drivers[name].append(pc() - t0)
    system_module._ONE_REGION[0] = True
    t_advance = min(drivers["advance"])
    t_advance_par = min(drivers["advance_par"]) if drivers["advance_par"] else None
    # output: a timeseries row (kernel _sample) and a snapshot (particles + contacts frames)
    cfg = sim.config
    ts_every = max(1, int(round(cfg["timeseries_interval"] / cfg["dt"])))
    snap_every = max(1, int(round(cfg["snapshot_interval"] / cfg["dt"])))
    sa = bind_kernel(K._sample, s, row=np.zeros(len(K.TS_COLUMNS)))
    K._sample(*sa)
    noop(*sa)
    t0 = pc()
    for _ in range(200):
        K._sample(*sa)
    t1 = pc()
    for _ in range(200):
        noop(*sa)
    t_ts = ((t1 - t0) - (pc() - t1)) / 200
    t_snap = []
    for k in range(5):
        t0 = pc()
        sim.particles_frame(k)
        sim.contacts_frame(k)
        t_snap.append(pc() - t0)
    per_step = {k: v / steps for k, v in acc.items()}
    per_step["output (timeseries row)"] = max(t_ts, 0.0) / ts_every
    per_step["output (snapshot frames)"] = statistics.median(t_snap) / snap_every
    return {
        "threads": numba.get_num_threads(),
        "threading_layer": numba.threading_layer(),
        "particles": s.n,
        "steps": steps,
        "builds": builds,
        "contacts_per_disk": float(2 * s.contacts()[0].shape[0] / s.n),
        "list_entries_per_disk": float(len(s.neighbour_pairs()) / s.n),
        "per_step_s": per_step,
        "call_overhead_s": sum(ov.values()),
        "replay_s_per_step": t_replay / steps,
        "advance_s_per_step": t_advance / steps,
        "advance_par_s_per_step": None if t_advance_par is None else t_advance_par / steps,
        "ts_every": ts_every,
        "snap_every": snap_every,
    }


def granflow_worker(spec: dict) -> int:
    """Entry point of the measurement subprocess: prints one ``RESULT {json}`` line."""
    if spec["mode"] == "prepare":
        res = prepare_state(spec)
    elif spec["mode"] == "memory":
        res = memory_run(spec)
    elif spec["mode"] == "profile":
        res = profile_granflow(spec)
    elif spec["mode"] == "paired":
        res = time_granflow_paired(spec)
    else:
        res = time_granflow(spec)
    print("RESULT " + json.dumps(res), flush=True)
    return 0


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
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)]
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
        "--profile", action="store_true", help="only the granflow step profile (kernel by kernel)"
    )
    p.add_argument(
        "--threading-layer",
        default="default",
        choices=["default", "omp", "workqueue", "tbb"],
        help="NUMBA_THREADING_LAYER of the granflow runs [default: numba's choice]",
    )
    p.add_argument("--json", type=Path, help="also write every result to this JSON file")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        return granflow_worker(json.loads(args.worker))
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


def print_profile(prof: dict) -> None:
    per = prof["per_step_s"]
    total = sum(per.values())
    print(
        f"\nprofile, {prof['threads']} thread(s) ({prof['threading_layer']}): "
        f"{prof['particles']} disks, {prof['steps']} "
        f"steps replayed kernel by kernel, {prof['builds']} list builds, "
        f"{prof['list_entries_per_disk']:.2f} list pairs per disk, coordination number "
        f"{prof['contacts_per_disk']:.2f}"
    )
    for name, t in sorted(per.items(), key=lambda kv: -kv[1]):
        print(f"  {name:30s} {1e6 * t:8.1f} us/step  {100 * t / total:5.1f} %")
    print(f"  {'sum':30s} {1e6 * total:8.1f} us/step")
    print(
        f"  one _advance call: {1e6 * prof['advance_s_per_step']:.1f} us/step "
        f"({prof['particles'] / prof['advance_s_per_step'] / 1e6:.2f} M particle-steps/s); "
        f"replay {1e6 * prof['replay_s_per_step']:.1f} us/step incl. "
        f"{1e6 * prof['call_overhead_s']:.1f} us/step of Python->numba call overhead; "
        f"output every {prof['ts_every']} (timeseries) and {prof['snap_every']} (snapshot) steps"
    )
    par = prof.get("advance_par_s_per_step")
    if par:
        print(
            f"  one _advance_par call (one parallel region, the default with threads): "
            f"{1e6 * par:.1f} us/step ({prof['particles'] / par / 1e6:.2f} M particle-steps/s)"
        )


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


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


if __name__ == "__main__":
    sys.exit(main())
