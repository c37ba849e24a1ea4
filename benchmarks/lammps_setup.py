"""LAMMPS for the benchmarks: the installer, the input's parameters, one timed run.

:func:`ensure_lammps` finds or installs ``lammps[mpi]`` from PyPI into a virtual environment
outside the repository (``BENCH_DIR/lmpvenv``) and returns how to run it (or None when that is
not possible); :func:`run_lammps` runs ``benchmarks/lammps/shear2d.in`` once, serially or with
``mpirun -np N``, and returns the speed of its production loop ("Loop time"). Imported by
``benchmarks/vs_lammps.py`` and by other code that needs a LAMMPS (not a script itself).
"""

from __future__ import annotations

import glob
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from machine import CLK_TCK, cpu_busy_from_fields, others_fraction

REPO = Path(__file__).resolve().parents[1]
LAMMPS_INPUT = REPO / "benchmarks" / "lammps" / "shear2d.in"
SHARED_INPUT = REPO.parent / "shared" / "bench" / "lammps" / "shear2d.in"
DEFAULT_BENCH_DIR = Path(os.environ.get("GRANFLOW_BENCH_DIR", "/tmp/granflow-bench"))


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
