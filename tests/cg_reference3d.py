"""Naive pure-Python reference of the 3D averaging of :func:`granflow.cg.average` (values only).

Written from the 3D formulas of docs/cg.md, sharing no code with granflow.cg (nor with
tests/cg_reference.py): a loop over snapshots x grid points x spheres (and contacts), vectors
as Python lists, the kernels re-implemented with ``math``; weights per unit volume,
w_p = phi_W(y_p - y) / (L_x L_z). Only for small cases.
"""

import json
import math
from pathlib import Path

import pandas as pd

AX = "xyz"


def kernel(u, W, name):
    h = W / 2
    if abs(u) > h:
        return 0.0
    if name == "heaviside":
        return 1.0 / W if abs(u) < h else 0.5 / W
    if name == "lucy":
        s = abs(u) / h
        return 5 / (4 * h) * (1 - 6 * s**2 + 8 * s**3 - 3 * s**4)
    sigma = W / 6
    norm = math.erf(3 / math.sqrt(2)) * sigma * math.sqrt(2 * math.pi)
    return math.exp(-0.5 * (u / sigma) ** 2) / norm


def kernel_integral(u, W, name):
    """Integral of the kernel from -W/2 to u (clipped to the support)."""
    h = W / 2
    u = max(-h, min(h, u))
    if name == "heaviside":
        return (u + h) / W
    if name == "lucy":
        a = abs(u) / h
        part = 5 / 4 * (a - 2 * a**3 + 2 * a**4 - 0.6 * a**5)
        return 0.5 + math.copysign(part, u)
    sigma = W / 6
    Z = math.erf(3 / math.sqrt(2))
    return 0.5 + 0.5 * math.erf(u / (sigma * math.sqrt(2))) / Z


def branch_mean(y1, y2, y, W, name):
    """Mean of the kernel along the branch's y-range (w^F without the volume)."""
    if abs(y2 - y1) < 1e-9 * W:
        return kernel(0.5 * (y1 + y2) - y, W, name)
    return (kernel_integral(y2 - y, W, name) - kernel_integral(y1 - y, W, name)) / (y2 - y1)


def lin(ys, prof, yp):
    if yp <= ys[0]:
        return prof[0]
    if yp >= ys[-1]:
        return prof[-1]
    step = ys[1] - ys[0]
    k = min(int(math.floor((yp - ys[0]) / step)), len(ys) - 2)
    t = (yp - ys[k]) / step
    return (1 - t) * prof[k] + t * prof[k + 1]


def central(f, step):
    n = len(f)
    return [(f[1] - f[0]) / step if k == 0 else (f[-1] - f[-2]) / step if k == n - 1
            else (f[k + 1] - f[k - 1]) / (2 * step) for k in range(n)]  # fmt: skip


def reference3d(run_dir, W, method, kernel_name="heaviside", dy=0.1):
    """Dict field -> list over the grid for one window and method of a 3D run directory."""
    run_dir = Path(run_dir)
    meta = json.loads((run_dir / "run.json").read_text())
    vol = meta["L_x"] * meta["L_z"]
    P = pd.read_parquet(run_dir / "particles.parquet")
    C = pd.read_parquet(run_dir / "contacts.parquet")
    lo, hi = math.floor(P.y.min() / dy), math.ceil(P.y.max() / dy)
    ys = [(lo + k) * dy for k in range(hi - lo + 1)]
    n = len(ys)
    snaps = sorted(P.snapshot.unique())
    S = len(snaps)
    by_snap = {}
    for s in snaps:
        rows = P[P.snapshot == s]
        sph = {}
        for r in rows.itertuples():
            sph[int(r.id)] = {"y": r.y, "v": [r.vx, r.vy, r.vz], "m": r.mass, "r": r.radius,
                              "kind": r.kind}  # fmt: skip
        cs = []
        for c in C[C.snapshot == s].itertuples():
            if sph[c.p]["kind"] != 0 and sph[c.q]["kind"] != 0:
                continue
            cs.append((sph[c.p], sph[c.q], [c.lx, c.ly, c.lz], [c.fx, c.fy, c.fz]))
        by_snap[s] = (sph, cs)
    zero = lambda: [0.0] * n  # noqa: E731

    def contact_weights(yp, ly, y):
        """w^F and w^S of a branch from yp to yp + ly at y, per unit volume and snapshot."""
        wf = branch_mean(yp, yp + ly, y, W, kernel_name) / vol / S
        ws = 0.5 * (kernel(yp - y, W, kernel_name) + kernel(yp + ly - y, W, kernel_name))
        return wf, ws / vol / S

    def grid_visits():
        """(k, y, [(flowing sphere, its weight w_p per snapshot)], contacts) per snapshot."""
        for s in snaps:
            sph, cs = by_snap[s]
            for k, y in enumerate(ys):
                flow = [(p, kernel(p["y"] - y, W, kernel_name) / vol / S)
                        for p in sph.values() if p["kind"] == 0]  # fmt: skip
                yield k, y, flow, cs

    rho, nu, m1, m2 = zero(), zero(), zero(), zero()
    mom = {a: zero() for a in AX}
    TF = {(i, j): zero() for i in AX for j in AX}
    TS = {(i, j): zero() for i in AX for j in AX}
    for k, y, flow, cs in grid_visits():
        for p, w in flow:
            rho[k] += w * p["m"]
            nu[k] += w * 4.0 / 3.0 * math.pi * p["r"] ** 3
            m1[k] += w * p["m"] * (p["y"] - y)
            m2[k] += w * p["m"] * (p["y"] - y) ** 2
            for a, va in zip(AX, p["v"], strict=True):
                mom[a][k] += w * p["m"] * va
        for p, _, l, f in cs:
            wf, ws = contact_weights(p["y"], l[1], y)
            for a, li in zip(AX, l, strict=True):
                for b, fj in zip(AX, f, strict=True):
                    TF[a, b][k] += wf * li * fj
                    TS[a, b][k] += ws * li * fj
    nan = float("nan")
    vbar = {a: [mom[a][k] / rho[k] if rho[k] > 0 else None for k in range(n)] for a in AX}
    filled = {}
    for a in AX:
        good = [k for k in range(n) if vbar[a][k] is not None]
        filled[a] = [vbar[a][min(good, key=lambda j, k=k: (abs(j - k), j))] for k in range(n)]

    def fluct(p, k):
        if method == "babic":
            return [p["v"][i] - filled[a][k] for i, a in enumerate(AX)]
        return [p["v"][i] - lin(ys, filled[a], p["y"]) for i, a in enumerate(AX)]

    K = {(i, j): zero() for i in AX for j in AX}
    qk = {a: zero() for a in AX}
    qc = {a: zero() for a in AX}
    gk = zero()
    for k, y, flow, cs in grid_visits():
        for p, w in flow:
            wm = w * p["m"]
            u = fluct(p, k)
            e2 = sum(c * c for c in u)
            for i, a in enumerate(AX):
                qk[a][k] -= 0.5 * wm * e2 * u[i]
                for j, b in enumerate(AX):
                    K[a, b][k] += wm * u[i] * u[j]
        for p, q, l, f in cs:
            wf, ws = contact_weights(p["y"], l[1], y)
            up, uq = fluct(p, k), fluct(q, k)
            fsum = sum(f[i] * (up[i] + uq[i]) for i in range(3))
            fdif = sum(f[i] * (up[i] - uq[i]) for i in range(3))
            for i, a in enumerate(AX):
                qc[a][k] += 0.5 * wf * fsum * l[i]
            gk[k] -= ws * fdif
    out = {"y": ys, "rho": rho, "nu": nu}
    for a in AX:
        out[f"v{a}"] = [mom[a][k] / rho[k] if rho[k] > 0 else nan for k in range(n)]
    gx = out["dvx_dy"] = central(out["vx"], dy)
    gz = out["dvz_dy"] = central(out["vz"], dy)
    out["Xy"] = [m1[k] / rho[k] if rho[k] > 0 else nan for k in range(n)]
    out["Dy"] = [math.sqrt(m2[k] / rho[k]) if rho[k] > 0 else nan for k in range(n)]
    for a in AX:
        for b in AX:
            out[f"Tc_{a}{b}"] = TF[a, b]
            out[f"Tcs_{a}{b}"] = TS[a, b]
            out[f"Tk_{a}{b}"] = [-v for v in K[a, b]]
            out[f"T_{a}{b}"] = [TF[a, b][k] - K[a, b][k] for k in range(n)]
            out[f"dTcs_{a}{b}"] = [TF[a, b][k] - TS[a, b][k] for k in range(n)]
    g = {"x": gx, "z": gz}
    for a, b in (("x", "x"), ("x", "z"), ("z", "z")):
        out[f"Tg_{a}{b}"] = [-m2[k] * g[a][k] * g[b][k] for k in range(n)]
    out["Tc_asym"] = [TF["x", "y"][k] - TF["y", "x"][k] for k in range(n)]
    out["Tc_asym_xz"] = [TF["x", "z"][k] - TF["z", "x"][k] for k in range(n)]
    out["Tc_asym_yz"] = [TF["y", "z"][k] - TF["z", "y"][k] for k in range(n)]
    out["E_mean"] = [0.5 * sum(mom[a][k] ** 2 for a in AX) / rho[k] if rho[k] > 0 else nan
                     for k in range(n)]  # fmt: skip
    out["E_gamma"] = [0.5 * m2[k] * (gx[k] ** 2 + gz[k] ** 2) for k in range(n)]
    out["eps"] = [0.5 * sum(K[a, a][k] for a in AX) for k in range(n)]
    for a in AX:
        out[f"qk_{a}"], out[f"qc_{a}"] = qk[a], qc[a]
    out["gamma_k"] = gk
    out["gamma_gamma"] = [TS["y", "x"][k] * gx[k] + TS["y", "z"][k] * gz[k] for k in range(n)]
    out["power_c"] = [TF["y", "x"][k] * gx[k] + TF["y", "z"][k] * gz[k] for k in range(n)]
    out["power_k"] = [-K["x", "y"][k] * gx[k] - K["y", "z"][k] * gz[k] for k in range(n)]
    dq = central([qk["y"][k] + qc["y"][k] for k in range(n)], dy)
    out["balance_k"] = [out["power_k"][k] + dq[k] - gk[k] for k in range(n)]
    return out
