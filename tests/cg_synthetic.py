"""Builders of synthetic run directories (run.json + Parquet per :mod:`granflow.schema`).

Used by the coarse-graining tests and by ``benchmarks/cg_cost.py``. Nothing here is physical
beyond what the tests need: disk centres are uniform random (disks may overlap), velocities an
affine shear plus Gaussian noise of known variances, contacts random touching pairs with random
repulsive forces.
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd

from granflow import schema


def write_run(path, particles: pd.DataFrame, contacts: pd.DataFrame, params: dict) -> Path:
    """Write a run directory with the schema's dtypes; returns its path."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    (path / schema.RUN_JSON).write_text(json.dumps(params, indent=2))
    P = particles.astype({c: d for c, d in schema.PARTICLE_COLUMNS.items() if c in particles})
    P.to_parquet(path / schema.PARTICLES, index=False)
    cols = {c: d for c, d in schema.CONTACT_COLUMNS.items() if c in contacts}
    contacts.astype(cols).to_parquet(path / schema.CONTACTS, index=False)
    return path


def close_pairs(x, y, L_x, cutoff, rng, n_max=None):
    """Index pairs (i, j) with minimum-image distance below ``cutoff``; random subset of n_max."""
    order = np.argsort(y)
    ys = y[order]
    pi, pj = [], []
    for off in range(1, len(y)):
        a = order[:-off]
        b = order[off:]
        dyv = ys[off:] - ys[:-off]
        if dyv.min() >= cutoff:
            break
        dxv = x[b] - x[a]
        dxv -= L_x * np.round(dxv / L_x)
        ok = dxv * dxv + dyv * dyv < cutoff * cutoff
        pi.append(a[ok])
        pj.append(b[ok])
    i = np.concatenate(pi) if pi else np.zeros(0, int)
    j = np.concatenate(pj) if pj else np.zeros(0, int)
    if n_max is not None and len(i) > n_max:
        keep = rng.choice(len(i), n_max, replace=False)
        i, j = i[keep], j[keep]
    swap = rng.random(len(i)) < 0.5  # both orientations of (p, q)
    i, j = np.where(swap, j, i), np.where(swap, i, j)
    return i, j


def shear_run(
    path,
    n=400,
    L_x=20.0,
    H=20.0,
    gamma_dot=1.0,
    y_ref=10.0,
    sigma=(0.3, 0.2),
    n_snapshots=8,
    seed=0,
    contacts_per_snapshot=200,
    walls=True,
    V_top=None,
    cutoff=1.0,
):
    """Uniform random packing in [0, L_x) x [0.5, H - 0.5], affine shear + Gaussian noise.

    ``v_x = gamma_dot (y - y_ref) + N(0, sigma[0]^2)``, ``v_y = N(0, sigma[1]^2)``; radii uniform
    in [0.4, 0.6], masses ``(2 r)^2`` (d = m = 1). Walls: rows of disks (spacing 1.2, r = 0.5) at
    ``y = 0`` (kind 1, at rest) and ``y = H`` (kind 2, ``vx = V_top``, default ``gamma_dot (H -
    y_ref)``). Contacts: random touching pairs (closer than ``cutoff`` and than r_p + r_q, walls
    included) with random repulsive forces.
    """
    rng = np.random.default_rng(seed)
    V_top = gamma_dot * (H - y_ref) if V_top is None else V_top
    nw = int(L_x // 1.2) if walls else 0
    xw = np.arange(nw) * (L_x / max(nw, 1))
    rad = rng.uniform(0.4, 0.6, n)
    P, C = [], []
    for s in range(n_snapshots):
        x = rng.uniform(0, L_x, n)
        y = rng.uniform(0.5, H - 0.5, n)
        vx = gamma_dot * (y - y_ref) + rng.normal(0, sigma[0], n)
        vy = rng.normal(0, sigma[1], n)
        kind = np.zeros(n, int)
        r = rad.copy()
        if walls:
            x = np.concatenate([x, xw, xw])
            y = np.concatenate([y, np.zeros(nw), np.full(nw, H)])
            vx = np.concatenate([vx, np.zeros(nw), np.full(nw, V_top)])
            vy = np.concatenate([vy, np.zeros(2 * nw)])
            kind = np.concatenate([kind, np.ones(nw, int), np.full(nw, 2)])
            r = np.concatenate([r, np.full(2 * nw, 0.5)])
        m = (2 * r) ** 2
        ids = np.arange(len(x))
        P.append(
            pd.DataFrame(
                {"snapshot": s, "t": 0.5 * s, "id": ids, "kind": kind, "x": x, "y": y,
                 "vx": vx, "vy": vy, "omega": rng.normal(0, 1, len(x)), "radius": r, "mass": m}
            )
        )  # fmt: skip
        i, j = close_pairs(x, y, L_x, cutoff, rng)
        lx = x[j] - x[i]
        lx -= L_x * np.round(lx / L_x)
        ly = y[j] - y[i]
        # contacts are touching pairs (read_run refuses |l| > r_p + r_q), not both wall disks
        keep = (np.hypot(lx, ly) < r[i] + r[j]) & ((kind[i] == 0) | (kind[j] == 0))
        sel = np.flatnonzero(keep)
        if len(sel) > contacts_per_snapshot:
            sel = np.sort(rng.choice(sel, contacts_per_snapshot, replace=False))
        i, j, lx, ly = i[sel], j[sel], lx[sel], ly[sel]
        fn = rng.exponential(1.0, len(i))
        ft = rng.uniform(-0.5, 0.5, len(i)) * fn
        dist = np.hypot(lx, ly)
        nx, ny = lx / dist, ly / dist
        # force on p by q: repulsive normal (-n) plus tangential part
        fx = -fn * nx - ft * ny
        fy = -fn * ny + ft * nx
        C.append(
            pd.DataFrame(
                {"snapshot": s, "p": ids[i], "q": ids[j], "fx": fx, "fy": fy, "lx": lx,
                 "ly": ly, "fn": fn, "ft": ft, "overlap": np.zeros(len(i))}
            )
        )  # fmt: skip
    params = {"L_x": L_x, "N": n, "seed": seed, "V_top": V_top, "H": H,
              "gamma_dot": gamma_dot, "note": "synthetic", "snapshot_times": [0.0]}  # fmt: skip
    return write_run(path, pd.concat(P, ignore_index=True), pd.concat(C, ignore_index=True),
                     params)  # fmt: skip
