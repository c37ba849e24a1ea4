"""The bulk's x-momentum balance over a finite production, from the particles themselves.

For the bulk region a < y < b (:class:`granflow.study.regions.Regions`, ``bulk``) let
phi(y) = clip((y - a) / (b - a), 0, 1) be the fraction of [a, b] below y and

    Q_top = sum_i m_i v_x,i phi(y_i)          (the x momentum "above" the bulk, weighted)
    K     = -sum_{a < y_i < b} m_i v_x,i v_y,i / ((b - a) L_x)

(K: the momentum the disks carry across the planes of the bulk, with their full velocities;
the coarse-grained T^k holds only its fluctuating part, the rest is the advection
rho v_x v_y of Babic's balance). The DEM conserves momentum pair by pair, so with T^c_yx the
bulk's contact stress (its branch-line average over [a, b]) and tau_top the top wall's shear
stress, exactly

    <T^c_yx>_bulk + <K> = tau_top - (Q_top(T) - Q_top(0)) / (L_x T)

over any time interval T: the paper's Eq. (26) [mom1D2] with its time-derivative and
advection terms kept. In a steady state the last two average out and T_yx = tau_top; over a
finite production they need not: at V_top = 100 a slow vertical sloshing of mass (the centre
of mass wanders by +-0.25 d over hundreds of time units) can make the storage and advection
terms large over 256 time units while they cancel to a few per cent (measured:
docs/workflow.md, "Relaxed starting states").
:func:`bulk_momentum` gives the per-snapshot terms; the checks ``momentum_bulk`` (the balance,
a consistency test of the averaging and the wall records: it holds by construction up to
sampling) and the storage term's spread added to the errors of ``Tyx_wall`` are in
:mod:`granflow.study.dissipation`.
"""

from pathlib import Path

import numpy as np
import pandas as pd

from granflow.rundir import read_columns
from granflow.schema import KIND_FLOWING, PARTICLES
from granflow.study.profiles import top_wall_height
from granflow.study.regions import Regions


def bulk_momentum(particles: pd.DataFrame, y_top: float, L_x: float,
                  regions: Regions) -> pd.DataFrame:  # fmt: skip
    """Per snapshot: ``t``, ``Q_top``, ``Q_bottom`` (the same with 1 - phi: the momentum
    below the bulk) and ``K`` (module doc) from a particles table (columns snapshot, t, kind,
    y, vx, vy, mass)."""
    a, b = regions.bulk_margin, y_top - regions.bulk_margin
    if b <= a:
        raise ValueError(f"no bulk between y = {a:g} and {b:g} (y_top = {y_top:g})")
    flow = particles[particles["kind"].to_numpy() == KIND_FLOWING]
    y = flow["y"].to_numpy(float)
    px = flow["mass"].to_numpy(float) * flow["vx"].to_numpy(float)
    phi = np.clip((y - a) / (b - a), 0.0, 1.0)
    inside = (y > a) & (y < b)
    k = np.where(inside, -px * flow["vy"].to_numpy(float), 0.0) / ((b - a) * L_x)
    snap = flow["snapshot"].to_numpy()
    frame = pd.DataFrame({"snapshot": snap, "t": flow["t"].to_numpy(float), "Q_top": px * phi,
                          "Q_bottom": px * (1.0 - phi), "K": k})  # fmt: skip
    return (
        frame.groupby("snapshot", sort=True)
        .agg(t=("t", "first"), Q_top=("Q_top", "sum"), Q_bottom=("Q_bottom", "sum"), K=("K", "sum"))
        .reset_index()
    )


def run_bulk_momentum(run_dir, L_x: float, regions: Regions) -> pd.DataFrame:
    """:func:`bulk_momentum` of a run directory's snapshots, the bulk placed by the run's
    mean top-wall height (:func:`granflow.study.profiles.top_wall_height`)."""
    cols = ["snapshot", "t", "kind", "y", "vx", "vy", "mass"]
    parts = read_columns(run_dir, PARTICLES, cols)
    y_top = top_wall_height(parts["y"].to_numpy(), parts["kind"].to_numpy(),
                            Path(run_dir) / PARTICLES)  # fmt: skip
    return bulk_momentum(parts, y_top, L_x, regions)
