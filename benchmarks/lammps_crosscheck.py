"""granflow's DEM against LAMMPS on the same state (issue 12, part 4).

For each granflow run directory given (one per V_top): the last snapshot of the run, walls
included, becomes a LAMMPS data file; LAMMPS ``pair granular`` (hooke + ``damping
coeff_restitution`` + ``tangential linear_history``, the run's k_n, k_t, e_n, mu; ``fix freeze``
wall rows, the top one sliding at V_top at the snapshot's height; disc inertia; the input is
``benchmarks/lammps/crosscheck.in``) first shears for ``--settle-strain`` units of strain (the
handover loses the tangential springs: LAMMPS starts with an empty contact history), then runs
a production of ``--production`` time units (default: the granflow run's) with the recipe's
dumps every snapshot interval. The LAMMPS run is imported with ``granflow import lammps``; both
run directories are averaged with ``granflow average`` (W = 1, artoni; profiles written next to
the LAMMPS run) and reduced to bulk quantities per snapshot by :func:`bulk_series`:

* the bulk is the slab farther than ``--bulk-margin`` (default 15 d, the study's) from the mean
  centre line of each wall row, per snapshot;
* ``nu``: solid fraction of the flowing disks whose centres lie in the slab;
* ``gdot``: the slope of the mass-weighted least-squares line v_x(y) of those disks;
* ``P = -(Tc_yy + Tk_yy)`` and ``mu_eff = T_xy / P`` with the contact stress
  ``Tc_ij = sum(f l_i f_j) / (L_x h)`` over contacts (f: the fraction of the branch inside the
  slab, the Heaviside w^F) and the kinetic stress ``Tk_ij = -sum(m u_i u_j) / (L_x h)``,
  u = v minus the fitted line (x) and the slab mean (y);
* the top-wall forces per length, ``P_w = F_y / L_x`` and ``tau_w = -F_x / L_x`` (F: force of
  the grains on the top row; tau_w > 0 is the shear stress it transmits): granflow's
  ``timeseries.parquet``, LAMMPS's ``fix store/force`` sums every 0.01 time units.

Errors: the series is cut into contiguous blocks of ``--block-time`` time units (default 16:
8 blocks of a 128-time-unit production); the error of the mean is the spread of the block means over
sqrt(blocks) (mu_eff: of the block ratios). The integrated autocorrelation time tau of each
series is printed next to it; a block shorter than 5 tau makes the error untrustworthy and the
row is marked ``unresolved``. z = (granflow - LAMMPS) / sqrt(se_g^2 + se_L^2).

    .venv/bin/python benchmarks/lammps_crosscheck.py RUN_V1 RUN_V10 RUN_V100 [--production 64]
        [--work /tmp/granflow-crosscheck] [--bench-dir /tmp/granflow-bench] [--np 1] [--parallel]

LAMMPS comes from PyPI (``lammps[mpi]``) in ``--bench-dir``/lmpvenv, installed when missing.
A LAMMPS run already imported in ``--work``/V<V_top>/run is reused (only the reduction runs).
The table is printed and written to ``--work``/crosscheck.json; the measured table, its date
and the commands are in docs/interop.md.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]
INPUT = REPO / "benchmarks" / "lammps" / "crosscheck.in"
sys.path.insert(0, str(REPO))

from granflow import schema  # noqa: E402
from granflow.cli import main as granflow  # noqa: E402
from granflow.engines.lammps import write_data as write_lammps_data  # noqa: E402
from granflow.rundir import read_columns, read_params, read_run  # noqa: E402


def ensure_lammps(bench_dir: Path) -> dict:
    """``lmp`` of ``lammps[mpi]`` in ``bench_dir/lmpvenv`` (pip-installed when missing)."""
    venv = bench_dir / "lmpvenv"
    pattern = str(venv / "lib" / "python3*" / "site-packages" / "lammps" / "lmp")
    if not glob.glob(pattern):
        print(f"installing lammps[mpi] into {venv} ...", flush=True)
        bench_dir.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(venv / "bin" / "pip"), "install", "-q", "lammps[mpi]"], check=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env["LD_LIBRARY_PATH"] = os.pathsep.join(
        p for p in (str(venv / "lib"), env.get("LD_LIBRARY_PATH", "")) if p
    )
    return {"lmp": sorted(glob.glob(pattern))[0], "mpirun": str(venv / "bin" / "mpirun"),
            "env": env}  # fmt: skip


# ----------------------------------------------------------------------------- handover


def write_data(run_dir: Path, path: Path, which: int = -1) -> dict:
    """LAMMPS data file of snapshot ``which`` (position; -1: the last) of ``run_dir``."""
    params = read_params(run_dir)
    P = read_columns(run_dir, schema.PARTICLES)
    label = np.unique(P.snapshot.to_numpy())[which]
    last = P[P.snapshot == label].sort_values("id")
    L_x = float(params["L_x"])
    flow = last[last.kind == schema.KIND_FLOWING]
    m_expected = 4.0 * flow.radius**2  # m = d^2: LAMMPS density/disc 4/pi gives it
    if not np.allclose(flow.mass, m_expected, rtol=1e-12):
        raise SystemExit(f"{run_dir}: masses are not d^2; density/disc 4/pi would not match")
    arrays = {c: last[c].to_numpy() for c in ("x", "y", "vx", "vy", "omega", "radius", "kind")}
    title = f"granflow {run_dir} snapshot {int(last.snapshot.iloc[0])} t = {last.t.iloc[0]}"
    write_lammps_data(arrays, L_x, path, title)  # the engine's writer: types 1, 2, 3 by kind
    top = last[last.kind == schema.KIND_TOP_WALL].y.mean()
    bot = last[last.kind == schema.KIND_BOTTOM_WALL].y.mean()
    return {"params": params, "H": float(top - bot), "t_handover": float(last.t.iloc[0]),
            "N": int(len(flow)), "atoms": int(len(last))}  # fmt: skip


def run_lammps(lmp, run_dir: Path, work: Path, args) -> tuple[Path, dict]:
    """LAMMPS continuation of ``run_dir`` in ``work``; returns the imported run directory."""
    work.mkdir(parents=True, exist_ok=True)
    state = write_data(run_dir, work / "state.data", args.snapshot)
    p = state["params"]["parameters"]
    dt = float(p["dt"])
    V = float(p["V_top"])
    t_prod = args.production or float(p["t_production"])
    nsnap = int(round(float(p["snapshot_interval"]) / dt))
    nprod = int(round(t_prod / dt / nsnap)) * nsnap
    nsettle = int(round(args.settle_strain * state["H"] / abs(V) / dt))
    if p.get("gamma_t", 0.0) != 0.0:
        raise SystemExit(f"{run_dir}: gamma_t = {p['gamma_t']} (the input has gamma_t = 0)")
    var = {"data": "state.data", "kn": p["k_n"], "kt": p["k_t"], "en": p["e_n"], "mu": p["mu"],
           "dt": dt, "Vtop": V, "nsettle": nsettle, "nprod": nprod, "nsnap": nsnap,
           "nwall": int(round(0.01 / dt))}  # fmt: skip
    cmd = [lmp["lmp"], "-in", str(INPUT), "-log", "log.lammps", "-screen", "none"]
    for k, v in var.items():
        cmd += ["-var", k, repr(v) if isinstance(v, float) else str(v)]
    if args.np > 1:
        cmd = [lmp["mpirun"], "-np", str(args.np), *cmd]
    out = work / "run"
    if not (out / schema.RUN_JSON).exists():
        t0 = time.perf_counter()
        print(
            f"  LAMMPS V_top = {V:g}: settle {nsettle} steps ({args.settle_strain} strain), "
            f"production {nprod} steps ({nprod * dt:g} time units), {state['atoms']} atoms",
            flush=True,
        )
        subprocess.run(cmd, cwd=work, env=lmp["env"], check=True)
        seconds = time.perf_counter() - t0
        (work / "seconds.txt").write_text(f"{seconds:.1f}\n")
        print(f"  LAMMPS V_top = {V:g} took {seconds:.0f} s", flush=True)
        rc = granflow(["import", "lammps", str(work / "atoms.dump"), "--pairs",
                       str(work / "pairs.dump"), "--out", str(out), "--kind", "2=bottom",
                       "--kind", "3=top", "--log", str(work / "log.lammps")])  # fmt: skip
        if rc != 0:
            raise SystemExit(f"granflow import lammps failed on {work}")
    nprod = read_params(out)["timesteps"][-1]  # as run
    m = re.search(r"SETTLE START nsettle=(\d+)", (work / "log.lammps").read_text())
    nsettle = int(m.group(1)) if m else nsettle
    fs = work / "seconds.txt"
    seconds = float(fs.read_text()) if fs.exists() else float("nan")
    state.update(
        settle_strain=nsettle * dt * abs(V) / state["H"],
        nsettle=nsettle,
        nprod=nprod,
        t_prod=nprod * dt,
        V_top=V,
        dt=dt,
        seconds=seconds,
    )
    return out, state


# ----------------------------------------------------------------------------- reduction


def bulk_series(run_dir: Path, margin: float) -> pd.DataFrame:
    """Per-snapshot bulk nu, gdot, P, T_xy of a run directory (see the module doc)."""
    run = read_run(run_dir)
    r = run.arrays
    rows = []
    for s in range(run.n_snapshots):
        a, b = r.poff[s], r.poff[s + 1]
        kind, y = r.kind[a:b], r.y[a:b]
        ybot = y[kind == schema.KIND_BOTTOM_WALL].mean()
        ytop = y[kind == schema.KIND_TOP_WALL].mean()
        lo, hi = ybot + margin, ytop - margin
        h = hi - lo
        if not h > 0:
            raise SystemExit(f"{run_dir}: the cell (H = {ytop - ybot:.3g}) has no bulk")
        area = run.L_x * h
        sel = (kind == schema.KIND_FLOWING) & (y >= lo) & (y < hi)
        m, ys = r.mass[a:b][sel], y[sel]
        vx, vy = r.vx[a:b][sel], r.vy[a:b][sel]
        nu = np.sum(np.pi * r.radius[a:b][sel] ** 2) / area
        ym = np.average(ys, weights=m)
        vxm = np.average(vx, weights=m)
        gdot = np.sum(m * (ys - ym) * (vx - vxm)) / np.sum(m * (ys - ym) ** 2)
        ux = vx - vxm - gdot * (ys - ym)
        uy = vy - np.average(vy, weights=m)
        tk_xy = -np.sum(m * ux * uy) / area
        tk_yy = -np.sum(m * uy * uy) / area
        c0, c1 = r.coff[s], r.coff[s + 1]
        ya = r.y[r.cp[c0:c1]]
        yb = ya + r.ly[c0:c1]
        y0, y1 = np.minimum(ya, yb), np.maximum(ya, yb)
        inside = np.clip(np.minimum(y1, hi) - np.maximum(y0, lo), 0.0, None)
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.where(y1 > y0, inside / (y1 - y0), ((y0 >= lo) & (y0 < hi)) * 1.0)
        lx, ly, fx, fy = r.lx[c0:c1], r.ly[c0:c1], r.fx[c0:c1], r.fy[c0:c1]
        tc_xy = np.sum(frac * lx * fy) / area
        tc_yx = np.sum(frac * ly * fx) / area
        tc_yy = np.sum(frac * ly * fy) / area
        T_xy = 0.5 * (tc_xy + tc_yx) + tk_xy
        rows.append({"t": run.t[s], "nu": nu, "gdot": gdot, "T_xy": T_xy, "P": -(tc_yy + tk_yy)})
    return pd.DataFrame(rows)


def tau_int(x: np.ndarray, dt: float) -> float:
    """Integrated autocorrelation time (time units) of a series sampled every ``dt``."""
    x = np.asarray(x, float) - np.mean(x)
    n = len(x)
    if n < 8 or not np.any(x):
        return float("nan")
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    acf /= acf[0]
    tau = 0.5
    for k in range(1, n // 2):  # Sokal's window: sum until k >= 5 tau
        tau += acf[k]
        if k >= 5 * tau:
            break
    return float(tau * dt)


def blocked(t: np.ndarray, x: np.ndarray, tb: float, y: np.ndarray | None = None) -> dict:
    """Mean, error from blocks of ``tb`` time units (and tau) of x, or of the ratio x / y."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    nb = max(2, int(len(x) * dt / tb + 1e-6))
    n = len(x) // nb * nb
    xb = x[:n].reshape(nb, -1).mean(axis=1)
    if y is None:
        mean, vals, series = float(np.mean(x)), xb, x
    else:
        yb = y[:n].reshape(nb, -1).mean(axis=1)
        mean, vals, series = float(np.mean(x) / np.mean(y)), xb / yb, x / y
    se = float(np.std(vals, ddof=1) / np.sqrt(nb))
    tau = tau_int(series, dt)
    block = (n // nb) * dt
    return {"mean": mean, "se": se, "tau": tau, "block": block, "nblocks": nb,
            "resolved": bool(np.isfinite(tau) and block >= 5 * tau)}  # fmt: skip


def reduce(run_dir: Path, walls: pd.DataFrame, margin: float, tb: float) -> dict:
    b = bulk_series(run_dir, margin)
    t = b.t.to_numpy()
    out = {
        "P": blocked(t, b.P.to_numpy(), tb),
        "mu_eff": blocked(t, b.T_xy.to_numpy(), tb, b.P.to_numpy()),
        "nu": blocked(t, b.nu.to_numpy(), tb),
        "gdot": blocked(t, b.gdot.to_numpy(), tb),
    }
    tw = walls.t.to_numpy()
    out["P_w"] = blocked(tw, walls.P_w.to_numpy(), tb)
    out["tau_w"] = blocked(tw, walls.tau_w.to_numpy(), tb)
    return out


def granflow_walls(run_dir: Path, L_x: float) -> pd.DataFrame:
    ts = pd.read_parquet(run_dir / schema.TIMESERIES)
    return pd.DataFrame({"t": ts.t, "P_w": ts.P_w, "tau_w": -ts.F_shear_top / L_x})


def lammps_walls(work: Path, L_x: float, dt: float) -> pd.DataFrame:
    a = np.loadtxt(work / "walls.txt", comments="#")
    return pd.DataFrame({"t": a[:, 0] * dt, "P_w": a[:, 2] / L_x, "tau_w": -a[:, 1] / L_x})


def fmt(r: dict) -> str:
    flag = "" if r["resolved"] else "*"
    return f"{r['mean']:.4g} ± {r['se']:.2g}{flag}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="granflow run directories (one per V_top)")
    ap.add_argument("--production", type=float, help="LAMMPS production (default: granflow's)")
    ap.add_argument("--settle-strain", type=float, default=1.0)
    ap.add_argument("--snapshot", type=int, default=-1,
                    help="granflow snapshot handed over (position; -1: the last)")  # fmt: skip
    ap.add_argument("--bulk-margin", type=float, default=15.0)
    ap.add_argument("--block-time", type=float, default=16.0, help="block length (time units)")
    ap.add_argument("--np", type=int, default=1, help="MPI ranks of LAMMPS")
    ap.add_argument("--work", type=Path, default=Path("/tmp/granflow-crosscheck"))
    bench = os.environ.get("GRANFLOW_BENCH_DIR", "/tmp/granflow-bench")
    ap.add_argument("--bench-dir", type=Path, default=Path(bench))
    ap.add_argument("--parallel", action="store_true",
                    help="run the LAMMPS jobs of all V_top at once (one process each)")  # fmt: skip
    args = ap.parse_args(argv)
    lmp = ensure_lammps(args.bench_dir)
    print(f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  LAMMPS {lmp['lmp']}")
    jobs = []
    for run_dir in args.runs:
        params = read_params(run_dir)
        V = params["parameters"]["V_top"]
        jobs.append((run_dir, params, V, args.work / f"V{V:g}"))
        print(f"V_top = {V:g}: granflow {run_dir}", flush=True)
    if args.parallel:
        with ThreadPoolExecutor(len(jobs)) as pool:
            done = list(pool.map(lambda j: run_lammps(lmp, j[0], j[3], args), jobs))
    else:
        done = [run_lammps(lmp, j[0], j[3], args) for j in jobs]
    table = []
    for (run_dir, params, V, work), (lrun, state) in zip(jobs, done, strict=True):
        for name, rd in (("granflow", run_dir), ("lammps", lrun)):
            prof = work / f"profiles_{name}.parquet"
            if not prof.exists():
                granflow(["average", str(rd), "--window", "1", "--method", "artoni", "--out",
                          str(prof)])  # fmt: skip
        L_x = float(params["L_x"])
        g = reduce(run_dir, granflow_walls(run_dir, L_x), args.bulk_margin, args.block_time)
        lw = lammps_walls(work, L_x, state["dt"])
        lam = reduce(lrun, lw, args.bulk_margin, args.block_time)
        t_g = float(params["parameters"]["t_production"])
        row = {"V_top": V, "H": state["H"], "t_granflow": t_g, "t_lammps": state["t_prod"],
               "settle_strain": state["settle_strain"],
               "lammps_seconds": state["seconds"]}  # fmt: skip
        for q in g:
            se = np.hypot(g[q]["se"], lam[q]["se"])
            z = (g[q]["mean"] - lam[q]["mean"]) / se if se > 0 else float("nan")
            resolved = g[q]["resolved"] and lam[q]["resolved"]
            row[q] = {"granflow": g[q], "lammps": lam[q], "z": z, "resolved": resolved}
        table.append(row)
        (args.work / "crosscheck.json").write_text(json.dumps(table, indent=2))
    print()
    print("| V_top | H | quantity | granflow | LAMMPS | z | tau g / L | verdict |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for row in table:
        for q in ("P", "mu_eff", "nu", "gdot", "P_w", "tau_w"):
            c = row[q]
            verdict = ("unresolved" if not c["resolved"]
                       else ("ok" if abs(c["z"]) <= 3 else "DIFFERS"))  # fmt: skip
            print(
                f"| {row['V_top']:g} | {row['H']:.2f} | {q} | {fmt(c['granflow'])} | "
                f"{fmt(c['lammps'])} | {c['z']:+.2f} | {c['granflow']['tau']:.2g} / "
                f"{c['lammps']['tau']:.2g} | {verdict} |"
            )
    print("\nLAMMPS settle strain: " + ", ".join(f"{r['settle_strain']:.2g}" for r in table))
    print("(* block shorter than 5 tau: error not trustworthy.) production: granflow "
          + ", ".join(f"{r['t_granflow']:g}" for r in table) + "; LAMMPS "
          + ", ".join(f"{r['t_lammps']:g}" for r in table) + " time units")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
