"""The 3D Done-when study of issue 24: a LAMMPS plane shear of spheres, imported and averaged.

Usage::

    python benchmarks/shear3d_lammps.py [--work /work/data3d] [--np 1] [--steps-prod 100000]
        [--skip-lammps] [--table docs/results/shear3d.csv] [--figure docs/results/shear3d.png]

1. writes ``shear3d.in`` in ``--work`` and runs LAMMPS (``$LMP``, or the PyPI wheel's binary in
   /tmp/lmpvenv; ``--np 2`` runs it with ``mpirun -np 2``): 2900 free spheres, d uniform in
   [0.8, 1.2] (hash of the atom id), m = d^3 (density 6/pi), between a bottom and a top layer of
   12 x 12 frozen wall spheres (d = 1, square lattice of spacing 1, rough: spheres sit in its
   hollows), L_x = L_z = 12 periodic, no gravity; pair granular hooke k_n = 1e5, e_n = 0.5
   (damping coeff_restitution), tangential linear_history k_t = 2/7 k_n, mu = 0.5, dt = 1e-4.
   Compressed affinely to solid fraction 0.57, then the top layer slides at V_top = 10 in x at a
   FIXED height (no pressure control: LAMMPS' frozen wall does not move in y; the normal stress is
   an output, measured on the wall); after ``--steps-shear`` steps of shear, ``--snapshots``
   snapshots ``--every`` steps apart are dumped with the 3D recipe of docs/interop.md;
2. imports them with ``granflow import lammps`` (types 2 = bottom, 3 = top);
3. averages both methods at W = 1, 2, 5 (``granflow average``, heaviside, dy = 0.1);
4. writes the table (bulk means with blocking errors) and the figure: the scale dependence of
   the granular temperature (Babic vs gradient-aware, the paper's Fig. 3 for spheres) and the
   momentum balance (bulk T_yx and T_yy profiles against the top wall's stress from the forces of
   the contacts on the wall spheres, per snapshot, with blocking errors).
"""

import argparse
import glob
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

INPUT = """\
# shear3d.in -- written by benchmarks/shear3d_lammps.py (issue 24's 3D Done-when study)
variable L     equal {L}
variable kn    equal 1.0e5
variable kt    equal 2.0/7.0*${{kn}}
variable Vtop  equal {vtop}
variable ytop0 equal {ytop0}

units           lj
dimension       3
atom_style      sphere
boundary        p f p
comm_modify     vel yes
newton          on

region          box block 0 ${{L}} -0.6 $(v_ytop0+0.6) 0 ${{L}} units box
create_box      3 box
lattice         sc $(1.0/1.2^3) origin 0.5 0.5 0.5
region          fill block 0 ${{L}} 0.8 $(v_ytop0-0.8) 0 ${{L}} units box
create_atoms    1 region fill
lattice         sc 1.0 origin 0.5 0.0 0.5
region          rbot block 0 ${{L}} -0.25 0.25 0 ${{L}} units box
region          rtop block 0 ${{L}} $(v_ytop0-0.25) $(v_ytop0+0.25) 0 ${{L}} units box
create_atoms    2 region rbot
create_atoms    3 region rtop
group           free type 1
group           top  type 3
group           walls type 2 3

variable        hh atom 43758.5453*sin(12.9898*id+78.233)
variable        dd atom 0.8+0.4*(v_hh-floor(v_hh))
set             group free diameter v_dd
set             group walls diameter 1.0
set             group all density $(6.0/PI)

pair_style      granular
pair_coeff      * * hooke ${{kn}} 0.5 tangential linear_history ${{kt}} 0.0 0.5 &
                damping coeff_restitution

neighbor        0.2 bin
neigh_modify    delay 0 every 1 check yes
fix             nve all nve/sphere
fix             frz walls freeze
timestep        1.0e-4
thermo          5000

variable        vol atom 4.0/3.0*PI*radius*radius*radius
compute         vsum free reduce sum v_vol
thermo_style    custom step ke c_vsum
run             0
variable        H equal $(c_vsum/({nu}*v_L*v_L))
group           mob union free top
velocity        free create 0.5 4321 loop geom
fix             cmp mob deform 1 y final -0.6 $(v_H+0.6) remap x units box
run             {steps_compress}
unfix           cmp
change_box      all y final -0.6 $(v_H+0.6) units box

velocity        top set ${{Vtop}} 0.0 0.0
run             {steps_shear}

compute         pl all pair/local dx dy dz fx fy fz p1 p2 p3 cutoff radius
compute         pp all property/local patom1 patom2 cutoff radius
dump            d1 all custom {every} atoms.dump id type x y z vx vy vz &
                omegax omegay omegaz radius mass
dump            d2 all local {every} pairs.dump c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] &
                c_pl[4] c_pl[5] c_pl[6] c_pl[7] c_pl[8] c_pl[9]
run             {steps_prod}
"""


def lmp_binary() -> str:
    if os.environ.get("LMP"):
        return os.environ["LMP"]
    found = glob.glob("/tmp/lmpvenv/lib/python3*/site-packages/lammps/lmp")
    if not found:
        sys.exit("LAMMPS not found: set LMP or pip install lammps into /tmp/lmpvenv")
    return found[0]


def run_lammps(work: Path, args) -> None:
    text = INPUT.format(L=args.L, vtop=args.vtop, ytop0=args.ytop0, nu=args.nu,
                        steps_compress=args.steps_compress, steps_shear=args.steps_shear,
                        every=args.every, steps_prod=args.every * (args.snapshots - 1))  # fmt: skip
    (work / "shear3d.in").write_text(text)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env["LD_LIBRARY_PATH"] = "/tmp/lmpvenv/lib:" + env.get("LD_LIBRARY_PATH", "")
    cmd = [lmp_binary(), "-in", "shear3d.in", "-log", "log.lammps", "-screen", "none"]
    if args.np > 1:
        cmd = ["/tmp/lmpvenv/bin/mpirun", "-np", str(args.np), *cmd]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=work, env=env, check=True)
    print(f"LAMMPS: {time.perf_counter() - t0:.0f} s wall")


WINDOWS = (1.0, 2.0, 5.0)
METHODS = ("babic", "artoni")
#: the bulk fields of the table (region means over the bulk, per window and method)
BULK = ("rho", "nu", "vx", "dvx_dy", "eps", "Tk_xx", "Tk_yy", "Tk_zz", "Tk_xy", "Tc_yx",
        "Tc_yy", "T_yx", "T_yy", "T_xx", "T_zz", "E_gamma")  # fmt: skip


def import_run(work: Path) -> Path:
    from granflow.cli import main as granflow

    out = work / "run"
    if not (out / "run.json").exists():
        code = granflow(["import", "lammps", str(work / "atoms.dump"), "--pairs",
                         str(work / "pairs.dump"), "--kind", "2=bottom", "--kind", "3=top",
                         "--log", str(work / "log.lammps"), "--out", str(out)])  # fmt: skip
        if code:
            sys.exit(f"granflow import lammps failed ({code})")
    return out


def wall_stress(run) -> dict:
    """Per snapshot, the stress that each wall's contacts carry, as the bulk's T_yx and T_yy:
    the top wall's traction on the material (minus the force on the wall spheres) and the
    bottom's (plus the force on them, the material's normal being -y), per area L_x L_z."""
    from granflow import schema

    a = run.arrays
    S = run.n_snapshots
    area = run.L_x * run.L_z
    out = {}
    for name, kind, sign in (("top", schema.KIND_TOP_WALL, -1.0),
                             ("bottom", schema.KIND_BOTTOM_WALL, 1.0)):  # fmt: skip
        sx, sy = np.zeros(S), np.zeros(S)
        for s in range(S):
            c = slice(a.coff[s], a.coff[s + 1])
            p_wall = a.kind[a.cp[c]] == kind  # f is the force on p by q
            q_wall = a.kind[a.cq[c]] == kind
            on = np.where(p_wall, 1.0, 0.0) - np.where(q_wall, 1.0, 0.0)  # force on the wall
            sx[s] = sign * (on * a.fx[c]).sum() / area
            sy[s] = sign * (on * a.fy[c]).sum() / area
        out[name] = {"T_yx": sx, "T_yy": sy}
    return out


def mean_se(x):
    """Mean, blocking error, independent blocks and the Student-t 95 % half-width."""
    from granflow._stats import t_critical
    from granflow.cg.blocking import block_se

    se, level = block_se(np.asarray(x, dtype=float))
    blocks = len(x) // 2 ** int(level)
    return float(np.mean(x)), float(se), blocks, float(t_critical(blocks - 1) * se)


def analyse(work: Path, args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from granflow.cg import average
    from granflow.rundir import read_run
    from granflow.study.series import region_series

    run_dir = import_run(work)
    t0 = time.perf_counter()
    run = read_run(run_dir, dimensions=(2, 3))
    prof = average(run, windows=WINDOWS, methods=METHODS)
    prof.to_parquet(work / "profiles.parquet")
    print(f"averaged {run.n_snapshots} snapshots in {time.perf_counter() - t0:.0f} s")
    a = run.arrays
    flowing = a.kind == 0
    ylo, yhi = float(np.min(a.y[a.kind == 1])), float(np.max(a.y[a.kind == 2]))
    H = yhi - ylo
    bulk = (ylo + 0.3 * H, ylo + 0.7 * H)
    series = region_series(run, lambda y, W: {"bulk": (y >= bulk[0]) & (y <= bulk[1])},
                           windows=WINDOWS, methods=METHODS)  # fmt: skip
    rows = []
    for (W, method), g in series.groupby(["window", "method"], sort=False):
        for name in BULK:
            m, se, nb, half = mean_se(g[name].to_numpy())
            rows.append({"quantity": name, "where": "bulk", "window": W, "method": method,
                         "mean": m, "se": se, "blocks": nb, "t95": half})  # fmt: skip
    walls = wall_stress(run)
    for wall, d in walls.items():
        for name, x in d.items():
            m, se, nb, half = mean_se(x)
            rows.append({"quantity": name, "where": f"{wall} wall", "window": np.nan,
                         "method": "", "mean": m, "se": se, "blocks": nb, "t95": half})  # fmt: skip
    # momentum balance: bulk (W = 2, artoni) minus the top wall, per snapshot
    g = series[(series.window == 2.0) & (series.method == "artoni")]
    for name in ("T_yx", "T_yy"):
        for wall in ("top", "bottom"):
            m, se, nb, half = mean_se(g[name].to_numpy() - walls[wall][name])
            rows.append({"quantity": f"{name} bulk - wall", "where": f"{wall} wall",
                         "window": 2.0, "method": "artoni", "mean": m, "se": se,
                         "blocks": nb, "t95": half,
                         "status": "pass" if abs(m) <= half else "fail"})  # fmt: skip
    # Artoni's W-dependence is the window average of a non-uniform eps(y): the bulk mean of the
    # W = 1 artoni profile box-averaged over W (trapezoid) against the artoni profile at W
    a1 = prof[(prof.window == 1.0) & (prof.method == "artoni")]
    y = a1.y.to_numpy()
    inside = (y >= bulk[0]) & (y <= bulk[1])
    for W in WINDOWS:
        n = int(round(W / 0.1))
        k = np.ones(n + 1)
        k[0] = k[-1] = 0.5
        box = np.convolve(np.nan_to_num(a1.eps.to_numpy()), k / k.sum(), mode="same")
        rows.append({"quantity": "eps (W=1 artoni profile box-averaged over W)",
                     "where": "bulk", "window": W, "method": "artoni",
                     "mean": float(box[inside].mean())})  # fmt: skip
    table = pd.DataFrame(rows)
    table.insert(0, "n_snapshots", run.n_snapshots)
    table.insert(0, "N_free", int(flowing.sum() // run.n_snapshots))
    Path(args.table).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.table, index=False, float_format="%.6g")
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        print(table.to_string())
    figure(prof, table, bulk, walls, args.figure, plt)
    return 0


def figure(prof, table, bulk, walls, path, plt):
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.8))
    b = table[(table["where"] == "bulk")]
    for method, mk, col in (("babic", "s", "C0"), ("artoni", "o", "C3")):
        e = b[(b.quantity == "eps") & (b.method == method)]
        r = b[(b.quantity == "rho") & (b.method == method)]["mean"].to_numpy()
        T = 2.0 / 3.0 * e["mean"].to_numpy() / r
        dT = 2.0 / 3.0 * e["t95"].to_numpy() / r
        ax[0].errorbar(e.window, T, yerr=dT, fmt=mk + "-", color=col, capsize=3,
                       label=f"{method}: 2 eps / 3 rho")  # fmt: skip
        for comp, ls in (("xx", ":"), ("zz", "--")):
            k = b[(b.quantity == f"Tk_{comp}") & (b.method == method)]
            ax[0].plot(k.window, -k["mean"].to_numpy() / r, mk + ls, color=col, alpha=0.5,
                       label=f"{method}: $-T^k_{{{comp}}}/\\rho$")  # fmt: skip
    box = b[b.quantity.str.startswith("eps (W=1")]
    r = b[(b.quantity == "rho") & (b.method == "artoni")]["mean"].to_numpy()
    ax[0].plot(box.window, 2.0 / 3.0 * box["mean"].to_numpy() / r, "kx", ms=8,
               label="artoni W = 1 profile, box-averaged over W")  # fmt: skip
    ax[0].set(xlabel="window W (d)", ylabel="bulk granular temperature",
              title="scale dependence (Fig. 3 for spheres)")  # fmt: skip
    ax[0].legend(fontsize=6)
    p = prof[(prof.window == 2.0) & (prof.method == "artoni")]
    for i, (name, lab) in enumerate((("T_yx", "$T_{yx}$"), ("T_yy", "$T_{yy}$"))):
        axi = ax[1 + i]
        axi.plot(p.y, p[name], "k-", lw=1, label=f"{lab} (W = 2, artoni)")
        axi.plot(p.y, p[name.replace("T_", "Tc_")], "b--", lw=0.8, label="contact part")
        text = []
        for wall, col in (("top", "r"), ("bottom", "g")):
            axi.axhline(walls[wall][name].mean(), color=col, lw=1, label=f"{wall} wall force")
            d = table[(table.quantity == f"{name} bulk - wall") &
                      (table["where"] == f"{wall} wall")].iloc[0]  # fmt: skip
            text.append(f"bulk - {wall}: {d['mean']:.2f} +- {d['t95']:.2f}")
        axi.axvspan(*bulk, color="0.9", zorder=0)
        axi.set(xlabel="y (d)", title=f"momentum balance: {lab}")
        axi.text(0.5, 0.5, "\n".join(text) + "\n(95 %, Student t)", transform=axi.transAxes,
                 ha="center", fontsize=7)  # fmt: skip
        axi.legend(fontsize=6, loc="lower center" if name == "T_yx" else "upper center")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    print(f"figure -> {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", default="/work/data3d/run3d")
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--L", type=float, default=12.0)
    ap.add_argument("--ytop0", type=float, default=37.0)
    ap.add_argument("--nu", type=float, default=0.57)
    ap.add_argument("--vtop", type=float, default=10.0)
    ap.add_argument("--steps-compress", type=int, default=20000)
    ap.add_argument("--steps-shear", type=int, default=150000)
    ap.add_argument("--every", type=int, default=1000)
    ap.add_argument("--snapshots", type=int, default=150)
    ap.add_argument("--skip-lammps", action="store_true")
    ap.add_argument("--lammps-only", action="store_true")
    ap.add_argument("--table", default=str(ROOT / "docs" / "results" / "shear3d.csv"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "results" / "shear3d.png"))
    args = ap.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    if not args.skip_lammps:
        run_lammps(work, args)
    if args.lammps_only:
        return 0
    return analyse(work, args)


if __name__ == "__main__":
    sys.exit(main())
