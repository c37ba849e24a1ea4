"""The LAMMPS engine's speed with 1 and 2 MPI ranks on the paper's cell (issue 26, item 4).

The engine's own input (:func:`granflow.engines.lammps.input_script`: ``pair granular``, the
frozen rough walls, the top wall moved by granflow's wall law, the timeseries rows every
``timeseries_interval``; no dumps) on the paper's cell at V_top = 100 started from the shipped
relaxed state (``workflow/states/V100.parquet``, the study's starting state: 2930 flowing disks
plus 100 wall disks, a sheared flow at ν ≈ 0.52), run for ``--steps`` steps with 1 rank and with
2 (``mpirun -launcher fork -np 2``, as the engine does), the two alternated in ``--rounds``
rounds with the order reversed every round so that a drift of the machine cancels in the
median. Speed = LAMMPS' "Loop time" over (all atoms × steps), particle-steps per second; beside
each run the CPU share other processes took (``others``, /proc/stat), because the machine is
shared. The last line: the median over the rounds of the per-round ratio 2 ranks / 1 rank.
Compare it with what the VM gives any code on two cores in the same hour
(``python benchmarks/vm_probe.py``).

    python benchmarks/engine_ranks.py [--steps 20000] [--rounds 3] [--work /tmp/engine_ranks]
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

from machine import cpu_busy_seconds, load_average, others_fraction  # noqa: E402

LOOP = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms", re.M)


def prepare(work: Path, state: Path, v_top: float) -> dict:
    """The data file and the engine's input in ``work``; returns the config."""
    from granflow.config import make_config
    from granflow.dem.setup import state_from_file
    from granflow.engines.lammps import INPUT, input_script, write_data

    cfg = make_config({"init_state": str(state), "V_top": v_top, "seed": 1,
                       "init_velocity": 0.5, "progress": False})  # fmt: skip
    work.mkdir(parents=True, exist_ok=True)
    box = write_data(state_from_file(cfg), cfg["L_x"], work / "start.data", "engine_ranks")
    (work / INPUT).write_text(input_script(cfg))
    return {**cfg, "box": box}


def run_once(work: Path, cfg: dict, ranks: int, steps: int, tag: str) -> dict:
    """One LAMMPS process of ``steps`` steps from the data file (the paper's wall law with its
    g_p); returns its speed and the machine's load while it ran."""
    from granflow.engines.lammps import INPUT, filter_atom, find_lammps

    lmp = find_lammps()
    var = {"fresh": 1, "start": "start.data", "prefix": tag, "nsteps": steps, "filtered": 0,
           "gsoft": cfg["g_p"], "gfast": cfg["g_p"], "frate": 0.0, "dump": 0, "d0": 0,
           "d1": 0, **filter_atom(cfg["box"])}  # fmt: skip
    cmd = [lmp["lmp"], "-in", INPUT, "-log", f"{tag}.log", "-screen", "none", "-nocite"]
    for k, v in var.items():
        cmd += ["-var", k, repr(v) if isinstance(v, float) else str(v)]
    if ranks > 1:
        if lmp["mpirun"] is None:
            sys.exit("mpirun not found next to the lammps wheel: pip install 'lammps[mpi]'")
        cmd = [lmp["mpirun"], "-launcher", "fork", "-np", str(ranks), *cmd]
    busy0, t0 = cpu_busy_seconds(), time.perf_counter()
    proc = subprocess.run(cmd, cwd=work, env=lmp["env"], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    busy = cpu_busy_seconds() - busy0
    log = (work / f"{tag}.log").read_text(errors="replace")
    loops = LOOP.findall(log)
    if proc.returncode != 0 or not loops:
        sys.exit(f"LAMMPS failed ({proc.returncode}); see {work / (tag + '.log')}")
    seconds, procs, nsteps, atoms = loops[-1]
    speed = int(atoms) * int(nsteps) / float(seconds)
    # own CPU: the ranks busy for the whole loop (MPICH's ranks spin while they wait)
    others = others_fraction(busy, min(busy, ranks * wall), wall)
    return {"ranks": int(procs), "speed": speed, "loop_s": float(seconds), "others": others}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--v-top", type=float, default=100.0)
    ap.add_argument("--state", type=Path, default=ROOT / "workflow" / "states" / "V100.parquet")
    ap.add_argument("--work", type=Path, default=Path("/tmp/engine_ranks"))
    args = ap.parse_args(argv)
    cfg = prepare(args.work, args.state, args.v_top)
    print(f"load average {load_average()}; {args.steps} steps per run, V_top = {args.v_top:g}")
    ratios = []
    for k in range(args.rounds):
        order = (1, 2) if k % 2 == 0 else (2, 1)
        res = {r: run_once(args.work, cfg, r, args.steps, f"r{k}_{r}") for r in order}
        for r in order:
            x = res[r]
            print(f"round {k + 1}: {r} rank(s) {x['speed'] / 1e6:.2f} M particle-steps/s "
                  f"(loop {x['loop_s']:.1f} s, others {x['others']:.0%})")  # fmt: skip
        ratios.append(res[2]["speed"] / res[1]["speed"])
    print(f"2 ranks / 1 rank: median {statistics.median(ratios):.2f} "
          f"(rounds {', '.join(f'{r:.2f}' for r in ratios)})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
