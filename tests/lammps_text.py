"""Test helpers for the LAMMPS interop, sharing no code with :mod:`granflow.io`.

* :func:`write_dump` writes LAMMPS text dumps (``dump custom`` / ``dump local``) from plain
  lists, the way LAMMPS lays them out;
* :func:`read_dump` reads one back with nothing but ``str.split`` (plain or gzip);
* :func:`reference_profiles` averages the recipe's dumps in plain Python: LAMMPS conventions
  applied by hand (p = patom1, force on p = normal ``c_pl[3:4]`` + tangential ``c_pl[5:6]``,
  branch x_q - x_p from the dumped positions, minimum image in x), Heaviside weights written out
  from docs/cg.md: w_p = [|y_p - y| < W/2] / (W L_x) (half at the edge), w^F the fraction of the
  branch inside the window over W L_x.
"""

import gzip
import math


def write_dump(path, snaps, local=False, flags=("pp", "ff", "pp")):
    """``snaps``: list of ``(timestep, columns, rows, box)``; ``box`` = [(lo, hi)] * 3."""
    count, table = ("NUMBER OF ENTRIES", "ENTRIES") if local else ("NUMBER OF ATOMS", "ATOMS")
    out = []
    for ts, columns, rows, box in snaps:
        out.append(f"ITEM: TIMESTEP\n{ts}\nITEM: {count}\n{len(rows)}\n")
        out.append(f"ITEM: BOX BOUNDS {' '.join(flags)}\n")
        out.extend(f"{lo:.16e} {hi:.16e}\n" for lo, hi in box)
        out.append(f"ITEM: {table} {' '.join(columns)}\n")
        out.extend(" ".join(repr(v) if isinstance(v, float) else str(v) for v in r) + " \n"
                   for r in rows)  # fmt: skip
    text = "".join(out)
    if str(path).endswith(".gz"):
        with gzip.open(path, "wt") as fh:
            fh.write(text)
    else:
        with open(path, "w") as fh:
            fh.write(text)


def read_dump(path):
    """List of ``(timestep, box, {column: [values]})`` of a text dump."""
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "rt") as fh:
        lines = fh.read().split("\n")
    snaps, i = [], 0
    while i < len(lines) and lines[i].strip():
        assert lines[i] == "ITEM: TIMESTEP"
        ts = int(lines[i + 1])
        n = int(lines[i + 3])
        box = [tuple(float(v) for v in lines[i + 5 + k].split()[:2]) for k in range(3)]
        cols = lines[i + 8].split()[2:]
        data = {c: [] for c in cols}
        for r in lines[i + 9 : i + 9 + n]:
            for c, v in zip(cols, r.split(), strict=True):
                data[c].append(float(v))
        snaps.append((ts, box, data))
        i += 9 + n
    return snaps


def _phi(u, W):
    if abs(u) > W / 2:
        return 0.0
    return 0.5 / W if abs(u) == W / 2 else 1.0 / W


def _frac_inside(ya, yb, y, W):
    """Mean of the Heaviside weight along the segment [ya, yb] (times W: a fraction)."""
    if ya == yb:
        return _phi(ya - y, W) * W
    lo, hi = min(ya, yb), max(ya, yb)
    inside = max(0.0, min(hi, y + W / 2) - max(lo, y - W / 2))
    return inside / (hi - lo)


def reference_profiles(atoms_path, pairs_path, wall_types, ys, W):
    """Plain-Python profiles at heights ``ys``: rho, nu, vx, Tc_ij and Babic's Tk_xx, Tk_yy."""
    atoms = read_dump(atoms_path)
    pairs = {ts: data for ts, _, data in read_dump(pairs_path)}
    S = len(atoms)
    names = ["rho", "px", "nu", "Tc_xx", "Tc_xy", "Tc_yx", "Tc_yy"]
    acc = {n: [0.0] * len(ys) for n in names}
    per_snap = []
    for ts, box, a in atoms:
        L = box[0][1] - box[0][0]
        disks = {}
        for k in range(len(a["id"])):
            wall = int(a["type"][k]) in wall_types
            disks[int(a["id"][k])] = (wall, a["x"][k], a["y"][k], a["vx"][k], a["vy"][k],
                                      a["radius"][k], a["mass"][k])  # fmt: skip
        per_snap.append((L, disks))
        c = pairs[ts]
        for j, y in enumerate(ys):
            for wall, _x, yp, vx, _vy, r, m in disks.values():
                if wall:
                    continue
                w = _phi(yp - y, W) / L
                acc["rho"][j] += w * m / S
                acc["px"][j] += w * m * vx / S
                acc["nu"][j] += w * math.pi * r * r / S
            for k in range(len(c["c_pp[1]"])):
                fx = c["c_pl[3]"][k] + c["c_pl[5]"][k]
                fy = c["c_pl[4]"][k] + c["c_pl[6]"][k]
                if all(c[f"c_pl[{n}]"][k] == 0.0 for n in (3, 4, 5, 6)):
                    continue  # within the cutoff, out of contact
                p, q = disks[int(c["c_pp[1]"][k])], disks[int(c["c_pp[2]"][k])]
                if p[0] and q[0]:
                    continue
                lx = q[1] - p[1]
                lx -= L * round(lx / L)
                ly = q[2] - p[2]
                wf = _frac_inside(p[2], p[2] + ly, y, W) / (W * L) / S
                acc["Tc_xx"][j] += wf * lx * fx
                acc["Tc_xy"][j] += wf * lx * fy
                acc["Tc_yx"][j] += wf * ly * fx
                acc["Tc_yy"][j] += wf * ly * fy
    vbar = [acc["px"][j] / acc["rho"][j] if acc["rho"][j] > 0 else float("nan")
            for j in range(len(ys))]  # fmt: skip
    vybar = [0.0] * len(ys)
    for L, disks in per_snap:
        for j, y in enumerate(ys):
            for wall, _x, yp, _vx, vy, _r, m in disks.values():
                if not wall:
                    vybar[j] += _phi(yp - y, W) / L * m * vy / S
    vybar = [vybar[j] / acc["rho"][j] if acc["rho"][j] > 0 else 0.0 for j in range(len(ys))]
    tk = {"Tk_xx": [0.0] * len(ys), "Tk_yy": [0.0] * len(ys)}
    for L, disks in per_snap:
        for j, y in enumerate(ys):
            for wall, _x, yp, vx, vy, _r, m in disks.values():
                if wall:
                    continue
                w = _phi(yp - y, W) / L * m / S
                if w:
                    tk["Tk_xx"][j] -= w * (vx - vbar[j]) ** 2
                    tk["Tk_yy"][j] -= w * (vy - vybar[j]) ** 2
    out = {"rho": acc["rho"], "nu": acc["nu"], "vx": vbar}
    out.update({n: acc[n] for n in names[3:]})
    out.update(tk)
    return out
