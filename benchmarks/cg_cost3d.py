"""Speed and peak memory of averaging a synthetic 3D run of growing size (issue 24 item 6).

Usage::

    python benchmarks/cg_cost3d.py [--sizes 10000x20 100000x20 100000x200] [--work DIR]
        [--window 1 2 5] [--chunk-snapshots N] [--keep]

For each size N x S it writes (snapshot by snapshot, one Parquet row group each: the writing
holds one snapshot) a 3D run directory of N flowing spheres on a jittered cubic lattice of
spacing 1 (L_x = L_z = 40 for N >= 40 000, radii 0.51-0.53, between two frozen lattice layers),
every lattice neighbour pair a contact (+x, +y, +z: ~3 N contacts per snapshot), velocities a
shear plus noise; then runs ``granflow average`` on it (both methods, ``--window``) in a child
process and prints its wall and CPU time, the particle-snapshots per CPU second and the child's
peak resident memory (``ru_maxrss``), with how ``granflow average`` read the run (whole, or by
snapshot chunks: the default above 1 GB of estimated table memory).
"""

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from granflow import schema  # noqa: E402


def write_lattice_run(path: Path, n: int, S: int, seed: int = 0) -> Path:
    """The synthetic 3D run of the module doc; returns its path."""
    rng = np.random.default_rng(seed)
    L = 40 if n >= 40000 else max(4, int(round((n / 10) ** 0.5)))
    ny = int(np.ceil(n / (L * L)))
    gx, gy, gz = np.meshgrid(np.arange(L), np.arange(ny + 2), np.arange(L), indexing="ij")
    gx, gy, gz = gx.ravel(), gy.ravel(), gz.ravel()
    kind = np.where(gy == 0, 1, np.where(gy == ny + 1, 2, 0))
    M = len(gx)
    idx = np.arange(M).reshape(L, ny + 2, L)
    pairs = []
    for ax in range(3):
        j = np.roll(idx, -1, axis=ax)
        i = idx
        if ax == 1:  # no pair across the walls' outer side
            i, j = idx[:, :-1, :], idx[:, 1:, :]
        i, j = i.ravel(), j.ravel()
        keep = (kind[i] == 0) | (kind[j] == 0)
        pairs.append((i[keep], j[keep]))
    cp = np.concatenate([p[0] for p in pairs])
    cq = np.concatenate([p[1] for p in pairs])
    radius = np.where(kind == 0, rng.uniform(0.51, 0.53, M), 0.5)
    mass = 4.0 / 3.0 * np.pi * radius**3
    H = ny + 1.0
    path.mkdir(parents=True, exist_ok=True)
    params = {"dimension": 3, "L_x": float(L), "L_z": float(L), "N": int((kind == 0).sum()),
              "note": "benchmarks/cg_cost3d.py"}  # fmt: skip
    (path / schema.RUN_JSON).write_text(json.dumps(params))
    pw = cw = None
    for s in range(S):
        jit = rng.uniform(-0.01, 0.01, (3, M)) * (kind == 0)
        x = (gx + 0.5 + jit[0]) % L
        y = gy + jit[1]
        z = (gz + 0.5 + jit[2]) % L
        vx = np.where(kind == 0, y / H + rng.normal(0, 0.1, M), np.where(kind == 2, 1.0, 0.0))
        noise = rng.normal(0, 0.1, (5, M)) * (kind == 0)
        P = {"snapshot": np.full(M, s, np.int32), "t": np.full(M, 0.1 * s),
             "id": np.arange(M, dtype=np.int32), "kind": kind.astype(np.int8), "x": x, "y": y,
             "z": z, "vx": vx, "vy": noise[0],
             "vz": noise[1], "omega_x": noise[2], "omega_y": noise[3], "omega_z": noise[4],
             "radius": radius, "mass": mass}  # fmt: skip
        d = np.stack([x[cq] - x[cp], y[cq] - y[cp], z[cq] - z[cp]])
        d[0] -= L * np.round(d[0] / L)
        d[2] -= L * np.round(d[2] / L)
        dist = np.sqrt((d**2).sum(0))
        fn = rng.exponential(1.0, len(cp))
        f = -fn * d / dist
        C = {"snapshot": np.full(len(cp), s, np.int32), "p": cp.astype(np.int32),
             "q": cq.astype(np.int32), "fx": f[0], "fy": f[1], "fz": f[2], "lx": d[0],
             "ly": d[1], "lz": d[2], "fn": fn, "ft": np.zeros(len(cp)),
             "overlap": radius[cp] + radius[cq] - dist}  # fmt: skip
        tp, tc = pa.table(P), pa.table(C)
        if pw is None:
            pw = pq.ParquetWriter(path / schema.PARTICLES, tp.schema)
            cw = pq.ParquetWriter(path / schema.CONTACTS, tc.schema)
        pw.write_table(tp)
        cw.write_table(tc)
    pw.close()
    cw.close()
    return path


CHILD = """
import resource, sys, time
t0, c0 = time.perf_counter(), time.process_time()
from granflow.cli import main
code = main(sys.argv[1:])
print("RESULT", code, time.perf_counter() - t0, time.process_time() - c0,
      resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["10000x20", "100000x20", "100000x200"])
    ap.add_argument("--work", default=None)
    ap.add_argument("--window", nargs="+", default=["1", "2", "5"])
    ap.add_argument("--chunk-snapshots", default=None)
    ap.add_argument("--threads", default="1")
    ap.add_argument("--keep", action="store_true")
    args = ap.parse_args(argv)
    work = Path(args.work or tempfile.mkdtemp(prefix="cg_cost3d_"))
    print(f"{'N':>7} {'S':>4} {'contacts/snap':>13} {'disk MB':>8} {'read':>6} "
          f"{'wall s':>7} {'CPU s':>7} {'N*S/CPU s':>10} {'peak RSS MB':>11}")  # fmt: skip
    for size in args.sizes:
        n, S = (int(v) for v in size.split("x"))
        run = work / f"run_{n}x{S}"
        if not (run / schema.CONTACTS).exists():
            write_lattice_run(run, n, S)
        meta = pq.read_metadata(run / schema.CONTACTS)
        mb = sum(f.stat().st_size for f in run.iterdir()) / 1e6
        out = work / f"avg_{n}x{S}.parquet"
        cmd = [sys.executable, "-c", CHILD, "average", str(run), "--window", *args.window,
               "--threads", args.threads, "--out", str(out)]  # fmt: skip
        if args.chunk_snapshots is not None:
            cmd += ["--chunk-snapshots", args.chunk_snapshots]
        from granflow.cg.stream import READ_BUDGET, table_bytes

        how = (
            "whole"
            if args.chunk_snapshots == "0"
            or (args.chunk_snapshots is None and table_bytes(run) <= READ_BUDGET)
            else "chunks"
        )
        p = subprocess.run(cmd, capture_output=True, text=True,
                           env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin",
                                "OMP_NUM_THREADS": "1"})  # fmt: skip
        line = [x for x in p.stdout.splitlines() if x.startswith("RESULT")]
        if p.returncode or not line or line[0].split()[1] != "0":
            print(p.stdout, p.stderr)
            return 1
        _, _, wall, cpu, rss = line[0].split()
        nmax = int(json.loads((run / schema.RUN_JSON).read_text())["N"])
        print(f"{nmax:>7} {S:>4} {meta.num_rows // S:>13} {mb:>8.0f} {how:>6} {float(wall):>7.1f} "
              f"{float(cpu):>7.1f} {nmax * S / float(cpu):>10.3g} {int(rss) / 1024:>11.0f}",
              flush=True)  # fmt: skip
        if not args.keep:
            shutil.rmtree(run)
    return 0


if __name__ == "__main__":
    sys.exit(main())
