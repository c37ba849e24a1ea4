"""The bulk's finite-time x-momentum balance (granflow.study.momentum, the momentum_* checks)."""

import numpy as np
import pandas as pd
import pytest

from granflow.study.dissipation import _momentum_checks
from granflow.study.momentum import bulk_momentum
from granflow.study.regions import Regions


def test_bulk_momentum_terms_by_hand():
    """Three flowing disks and a wall disk, bulk between y = 15 and 35 (y_top = 50): the
    weights phi = 0 (below), 0.25 (inside), 1 (above); K only from the disk inside."""
    parts = pd.DataFrame({
        "snapshot": [0, 0, 0, 0], "t": 1.0, "kind": np.array([0, 0, 0, 2], dtype="int8"),
        "y": [10.0, 20.0, 40.0, 50.0], "vx": [1.0, 2.0, 3.0, 7.0], "vy": [0.5, -0.5, 1.0, 0.0],
        "mass": [1.0, 2.0, 1.5, 9.0],
    })  # fmt: skip
    m = bulk_momentum(parts, y_top=50.0, L_x=10.0, regions=Regions(bulk_margin=15.0))
    assert m["Q_top"].iloc[0] == pytest.approx(2.0 * 2.0 * 0.25 + 1.5 * 3.0 * 1.0)
    assert m["Q_bottom"].iloc[0] == pytest.approx(1.0 * 1.0 + 2.0 * 2.0 * 0.75)
    assert m["K"].iloc[0] == pytest.approx(-(2.0 * 2.0 * -0.5) / (20.0 * 10.0))


def _balanced(n=321, tau=0.7, L_x=60.0, seed=4):
    """Series that obey the balance exactly: Q_top performs a random walk, K and T^c_yx are
    noisy, and T^c + K + dQ_top/dt / L_x = tau at every step (trapezoid-free: piecewise)."""
    rng = np.random.default_rng(seed)
    t = 96.0 + 0.5 * np.arange(n)
    q_top = 5e4 + np.cumsum(rng.normal(0.0, 300.0, n))
    k = rng.normal(0.02, 1.0, n)
    rate = np.r_[np.diff(q_top) / np.diff(t), 0.0] / L_x
    tc = tau - k - rate + rng.normal(0.0, 0.01, n)  # small sampling noise left
    q_bottom = 8e4 - q_top  # the total momentum constant: both walls pull equally
    mom = pd.DataFrame({"snapshot": np.arange(n), "t": t, "Q_top": q_top,
                        "Q_bottom": q_bottom, "K": k})  # fmt: skip
    bulk = {"snapshot": np.arange(n, dtype=float), "Tc_yx": tc, "Tk_xy": np.full(n, 0.1)}
    wall = {"momentum": mom, "L_x": L_x, "tau_wall": tau, "tau_wall_se": 0.0,
            "tau_wall_bottom": tau, "tau_wall_bottom_se": 0.0}  # fmt: skip
    return bulk, wall


def test_an_exact_balance_closes_although_storage_and_advection_are_large():
    """Where the storage term is large (a random walk of the momentum above the bulk) the
    blockwise balance still closes to its small sampling noise, while the storage itself is
    reported as a measure."""
    bulk, wall = _balanced()
    rows = {r["check"]: r for r in _momentum_checks(bulk, wall)}
    assert set(rows) == {"momentum_bulk", "momentum_bulk_bottom", "momentum_storage",
                         "momentum_advection"}  # fmt: skip
    for name in ("momentum_bulk", "momentum_bulk_bottom"):
        assert rows[name]["kind"] == "identity"
        assert abs(rows[name]["value"]) < 3 * rows[name]["se"] + 1e-12
        assert rows[name]["se"] < 0.01
    assert rows["momentum_storage"]["se"] > 10 * rows["momentum_bulk"]["se"]


def test_a_missing_term_fails_the_balance():
    """Contact stress 10 % short of what the wall takes: the balance is 10 % off, resolved."""
    bulk, wall = _balanced()
    bulk["Tc_yx"] = bulk["Tc_yx"] - 0.1 * wall["tau_wall"]
    rows = {r["check"]: r for r in _momentum_checks(bulk, wall)}
    assert rows["momentum_bulk"]["value"] == pytest.approx(-0.1, abs=0.01)
    assert abs(rows["momentum_bulk"]["value"]) > 5 * rows["momentum_bulk"]["se"]


def test_snapshots_without_momentum_terms_are_refused():
    bulk, wall = _balanced()
    wall["momentum"] = wall["momentum"].iloc[:-5]
    with pytest.raises(ValueError, match="do not cover"):
        _momentum_checks(bulk, wall)
