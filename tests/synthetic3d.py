"""A synthetic 3D run directory (run.json + Parquet per the 3D contract of :mod:`granflow.schema`).

Spheres uniform at random in a periodic box L_x x L_z (x, z) between two square grids of wall
spheres at y = 0 (kind 1, at rest) and y = H (kind 2, moving at ``V_top`` in x); velocities an
affine shear plus Gaussian noise, angular velocities Gaussian; contacts the overlapping pairs
(minimum image in x and z, not wall with wall) with a repulsive normal force and a random
tangential force perpendicular to the branch. Nothing is physical beyond what the reading
tests need.
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd

from granflow import schema


def write_run3d(path, particles: pd.DataFrame, contacts: pd.DataFrame, params: dict,
                cast=True) -> Path:  # fmt: skip
    """Write a 3D run directory, columns as given, with the contract's dtypes (``cast``) or
    the frames' own; returns its path."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    (path / schema.RUN_JSON).write_text(json.dumps(params, indent=2))
    for df, name, dtypes in (
        (particles, schema.PARTICLES, {**schema.PARTICLE_COLUMNS_3D, **schema.PARTICLE_COLUMNS}),
        (contacts, schema.CONTACTS, {**schema.CONTACT_COLUMNS_3D, **schema.CONTACT_COLUMNS}),
    ):
        if cast:
            df = df.astype({c: t for c, t in dtypes.items() if c in df})
        df.to_parquet(path / name, index=False)
    return path


def _wall(L_x, L_z, spacing=1.0):
    nx, nz = int(L_x // spacing), int(L_z // spacing)
    gx, gz = np.meshgrid(np.arange(nx) * (L_x / nx), np.arange(nz) * (L_z / nz), indexing="ij")
    return gx.ravel(), gz.ravel()


def sphere_run(path, n=80, L_x=6.0, L_z=5.0, H=8.0, n_snapshots=3, gamma_dot=1.0, seed=1,
               V_top=None, sigma=(0.3, 0.2, 0.2), gamma_dot_z=0.0):  # fmt: skip
    """Write the synthetic 3D run (module doc) to ``path``; returns its path. ``sigma``: the
    noise's standard deviation per component; ``gamma_dot_z``: a shear rate of vz in y too (the
    top wall then moves at ``gamma_dot_z * H`` in z)."""
    rng = np.random.default_rng(seed)
    V_top = gamma_dot * H if V_top is None else V_top
    wx, wz = _wall(L_x, L_z)
    nw = len(wx)
    r = np.concatenate([rng.uniform(0.4, 0.6, n), np.full(2 * nw, 0.5)])
    kind = np.concatenate([np.zeros(n, int), np.ones(nw, int), np.full(nw, 2)])
    ids = np.arange(len(r)) + 1
    P, C = [], []
    for s in range(n_snapshots):
        x = np.concatenate([rng.uniform(0, L_x, n), wx, wx])
        z = np.concatenate([rng.uniform(0, L_z, n), wz, wz])
        y = np.concatenate([rng.uniform(0.6, H - 0.6, n), np.zeros(nw), np.full(nw, H)])
        vx = np.where(kind == 0, gamma_dot * y + rng.normal(0, sigma[0], len(r)), 0.0)
        vx[kind == 2] = V_top
        noise = np.stack([rng.normal(0, sigma[1], len(r)), rng.normal(0, sigma[2], len(r))])
        noise *= kind == 0
        if gamma_dot_z:
            noise[1] += np.where(kind == 0, gamma_dot_z * y, 0.0)
            noise[1][kind == 2] = gamma_dot_z * H
        P.append(pd.DataFrame({
            "snapshot": s, "t": 0.25 * s, "id": ids, "kind": kind, "x": x, "y": y, "z": z,
            "vx": vx, "vy": noise[0], "vz": noise[1],
            **{f"omega_{a}": rng.normal(0, 1, len(r)) for a in "xyz"},
            "radius": r, "mass": 4.0 / 3.0 * np.pi * r**3,
        }))  # fmt: skip
        i, j = np.triu_indices(len(r), 1)
        d = np.stack([x[j] - x[i], y[j] - y[i], z[j] - z[i]])
        d[0] -= L_x * np.round(d[0] / L_x)
        d[2] -= L_z * np.round(d[2] / L_z)
        dist = np.sqrt((d**2).sum(0))
        keep = (dist < r[i] + r[j]) & ((kind[i] == 0) | (kind[j] == 0))
        i, j, d, dist = i[keep], j[keep], d[:, keep], dist[keep]
        swap = rng.random(len(i)) < 0.5  # both orientations of (p, q)
        i, j = np.where(swap, j, i), np.where(swap, i, j)
        d[:, swap] *= -1
        nvec = d / dist
        fn = rng.exponential(1.0, len(i))
        t = rng.normal(0, 0.3, (3, len(i)))
        t -= (t * nvec).sum(0) * nvec  # perpendicular to the branch
        f = -fn * nvec + t
        C.append(pd.DataFrame({
            "snapshot": s, "p": ids[i], "q": ids[j], "fx": f[0], "fy": f[1], "fz": f[2],
            "lx": d[0], "ly": d[1], "lz": d[2], "fn": fn, "ft": np.sqrt((t**2).sum(0)),
            "overlap": r[i] + r[j] - dist, "ftx": t[0], "fty": t[1], "ftz": t[2],
        }))  # fmt: skip
    params = {"dimension": 3, "L_x": L_x, "L_z": L_z, "N": n, "H": H, "V_top": V_top,
              "note": "synthetic 3D"}  # fmt: skip
    return write_run3d(path, pd.concat(P, ignore_index=True), pd.concat(C, ignore_index=True),
                       params)  # fmt: skip
