"""Synthetic per-run profile and layering tables with known answers, for the study's tests.

A simple shear with a uniform bulk: ``vx = V_top y / y_top``, constant ``nu``, ``T_yy = -P0``,
``T_xy = mu P0``; Babic's ``eps`` and ``Tk_xx`` exceed the artoni ones by ``babic_excess W^2``
(relative), the artoni ones do not depend on W; ``power_c = gamma_gamma (1 + c_mismatch)``,
``power_k = gamma_k (1 + k_mismatch)``, ``balance_k = 0``, ``Dy = W / sqrt(12)``,
``T^c* = 1.001 T^c``. Each field's ``_se`` is ``se_rel`` times its magnitude.

:func:`synthetic_series` gives the per-snapshot region series of the same kind of flow (known
region means plus AR(1) noise of known correlation) and :func:`synthetic_walls` the matching
wall summary, for the checks table.
"""

import numpy as np
import pandas as pd

from granflow.cg.fields import ENERGY_FIELDS
from granflow.study.regions import FIELDS


def synthetic_profiles(
    v_top: float = 10.0,
    seed: int = 1,
    y_top: float = 40.0,
    windows=(1.0, 2.0, 5.0),
    methods=("babic", "artoni"),
    dy: float = 0.1,
    mu: float = 0.3,
    nu: float = 0.8,
    babic_excess: float = 0.01,
    c_mismatch: float = 0.01,
    k_mismatch: float = 0.02,
    se_rel: float = 0.01,
    noise: float = 0.0,
) -> pd.DataFrame:
    """One run's profile table as ``granflow average`` writes it, plus ``y_top``."""
    rng = np.random.default_rng(seed)
    y = np.round(np.arange(0.0, y_top + dy / 2, dy), 6)
    gd = v_top / y_top
    eps = 0.05 * v_top**2 * (1 + noise * rng.standard_normal(len(y)))  # shared: same snapshots
    rows = []
    for w in windows:
        for method in methods:
            n = len(y)
            excess = 1.0 + (babic_excess * w**2 if method == "babic" else 0.0)
            f = {name: np.zeros(n) for name in FIELDS}
            f["rho"] = np.full(n, nu * 4 / np.pi)
            f["nu"] = np.full(n, nu)
            f["vx"] = gd * y
            f["dvx_dy"] = np.full(n, gd)
            f["Dy"] = np.full(n, w / np.sqrt(12.0))
            f["eps"] = eps * excess
            f["Tk_xx"] = 0.5 * eps * excess
            f["Tk_yy"] = 0.5 * eps
            f["Tc_yy"] = -1.0 - f["Tk_yy"] + 0.0
            f["Tc_xx"] = -1.0 - f["Tk_xx"]
            f["Tc_xy"] = f["Tc_yx"] = np.full(n, mu)
            for c in ("xx", "xy", "yx", "yy"):
                f[f"Tcs_{c}"] = f[f"Tc_{c}"] * 1.001
            f["T_xx"], f["T_xy"], f["T_yy"] = f["Tc_xx"] + f["Tk_xx"], f["Tc_xy"], -np.ones(n)
            f["T_yx"] = f["Tc_yx"].copy()
            for c in ("xx", "xy", "yx", "yy"):
                f[f"dTcs_{c}"] = f[f"Tc_{c}"] - f[f"Tcs_{c}"]
            f["gamma_gamma"] = np.full(n, mu * gd)
            f["power_c"] = f["gamma_gamma"] * (1 + c_mismatch)
            f["gamma_k"] = np.full(n, 0.1 * mu * gd)
            f["power_k"] = f["gamma_k"] * (1 + k_mismatch)
            f["balance_k"] = np.zeros(n)
            f["E_mean"] = 0.5 * f["rho"] * f["vx"] ** 2
            conversion = f["gamma_k"] + f["gamma_gamma"]
            f["D"] = 0.9 * conversion
            f["D_n"], f["D_slip"] = 0.3 * f["D"], 0.7 * f["D"]
            f["gamma_minus_D"] = conversion - f["D"]
            f["E_el"] = f["E_el_t"] = np.full(n, 0.01)
            df = pd.DataFrame({"y": y, "window": w, "kernel": "heaviside", "method": method})
            for name in FIELDS:
                df[name] = f[name]
                df[f"{name}_se"] = se_rel * np.abs(f[name]) + 1e-12
            rows.append(df)
    out = pd.concat(rows, ignore_index=True)
    return out.assign(n_snapshots=256, V_top=v_top, seed=seed, P0=1.0, L_x=60.0, y_top=y_top)


def synthetic_layering(v_top=10.0, seed=1, y_top=40.0, dy=0.1, nu=0.8, amp=0.2, decay=3.0, se=0.01):
    """One run's layering table: oscillating line/slice estimates, smooth window estimate."""
    y = np.round(np.arange(0.0, y_top + dy / 2, dy), 6)
    env = np.exp(-y / decay) + np.exp(-(y_top - y) / decay)
    nu_line = nu + amp * env * np.cos(2 * np.pi * y)
    nu_slice = nu + 0.5 * amp * env * np.cos(2 * np.pi * y)
    df = pd.DataFrame({"y": y, "nu_line": nu_line, "nu_slice": nu_slice})
    df["nu_window"] = nu
    for name in ("nu_line", "nu_slice", "nu_window"):
        df[f"{name}_se"] = se
    return df.assign(V_top=v_top, seed=seed, y_top=y_top)


def _ar1(rng, n: int, phi: float) -> np.ndarray:
    """Unit-variance AR(1) series of length n with lag-1 correlation phi."""
    e = rng.standard_normal(n)
    x = np.empty(n)
    x[0] = e[0]
    c = np.sqrt(1.0 - phi * phi)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + c * e[i]
    return x


def synthetic_series(
    v_top: float = 10.0,
    seed: int = 1,
    y_top: float = 40.0,
    windows=(1.0, 2.0, 5.0),
    methods=("babic", "artoni"),
    n_snapshots: int = 256,
    noise: float = 0.01,
    phi: float = 0.0,
    mu: float = 0.3,
    pressure: float = 1.0,
    k_mismatch: float = 0.02,
    asym: float = 0.0,
    budget: float = 0.0,
    L_x: float = 60.0,
    dy: float = 0.1,
    elastic: float = 0.04,
) -> pd.DataFrame:
    """Region series of a uniform simple shear (the columns of :func:`granflow.study.pipeline.
    build_series`): in every region ``T_yx = mu P``, ``T_yy = -P``, ``gamma_gamma = power_c =
    mu P gdot``, ``gamma_k = 0.1 mu P gdot``, ``power_k = gamma_k (1 + k_mismatch)``; in the
    near-wall zones ``T_xy = T_yx + asym`` (``Tc_asym = asym``), in the bulk ``T_xy = T_yx``;
    Babic's ``gamma_k`` is the paper's plus ``gamma_gamma``. The grid integral of
    ``gamma_k + gamma_gamma`` and the contact power are ``(1 + budget)`` times the wall power
    ``mu P V_top`` (per length); the stress power integral equals it. The DEM's dissipation
    ``D`` is ``1 - elastic`` of the conversion rate (``gamma_k + gamma_gamma``, Babic's
    ``gamma_k``) in every region, a quarter in collisions and the rest in sliding
    (``D_n``, ``D_slip``), and ``dissipated`` is ``1 - elastic`` of the contact power. Every
    column carries
    ``1 + noise x_s`` with x an independent unit AR(1) series of lag-1 correlation ``phi``."""
    rng = np.random.default_rng(seed)
    erng = np.random.default_rng(seed + 7919)
    gd = v_top / y_top
    tau = mu * pressure
    n_all = int(round(y_top / dy)) + 1
    length = n_all * dy
    frames = []
    for w in windows:
        for method in methods:
            for region in ("bulk", "bottom", "top", "interior", "all"):
                f = {name: 0.0 for name in FIELDS}
                f.update(rho=0.8 * 4 / np.pi, nu=0.8, dvx_dy=gd, Dy=w / np.sqrt(12.0),
                         T_yx=tau, Tc_yx=tau, T_yy=-pressure, Tc_yy=-pressure,
                         gamma_gamma=tau * gd, power_c=tau * gd)  # fmt: skip
                f["gamma_k"] = 0.1 * tau * gd
                f["power_k"] = f["gamma_k"] * (1 + k_mismatch)
                f["Tk_xy"] = f["power_k"] / gd
                f["Tc_asym"] = asym if region in ("bottom", "top") else 0.0
                f["T_xy"] = tau + f["Tc_asym"]
                if region == "all":
                    total = tau * v_top / length
                    f["gamma_k"] = total * (1 + budget) - f["gamma_gamma"]
                    f["power_c"] = total - f["power_k"]
                if method == "babic":
                    f["gamma_k"] = f["gamma_k"] + f["gamma_gamma"]
                conversion = f["gamma_k"] + (0.0 if method == "babic" else f["gamma_gamma"])
                f["D"] = conversion * (1.0 - elastic)
                f["D_n"], f["D_t"], f["D_slip"] = 0.25 * f["D"], 0.0, 0.75 * f["D"]
                f["gamma_minus_D"] = conversion * elastic
                f["E_el"] = f["E_el_t"] = 0.01 * pressure
                # the energy fields draw from their own stream (the others' draws unchanged)
                cols = {name: v * (1 + noise * _ar1(erng if name in ENERGY_FIELDS else rng,
                                                    n_snapshots, phi))
                        for name, v in f.items()}  # fmt: skip
                key = {"window": w, "kernel": "heaviside", "method": method, "region": region,
                       "n_points": n_all, "snapshot": np.arange(n_snapshots),
                       "t": 0.5 * np.arange(n_snapshots)}  # fmt: skip
                frames.append(pd.DataFrame({**key, **cols}))
    out = pd.concat(frames, ignore_index=True)
    wall = -tau * L_x * (1 + noise * _ar1(rng, n_snapshots, phi))
    power = tau * v_top * L_x * (1 + budget) * (1 + noise * _ar1(rng, n_snapshots, phi))
    dissipated = power * (1.0 - elastic) * (1 + noise * _ar1(erng, n_snapshots, phi))
    snap = pd.DataFrame({"snapshot": np.arange(n_snapshots), "F_top_x": wall,
                         "contact_power": power, "dissipated": dissipated})  # fmt: skip
    out = out.merge(snap, on="snapshot")
    return out.assign(V_top=v_top, seed=seed, y_top=y_top, L_x=L_x, P0=1.0, dy=dy)


def synthetic_walls(v_top=10.0, mu=0.3, pressure=1.0, se_rel=1e-3, bottom=1.0,
                    n_snapshots=256, L_x=60.0, elastic=0.04,
                    ledger_closure=2e-4) -> dict:  # fmt: skip
    """The :func:`granflow.study.dissipation.wall_summary` of :func:`synthetic_series`; the
    bottom wall's shear stress is ``bottom`` times the top wall's (1: a steady state); with
    the bulk momentum terms of a steady flow (no momentum stored or carried by the mean
    flow: the bulk's contact stress carries the wall's); its energy ledger dissipates the
    ``1 - elastic`` of the wall power that :func:`synthetic_series` has as ``dissipated``, and
    its run.json ledger closes to ``ledger_closure`` of the work in."""
    tau = mu * pressure
    out = {"tau_wall": tau, "tau_wall_bottom": bottom * tau, "P_wall": pressure,
           "wall_power": tau * v_top, "ke_rate": 0.0,
           "dissipation_rate": tau * v_top * (1.0 - elastic)}  # fmt: skip
    out.update({f"{k}_se": se_rel * abs(v) for k, v in list(out.items())})
    out["ke_rate_se"] = se_rel * out["wall_power"]
    work = tau * v_top * L_x * 500.0
    out["ledger"] = {"work_in": work, "dissipated": 0.9995 * work,
                     "closure": ledger_closure * work,
                     "diss_normal": 0.3 * work, "diss_tangential": 0.0, "diss_slip": 0.6 * work,
                     "diss_open": 0.0995 * work}  # fmt: skip
    out["L_x"] = L_x
    out["momentum"] = pd.DataFrame({"snapshot": np.arange(n_snapshots),
                                    "t": 100.0 + 0.5 * np.arange(n_snapshots),
                                    "Q_top": 1e4, "Q_bottom": 2e4, "K": 0.0})  # fmt: skip
    return out
