"""Per-snapshot region series (granflow.study.series.region_series) and the per-snapshot wall
force and contact power, against one-snapshot averagings and a plain loop over contacts."""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from cg_synthetic import shear_run, write_run  # noqa: E402

from granflow.cg import FIELDS, average  # noqa: E402
from granflow.rundir import read_run  # noqa: E402
from granflow.study.series import region_series, snapshot_wall_power  # noqa: E402

H = 12.0


def _masks(y, W):
    return {"bulk": (y > 3.0) & (y < H - 3.0), "all": np.ones(len(y), bool)}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return shear_run(tmp_path_factory.mktemp("rs"), n=90, L_x=10.0, H=H, gamma_dot=1.0,
                     y_ref=6.0, n_snapshots=6, seed=3, contacts_per_snapshot=40)  # fmt: skip


@pytest.fixture(scope="module")
def series(run_dir):
    return region_series(read_run(run_dir), _masks, windows=(1.0, 2.0), methods=("babic", "artoni"))


def test_time_mean_is_the_region_mean_of_the_profile(run_dir, series):
    prof = average(read_run(run_dir), windows=(1.0, 2.0), methods=("babic", "artoni"))
    for (W, method, region), s in series.groupby(["window", "method", "region"]):
        p = prof[(prof.window == W) & (prof.method == method)]
        mask = _masks(p["y"].to_numpy(), W)[region]
        assert (s["n_points"] == mask.sum()).all()
        for name in FIELDS:
            expect = np.nan_to_num(p[name].to_numpy()[mask], nan=0.0).mean()
            assert s[name].mean() == pytest.approx(expect, rel=1e-10, abs=1e-12), name


def test_linear_fields_are_the_per_snapshot_region_means(run_dir, series, tmp_path):
    """rho and the contact stresses are sums: their series is exactly each snapshot's own
    region mean, as averaging that snapshot alone gives it."""
    P = pd.read_parquet(run_dir / "particles.parquet")
    C = pd.read_parquet(run_dir / "contacts.parquet")
    s = series[(series.window == 2.0) & (series.method == "artoni") & (series.region == "bulk")]
    s = s.sort_values("snapshot")
    for snap in (0, 3):
        one = write_run(tmp_path / f"s{snap}", P[P.snapshot == snap], C[C.snapshot == snap],
                        {"L_x": 10.0})  # fmt: skip
        prof = average(read_run(one), windows=(2.0,), methods=("artoni",))
        grid = average(read_run(run_dir), windows=(2.0,), methods=("artoni",))["y"].to_numpy()
        prof = prof.set_index("y").reindex(np.round(grid, 10)).fillna(0.0)
        mask = _masks(grid, 2.0)["bulk"]
        for name in ("rho", "Tc_yx", "Tcs_yy", "dTcs_xy"):
            got = s[s.snapshot == snap][name].iloc[0]
            assert got == pytest.approx(prof[name].to_numpy()[mask].mean(), rel=1e-10), name


def test_bad_region_is_refused(run_dir):
    with pytest.raises(ValueError, match="region 'none'"):
        region_series(
            read_run(run_dir), lambda y, W: {"none": np.zeros(len(y), bool)}, windows=(1.0,)
        )


def test_snapshot_wall_power_against_a_loop(run_dir):
    run = read_run(run_dir)
    got = snapshot_wall_power(run)
    P = pd.read_parquet(run_dir / "particles.parquet")
    C = pd.read_parquet(run_dir / "contacts.parquet")
    for snap in range(run.n_snapshots):
        p = P[P.snapshot == snap].set_index("id")
        fx_top, power = 0.0, 0.0
        for c in C[C.snapshot == snap].itertuples():
            a, b = p.loc[c.p], p.loc[c.q]
            power -= c.fx * (a.vx - b.vx) + c.fy * (a.vy - b.vy)
            if b.kind == 2 and a.kind != 2:
                fx_top -= c.fx  # force on the wall disk q by p
            if a.kind == 2 and b.kind != 2:
                fx_top += c.fx
        row = got[got.snapshot == snap].iloc[0]
        assert row.F_top_x == pytest.approx(fx_top, rel=1e-12, abs=1e-12)
        assert row.contact_power == pytest.approx(power, rel=1e-12)
