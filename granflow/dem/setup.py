"""Initial state from a config: a randomly diluted hexagonal lattice between two bumpy walls.

* Lattice: ``ncol = floor(L_x / init_spacing)`` columns (spacing ``a = L_x / ncol``), rows at
  ``y = init_spacing + k a sqrt(3)/2``, odd rows shifted by ``a/2``; enough rows that a fraction
  ``init_fill`` of the sites holds the N disks (or every row below ``H_init``); N sites chosen at
  random. Each disk is displaced uniformly by up to ``init_jitter`` times half the free gap
  ``a - d_max`` in x and y (no initial overlap).
* Velocities: Gaussian with standard deviation ``init_velocity`` per component, plus the linear
  profile ``V_top y / H``; angular velocities zero.
* Walls: ``n_w = round(L_x / 1.2)`` disks each (spacing ``L_x / n_w``, 1.2 for L_x = 60), with
  the flowing disks' size distribution; the bottom row at ``y = 0`` is fixed, the top row at
  ``y = H`` (one lattice spacing above the top row, or ``H_init``) moves at ``V_top``.
* Diameters uniform in ``[1 - p, 1 + p]``, masses ``d^2`` (m = 1 for d = 1), all from ``seed``.
"""

from __future__ import annotations

import math

import numpy as np

from granflow.config import lattice_rows
from granflow.schema import KIND_BOTTOM_WALL, KIND_FLOWING, KIND_TOP_WALL

WALL_SPACING = 1.2


def initial_state(cfg: dict) -> dict:
    """Arrays of the initial state (ids = index; flowing, bottom wall, top wall)."""
    rng = np.random.default_rng(cfg["seed"])
    L = cfg["L_x"]
    p = cfg["polydispersity"]
    N = cfg["N"]
    ncol, ax, nrows = lattice_rows(cfg)
    ay = ax * math.sqrt(3.0) / 2.0
    y0 = cfg["init_spacing"]
    if cfg["H_init"] is not None:
        nrows = int(math.floor((cfg["H_init"] - 2.0 * cfg["init_spacing"]) / ay)) + 1
    nsites = ncol * nrows
    sites = np.sort(rng.choice(nsites, size=N, replace=False))
    row, col = np.divmod(sites, ncol)
    d = rng.uniform(1.0 - p, 1.0 + p, N)
    gap = max(ax - (1.0 + p), 0.0)
    amp = 0.5 * cfg["init_jitter"] * gap
    x = (col + 0.5 * (row % 2) + 0.25) * ax + rng.uniform(-amp, amp, N)
    y = y0 + row * ay + rng.uniform(-amp, amp, N)
    H = cfg["H_init"] if cfg["H_init"] is not None else y0 + (nrows - 1) * ay + cfg["init_spacing"]
    nw = max(1, int(round(L / WALL_SPACING)))
    sw = L / nw
    d_bot = rng.uniform(1.0 - p, 1.0 + p, nw)
    d_top = rng.uniform(1.0 - p, 1.0 + p, nw)
    vx = rng.normal(0.0, cfg["init_velocity"], N) + cfg["V_top"] * y / H
    vy = rng.normal(0.0, cfg["init_velocity"], N)
    xw = (np.arange(nw) + 0.5) * sw
    diam = np.concatenate([d, d_bot, d_top])
    kind = np.concatenate(
        [
            np.full(N, KIND_FLOWING, np.int8),
            np.full(nw, KIND_BOTTOM_WALL, np.int8),
            np.full(nw, KIND_TOP_WALL, np.int8),
        ]
    )
    return {
        "x": np.mod(np.concatenate([x, xw, xw]), L),
        "y": np.concatenate([y, np.zeros(nw), np.full(nw, H)]),
        "vx": np.concatenate([vx, np.zeros(nw), np.full(nw, cfg["V_top"])]),
        "vy": np.concatenate([vy, np.zeros(2 * nw)]),
        "omega": np.zeros(N + 2 * nw),
        "radius": 0.5 * diam,
        "mass": diam**2,
        "kind": kind,
        "n_flow": N,
        "n_bottom": nw,
        "n_top": nw,
        "H": float(H),
    }
