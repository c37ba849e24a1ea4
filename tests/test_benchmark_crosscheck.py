"""The reductions of benchmarks/lammps_crosscheck.py on states whose answers are known by hand."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granflow import schema

_spec = importlib.util.spec_from_file_location(
    "lammps_crosscheck", Path(__file__).parents[1] / "benchmarks" / "lammps_crosscheck.py"
)
xc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(xc)

LX = 10.0
CONTACT_DISKS = (210, 220, 221, 231)


def _run(tmp_path, gdot=0.3, S=4):
    """Walls at y = 0 and 20, flowing disks on a grid in affine shear, two contacts (their
    disks of radius 2, so that they touch; repulsive forces)."""
    P, C = [], []
    for s in range(S):
        ids, kind, x, y = [], [], [], []
        for k in range(10):
            ids += [k, 100 + k]
            kind += [1, 2]
            x += [k + 0.5, k + 0.5]
            y += [0.0, 20.0]
        for k in range(40):
            ids.append(200 + k)
            kind.append(0)
            x.append((k % 10) + 0.5)
            y.append(2.0 + 4.0 * (k // 10) + 0.1 * s)
        y = np.array(y)
        kind = np.array(kind, np.int8)
        vx = np.where(kind == 0, gdot * y, np.where(kind == 2, 6.0, 0.0))
        radius = np.where(np.isin(ids, CONTACT_DISKS), 2.0, 0.5)
        P.append(pd.DataFrame({"snapshot": s, "t": 0.5 * s, "id": ids, "kind": kind, "x": x,
                               "y": y, "vx": vx, "vy": 0.0, "omega": 0.0, "radius": radius,
                               "mass": 1.0}))  # fmt: skip
        # contact 210-220: branch from y = 6.1s.. to 10.x, crossing the bulk edge y = 8
        # (margin 8: bulk [8, 12]); contact 221-231: both disks at 10 and 14: half inside
        ys = {i: yy for i, yy in zip(ids, y, strict=True)}
        rows = []
        for p, q, f in ((210, 220, (-0.2, -1.0)), (221, 231, (0.4, -2.0))):
            rows.append({"snapshot": s, "p": p, "q": q, "fx": f[0], "fy": f[1], "lx": 0.0,
                         "ly": ys[q] - ys[p], "fn": 0.0, "ft": 0.0, "overlap": 0.0})  # fmt: skip
        C.append(pd.DataFrame(rows))
    d = tmp_path / "run"
    d.mkdir()
    pd.concat(P).astype(schema.PARTICLE_COLUMNS).to_parquet(d / schema.PARTICLES, index=False)
    pd.concat(C).astype(schema.CONTACT_COLUMNS).to_parquet(d / schema.CONTACTS, index=False)
    (d / schema.RUN_JSON).write_text(json.dumps({"L_x": LX}))
    return d


def test_bulk_series_by_hand(tmp_path):
    b = xc.bulk_series(_run(tmp_path), margin=5.5)  # bulk: 5.5 <= y < 14.5, h = 9
    area = LX * 9.0
    # rows at y = 6, 10, 14 (+ 0.1 s) inside: 26 disks of radius 0.5 and the 4 of radius 2
    np.testing.assert_allclose(b.nu, (26 * 0.25 + 4 * 4.0) * np.pi / area, rtol=1e-12)
    # both contacts lie inside: branch (0, 4), forces (-0.2, -1.0) and (0.4, -2.0); affine
    # shear without vy: no kinetic stress
    np.testing.assert_allclose(b.P, (4.0 * 1.0 + 4.0 * 2.0) / area, rtol=1e-12)
    np.testing.assert_allclose(b.T_xy, 0.5 * (4.0 * -0.2 + 4.0 * 0.4) / area, rtol=1e-12)
    # a margin that cuts both branches (bulk 8 <= y < 12; one row: no fit of gdot)
    (tmp_path / "b").mkdir()
    with np.errstate(invalid="ignore", divide="ignore"):
        h = xc.bulk_series(_run(tmp_path / "b"), margin=8.0)
    # snapshot s: rows at 6 + 0.1 s, 10 + 0.1 s, 14 + 0.1 s; inside lengths 2 + 0.1 s, 2 - 0.1 s
    sn = np.arange(4)
    np.testing.assert_allclose(h.P, ((2 + 0.1 * sn) * 1.0 + (2 - 0.1 * sn) * 2.0) / (LX * 4.0),
                               rtol=1e-12)  # fmt: skip


def test_gdot_is_the_affine_slope(tmp_path):
    b = xc.bulk_series(_run(tmp_path, gdot=0.37), margin=4.5)  # bulk 4.5..15.5: rows 6, 10, 14
    np.testing.assert_allclose(b.gdot, 0.37, rtol=1e-12)


def test_blocked_errors_of_white_noise_and_a_ratio():
    rng = np.random.default_rng(3)
    n = 20000
    t = np.arange(n) * 0.01
    x = 2.0 + rng.normal(size=n)
    r = xc.blocked(t, x, tb=20.0)  # 10 blocks
    assert r["nblocks"] == 10 and r["resolved"]
    assert r["mean"] == pytest.approx(2.0, abs=4 / np.sqrt(n))
    assert 0.5 / np.sqrt(n) < r["se"] < 2.0 / np.sqrt(n)
    assert r["tau"] == pytest.approx(0.005, rel=0.5)  # tau_int of white noise: dt / 2
    y = 4.0 + 0 * x
    q = xc.blocked(t, x, tb=20.0, y=y)
    assert q["mean"] == pytest.approx(r["mean"] / 4.0, rel=1e-12)
    assert q["se"] == pytest.approx(r["se"] / 4.0, rel=1e-12)


def test_slow_series_is_unresolved():
    rng = np.random.default_rng(4)
    n = 4000
    x = np.zeros(n)
    for i in range(1, n):  # AR(1) with correlation time ~ 200 samples
        x[i] = 0.995 * x[i - 1] + rng.normal()
    r = xc.blocked(np.arange(n) * 1.0, x, tb=200.0)  # blocks of ~1 tau
    assert not r["resolved"]
