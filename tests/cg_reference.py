"""Naive pure-Python reference of :func:`granflow.cg.fields.average` (values only, no errors).

Written from the formulas of docs/cg.md without sharing code with granflow.cg: a triple loop
over snapshots x grid points x disks (and contacts), kernels re-implemented with ``math``.
Only for small cases.
"""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd


def assert_agrees(got, ref, names, rtol=1e-12):
    """Every field ``names`` of the table rows ``got`` equals the reference lists ``ref``."""
    assert np.allclose(got.y, ref["y"], atol=1e-9)
    for name in names:
        a = got[name].to_numpy()
        b = np.asarray(ref[name], dtype=float)
        scale = np.nanmax(np.abs(b)) + 1e-300
        ok = np.isclose(a, b, rtol=rtol, atol=rtol * scale, equal_nan=True)
        assert ok.all(), (name, np.nanmax(np.abs(a - b)) / scale)


def _phi(u, W, kernel):
    h = W / 2
    if abs(u) > h:
        return 0.0
    if kernel == "heaviside":
        return 0.5 / W if abs(u) == h else 1.0 / W
    if kernel == "lucy":
        s = abs(u) / h
        return 5 / (4 * h) * (1 - 6 * s**2 + 8 * s**3 - 3 * s**4)
    sig = W / 6
    Z = math.erf(3 / math.sqrt(2))
    return math.exp(-(u**2) / (2 * sig**2)) / (sig * math.sqrt(2 * math.pi) * Z)


def _cdf(u, W, kernel):
    h = W / 2
    u = min(max(u, -h), h)
    if kernel == "heaviside":
        return (u + h) / W
    if kernel == "lucy":
        s = u / h
        sign = 1 if s >= 0 else -1
        a = abs(s)
        half = 5 / 4 * (a - 2 * a**3 + 2 * a**4 - 0.6 * a**5)
        return 0.5 + sign * half
    sig = W / 6
    Z = math.erf(3 / math.sqrt(2))
    return (math.erf(u / (sig * math.sqrt(2))) + Z) / (2 * Z)


def _wF(ya, yb, y, W, kernel):
    if abs(yb - ya) < 1e-9 * W:
        return _phi((ya + yb) / 2 - y, W, kernel)
    return (_cdf(yb - y, W, kernel) - _cdf(ya - y, W, kernel)) / (yb - ya)


def _interp(ygrid, g, yp):
    if yp <= ygrid[0]:
        return g[0]
    if yp >= ygrid[-1]:
        return g[-1]
    dy = ygrid[1] - ygrid[0]
    k = int(math.floor((yp - ygrid[0]) / dy))
    k = min(k, len(g) - 2)
    a = (yp - ygrid[k]) / dy
    return (1 - a) * g[k] + a * g[k + 1]


def _d(f, dy):
    n = len(f)
    out = [0.0] * n
    for k in range(n):
        if k == 0:
            out[k] = (f[1] - f[0]) / dy
        elif k == n - 1:
            out[k] = (f[-1] - f[-2]) / dy
        else:
            out[k] = (f[k + 1] - f[k - 1]) / (2 * dy)
    return out


def reference(run_dir, W, method, kernel="heaviside", dy=0.1):
    """Dict field -> list over the grid, for one window and method."""
    run_dir = Path(run_dir)
    L_x = json.loads((run_dir / "run.json").read_text())["L_x"]
    P = pd.read_parquet(run_dir / "particles.parquet")
    C = pd.read_parquet(run_dir / "contacts.parquet")
    i0 = math.floor(P.y.min() / dy)
    i1 = math.ceil(P.y.max() / dy)
    ys = [i0 * dy + k * dy for k in range(i1 - i0 + 1)]
    ny = len(ys)
    snaps = sorted(P.snapshot.unique())
    S = len(snaps)
    names = ["m0", "area", "px", "py", "m1", "m2"] + [f"Tc{i}" for i in range(8)]
    acc = {n: [0.0] * ny for n in names}
    parts = {}
    for s in snaps:
        ps = P[P.snapshot == s]
        parts[s] = {int(r.id): r for r in ps.itertuples()}
        for k, y in enumerate(ys):
            for r in ps.itertuples():
                if r.kind != 0:
                    continue
                w = _phi(r.y - y, W, kernel) / L_x
                acc["m0"][k] += w * r.mass / S
                acc["area"][k] += w * math.pi * r.radius**2 / S
                acc["px"][k] += w * r.mass * r.vx / S
                acc["py"][k] += w * r.mass * r.vy / S
                acc["m1"][k] += w * r.mass * (r.y - y) / S
                acc["m2"][k] += w * r.mass * (r.y - y) ** 2 / S
            for c in C[C.snapshot == s].itertuples():
                p, q = parts[s][c.p], parts[s][c.q]
                if p.kind != 0 and q.kind != 0:
                    continue
                ya, yb = p.y, p.y + c.ly
                wf = _wF(ya, yb, y, W, kernel) / L_x
                ws = (_phi(ya - y, W, kernel) + _phi(yb - y, W, kernel)) / (2 * L_x)
                dy_ = [c.lx * c.fx, c.lx * c.fy, c.ly * c.fx, c.ly * c.fy]
                for j in range(4):
                    acc[f"Tc{j}"][k] += wf * dy_[j] / S
                    acc[f"Tc{j + 4}"][k] += ws * dy_[j] / S
    vbx = [acc["px"][k] / acc["m0"][k] if acc["m0"][k] > 0 else None for k in range(ny)]
    vby = [acc["py"][k] / acc["m0"][k] if acc["m0"][k] > 0 else None for k in range(ny)]

    def fill(v):
        ok = [k for k in range(ny) if v[k] is not None]
        return [v[min(ok, key=lambda j, k=k: (abs(j - k), j))] for k in range(ny)]

    fbx, fby = fill(vbx), fill(vby)
    acc2 = {n: [0.0] * ny for n in ["Kxx", "Kxy", "Kyy", "qkx", "qky", "qcx", "qcy", "gk"]}
    energy = ["power_n", "power_t", "power_slip", "energy_n", "energy_t"]
    has_energy = all(n in C.columns for n in energy)
    acc3 = {n: [0.0] * ny for n in energy}

    def vt(r, k):
        if method == "babic":
            return r.vx - fbx[k], r.vy - fby[k]
        return r.vx - _interp(ys, fbx, r.y), r.vy - _interp(ys, fby, r.y)

    for s in snaps:
        for k, y in enumerate(ys):
            for r in parts[s].values():
                if r.kind != 0:
                    continue
                w = _phi(r.y - y, W, kernel) / L_x * r.mass / S
                ux, uy = vt(r, k)
                acc2["Kxx"][k] += w * ux * ux
                acc2["Kxy"][k] += w * ux * uy
                acc2["Kyy"][k] += w * uy * uy
                acc2["qkx"][k] -= 0.5 * w * (ux * ux + uy * uy) * ux
                acc2["qky"][k] -= 0.5 * w * (ux * ux + uy * uy) * uy
            for c in C[C.snapshot == s].itertuples():
                p, q = parts[s][c.p], parts[s][c.q]
                if p.kind != 0 and q.kind != 0:
                    continue
                ya, yb = p.y, p.y + c.ly
                wf = _wF(ya, yb, y, W, kernel) / L_x / S
                ws = (_phi(ya - y, W, kernel) + _phi(yb - y, W, kernel)) / (2 * L_x) / S
                upx, upy = vt(p, k)
                uqx, uqy = vt(q, k)
                fs = c.fx * (upx + uqx) + c.fy * (upy + uqy)
                fd = c.fx * (upx - uqx) + c.fy * (upy - uqy)
                acc2["qcx"][k] += 0.5 * wf * fs * c.lx
                acc2["qcy"][k] += 0.5 * wf * fs * c.ly
                acc2["gk"][k] -= ws * fd
                if has_energy and method == "artoni":
                    for n in energy:
                        acc3[n][k] += ws * getattr(c, n)
    out = {"y": ys}
    rho = acc["m0"]
    out["rho"] = rho
    out["nu"] = acc["area"]
    nan = float("nan")
    out["vx"] = [acc["px"][k] / rho[k] if rho[k] > 0 else nan for k in range(ny)]
    out["vy"] = [acc["py"][k] / rho[k] if rho[k] > 0 else nan for k in range(ny)]
    g = _d(out["vx"], dy)
    out["dvx_dy"] = g
    out["Xy"] = [acc["m1"][k] / rho[k] if rho[k] > 0 else nan for k in range(ny)]
    out["Dy"] = [math.sqrt(acc["m2"][k] / rho[k]) if rho[k] > 0 else nan for k in range(ny)]
    comps = ["xx", "xy", "yx", "yy"]
    for j, cmp in enumerate(comps):
        out[f"Tc_{cmp}"] = acc[f"Tc{j}"]
        out[f"Tcs_{cmp}"] = acc[f"Tc{j + 4}"]
    out["Tk_xx"] = [-v for v in acc2["Kxx"]]
    out["Tk_xy"] = [-v for v in acc2["Kxy"]]
    out["Tk_yy"] = [-v for v in acc2["Kyy"]]
    out["Tg_xx"] = [-acc["m2"][k] * g[k] ** 2 for k in range(ny)]
    out["T_xx"] = [out["Tc_xx"][k] + out["Tk_xx"][k] for k in range(ny)]
    out["T_xy"] = [out["Tc_xy"][k] + out["Tk_xy"][k] for k in range(ny)]
    out["T_yx"] = [out["Tc_yx"][k] + out["Tk_xy"][k] for k in range(ny)]
    out["T_yy"] = [out["Tc_yy"][k] + out["Tk_yy"][k] for k in range(ny)]
    out["Tc_asym"] = [out["Tc_xy"][k] - out["Tc_yx"][k] for k in range(ny)]
    for cmp in comps:
        out[f"dTcs_{cmp}"] = [out[f"Tc_{cmp}"][k] - out[f"Tcs_{cmp}"][k] for k in range(ny)]
    out["E_mean"] = [
        0.5 * (acc["px"][k] ** 2 + acc["py"][k] ** 2) / rho[k] if rho[k] > 0 else nan
        for k in range(ny)
    ]
    out["E_gamma"] = [0.5 * acc["m2"][k] * g[k] ** 2 for k in range(ny)]
    out["eps"] = [0.5 * (acc2["Kxx"][k] + acc2["Kyy"][k]) for k in range(ny)]
    out["qk_x"], out["qk_y"] = acc2["qkx"], acc2["qky"]
    out["qc_x"], out["qc_y"] = acc2["qcx"], acc2["qcy"]
    out["gamma_k"] = acc2["gk"]
    out["gamma_gamma"] = [out["Tcs_yx"][k] * g[k] for k in range(ny)]
    out["power_c"] = [out["Tc_yx"][k] * g[k] for k in range(ny)]
    out["power_k"] = [out["Tk_xy"][k] * g[k] for k in range(ny)]
    dq = _d([acc2["qky"][k] + acc2["qcy"][k] for k in range(ny)], dy)
    out["balance_k"] = [out["power_k"][k] + dq[k] - acc2["gk"][k] for k in range(ny)]
    if has_energy:  # the dissipation density and the elastic energy, weighted with w^S
        e = acc3 if method == "artoni" else reference(run_dir, W, "artoni", kernel, dy)["_e"]
        out["_e"] = e
        out["D_n"], out["D_t"], out["D_slip"] = e["power_n"], e["power_t"], e["power_slip"]
        out["D"] = [e["power_n"][k] + e["power_t"][k] + e["power_slip"][k] for k in range(ny)]
        out["E_el"] = [e["energy_n"][k] + e["energy_t"][k] for k in range(ny)]
        out["E_el_t"] = e["energy_t"]
        conv = [acc2["gk"][k] + (out["gamma_gamma"][k] if method == "artoni" else 0.0)
                for k in range(ny)]  # fmt: skip
        out["gamma_minus_D"] = [conv[k] - out["D"][k] for k in range(ny)]
    return out
