"""How much LAMMPS' dumped contact forces miss of the forces its integrator applied.

``compute pair/local`` (``PairGranular::single``) evaluates a pair's force when the dump is
written, at the end of the step, with the full-step velocities v(n); the integrator applied the
force computed with the half-step velocities v(n) - f(n) dt / 2m (docs/interop.md, "LAMMPS
conventions"). With ``pair granular`` hooke and ``damping coeff_restitution`` the two differ by
the normal damping of the velocity change, eta_n (dv_ij . n) n with
dv_ij = (dt/2) (f_i/m_i - f_j/m_j) and eta_n = sqrt(4 m_eff k_n / (1 + (pi / ln e_n)^2)); the
tangential force of ``linear_history`` with x_gamma,t = 0 has no damping. In a collision
dv_ij . n has the sign of the repulsion, so the dumped (full-step) force is systematically the
weaker one: granflow's own snapshots hold the applied forces, the imported LAMMPS runs the
dumped ones.

The script continues the last snapshot of a granflow run directory with LAMMPS (the input of
``benchmarks/lammps_crosscheck.py`` with the per-atom forces added to the atom dump), then sums
over every dumped contact the branch-weighted forces sum(F_a r_b) (the contact stress times the
area) for the dumped force and for the correction to the applied one, and prints their ratio
for the yy and xy components, in the whole cell and in the bulk (farther than 15 d from both
wall rows), with the kinetic share sum(m u_a u_b) / (kinetic + contact) of the same snapshots
(u: v minus the fitted line v_x(y)) to turn it into the bias of P and T_xy.

    python benchmarks/lammps_dump_damping.py RUN_DIR [--work DIR] [--steps 200000] [--every 500]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from lammps_crosscheck import INPUT, write_data  # noqa: E402

from granflow.dem.contact import damping_coefficient_factor  # noqa: E402
from granflow.engines.lammps import find_lammps  # noqa: E402
from granflow.io.dump import snapshots  # noqa: E402

FLOWING = 1  # the data file's types: 1 flowing, 2 bottom wall, 3 top wall


def sums(atoms: Path, pairs: Path, dt: float, k_n: float, e_n: float, margin: float) -> dict:
    """The branch-weighted force sums of the dumped contacts and of their corrections."""
    # eta_n^2 / m_eff: LAMMPS' 4 k_n / (1 + (pi / ln e_n)^2) is granflow's c(e_n)^2 k_n
    eta2 = damping_coefficient_factor(e_n) ** 2 * k_n
    keys = ("Syy", "dSyy", "Sxy", "dSxy", "Syy_bulk", "dSyy_bulk", "Sxy_bulk", "dSxy_bulk",
            "Kyy", "Kxy")  # fmt: skip
    tot = dict.fromkeys(keys, 0.0)
    n_frames = 0
    pair_frames = snapshots([pairs], "NUMBER OF ENTRIES", "ENTRIES")
    for A, C in zip(snapshots([atoms]), pair_frames, strict=True):
        if A.timestep != C.timestep:
            raise SystemExit(f"{atoms} and {pairs}: frames of steps {A.timestep} and {C.timestep}")
        if A.timestep == 0:  # the first dump: velocities and forces of the same step, no test
            continue
        n_frames += 1
        row = {int(i): k for k, i in enumerate(A.column("id"))}
        typ, y, vx, vy, m, fx, fy = (
            A.column(c) for c in ("type", "y", "vx", "vy", "mass", "fx", "fy")
        )
        flow = typ == FLOWING
        y_bot, y_top = y[typ == 2].mean(), y[typ == 3].mean()
        pl = [C.column(f"c_pl[{k}]") for k in range(1, 7)]  # dx dy fx fy p1 p2 of the recipe
        i = np.array([row[int(a)] for a in C.column("c_pp[1]")])
        j = np.array([row[int(b)] for b in C.column("c_pp[2]")])
        rx, ry = pl[0], pl[1]  # x_i - x_j
        r = np.hypot(rx, ry)
        nx, ny = rx / r, ry / r
        Fx, Fy = pl[2] + pl[4], pl[3] + pl[5]  # normal + tangential, on i
        acc = np.where(flow, 1.0, 0.0)[:, None] * np.c_[fx, fy] / m[:, None]  # walls: frozen
        dvn = 0.5 * dt * ((acc[i, 0] - acc[j, 0]) * nx + (acc[i, 1] - acc[j, 1]) * ny)
        m_eff = np.where(flow[i] & flow[j], m[i] * m[j] / (m[i] + m[j]),
                         np.where(flow[i], m[i], m[j]))  # fmt: skip
        corr = np.sqrt(eta2 * m_eff) * dvn  # applied - dumped normal force on i, along n
        dFx, dFy = corr * nx, corr * ny
        y_mid = 0.5 * (y[i] + y[j])
        bulk = (y_mid > y_bot + margin) & (y_mid < y_top - margin)
        for tag, sel in (("", slice(None)), ("_bulk", bulk)):
            tot["Syy" + tag] += np.sum((Fy * ry)[sel])
            tot["dSyy" + tag] += np.sum((dFy * ry)[sel])
            tot["Sxy" + tag] += np.sum((Fx * ry)[sel])
            tot["dSxy" + tag] += np.sum((dFx * ry)[sel])
        u = vx[flow] - np.polyval(np.polyfit(y[flow], vx[flow], 1), y[flow])
        tot["Kyy"] += np.sum(m[flow] * vy[flow] ** 2)
        tot["Kxy"] += np.sum(m[flow] * u * vy[flow])
    tot["frames"] = n_frames
    return tot


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path, help="a granflow run directory (its last snapshot)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/granflow-dump-damping"))
    ap.add_argument("--settle", type=int, default=10000, help="steps before the dumps")
    ap.add_argument("--steps", type=int, default=200000, help="steps with dumps")
    ap.add_argument("--every", type=int, default=500, help="steps between dumps")
    ap.add_argument("--bulk-margin", type=float, default=15.0)
    args = ap.parse_args(argv)
    args.work.mkdir(parents=True, exist_ok=True)
    state = write_data(args.run_dir, args.work / "state.data")
    p = state["params"]["parameters"]
    if p.get("gamma_t", 0.0) != 0.0:
        raise SystemExit(f"{args.run_dir}: gamma_t = {p['gamma_t']} (the input has gamma_t = 0)")
    script = INPUT.read_text().replace("omegaz radius mass", "omegaz radius mass fx fy")
    if "mass fx fy" not in script:
        raise SystemExit(f"{INPUT}: its atom dump is not the one this script extends")
    (args.work / "in.lammps").write_text(script)
    var = {"data": "state.data", "kn": p["k_n"], "kt": p["k_t"], "en": p["e_n"], "mu": p["mu"],
           "dt": p["dt"], "Vtop": p["V_top"], "nsettle": args.settle, "nprod": args.steps,
           "nsnap": args.every, "nwall": 100}  # fmt: skip
    lmp = find_lammps()
    cmd = [lmp["lmp"], "-in", "in.lammps", "-log", "log.lammps", "-screen", "none", "-nocite"]
    for k, v in var.items():
        cmd += ["-var", k, repr(v) if isinstance(v, float) else str(v)]
    subprocess.run(cmd, cwd=args.work, env=lmp["env"], check=True)
    t = sums(args.work / "atoms.dump", args.work / "pairs.dump", float(p["dt"]),
             float(p["k_n"]), float(p["e_n"]), args.bulk_margin)  # fmt: skip
    print(f"{args.run_dir}: V_top = {p['V_top']:g}, {t['frames']} dumps of {args.every} steps")
    for comp in ("yy", "xy"):
        rel = t["dS" + comp] / t["S" + comp]
        print(f"  contact {comp}: (applied - dumped) / dumped = {rel:+.4f}"
              f" (bulk {t[f'dS{comp}_bulk'] / t[f'S{comp}_bulk']:+.4f}); kinetic share "
              f"{t['K' + comp] / (t['K' + comp] + t['S' + comp]):.3f}; on the total stress "
              f"{t['dS' + comp] / (t['K' + comp] + t['S' + comp]):+.4f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
