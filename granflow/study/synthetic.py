"""Synthetic per-run profile and layering tables with known answers, for the study's tests.

A simple shear with a uniform bulk: ``vx = V_top y / y_top``, constant ``nu``, ``T_yy = -P0``,
``T_xy = mu P0``; Babic's ``eps`` and ``Tk_xx`` exceed the artoni ones by ``babic_excess W^2``
(relative), the artoni ones do not depend on W; ``power_c = gamma_gamma (1 + c_mismatch)``,
``power_k = gamma_k (1 + k_mismatch)``, ``balance_k = 0``, ``Dy = W / sqrt(12)``. Each field's
``_se`` is ``se_rel`` times its magnitude.
"""

import numpy as np
import pandas as pd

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
            f["gamma_gamma"] = np.full(n, mu * gd)
            f["power_c"] = f["gamma_gamma"] * (1 + c_mismatch)
            f["gamma_k"] = np.full(n, 0.1 * mu * gd)
            f["power_k"] = f["gamma_k"] * (1 + k_mismatch)
            f["balance_k"] = np.zeros(n)
            f["E_mean"] = 0.5 * f["rho"] * f["vx"] ** 2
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
