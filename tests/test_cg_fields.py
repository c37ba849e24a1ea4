"""Coarse-grained fields on exact cases (issue 3) and against the naive reference."""

import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from cg_reference import assert_agrees, reference  # noqa: E402
from cg_synthetic import shear_run, write_run  # noqa: E402

from granflow.cg import FIELDS, average  # noqa: E402
from granflow.cg.weights import branch_weight, phi, second_moment  # noqa: E402
from granflow.rundir import read_run  # noqa: E402

SIGMA = (0.3, 0.2)
GDOT = 1.5


@pytest.fixture(scope="module")
def shear_dir(tmp_path_factory):
    # 700 disks: solid fraction 0.72 (the reader refuses more than 1); 43 snapshots keep the
    # disk-snapshots (the statistics) of the former 2500 x 12
    return shear_run(tmp_path_factory.mktemp("shear"), n=700, L_x=25.0, H=30.0,
                     gamma_dot=GDOT, y_ref=15.0, sigma=SIGMA, n_snapshots=43, seed=1,
                     contacts_per_snapshot=50)  # fmt: skip


@pytest.fixture(scope="module")
def shear_profiles(shear_dir):
    return average(read_run(shear_dir), windows=(1, 2, 5), methods=("babic", "artoni"))


def _bulk(df, W, method, H=30.0):
    m = (df.window == W) & (df.method == method) & (df.y > W + 1) & (df.y < H - W - 1)
    return df[m].reset_index(drop=True)


@pytest.mark.parametrize("W", [1.0, 2.0, 5.0])
def test_artoni_eps_is_noise_energy_and_babic_exceeds_it(shear_profiles, W):
    a = _bulk(shear_profiles, W, "artoni")
    b = _bulk(shear_profiles, W, "babic")
    noise = 0.5 * a.rho * (SIGMA[0] ** 2 + SIGMA[1] ** 2)
    assert a.eps.mean() == pytest.approx(noise.mean(), rel=0.03)
    excess = 0.5 * a.rho * GDOT**2 * a.Dy**2
    assert (b.eps - a.eps).mean() == pytest.approx(excess.mean(), rel=0.03)
    # Babic's Tk_xx lies below the artoni value by rho gdot^2 Dy^2
    assert (a.Tk_xx - b.Tk_xx).mean() == pytest.approx((2 * excess).mean(), rel=0.03)
    assert a.Tk_yy.mean() == pytest.approx(-(a.rho * SIGMA[1] ** 2).mean(), rel=0.03)
    assert a.dvx_dy.mean() == pytest.approx(GDOT, rel=0.02)


@pytest.mark.parametrize("kernel", ["heaviside", "lucy", "gaussian"])
def test_Dy_is_the_kernel_second_moment(shear_dir, kernel):
    df = average(read_run(shear_dir), windows=(1, 4), methods=("artoni",), kernel=kernel)
    for W in (1.0, 4.0):
        a = _bulk(df, W, "artoni")
        assert a.Dy.mean() == pytest.approx(math.sqrt(second_moment(kernel, W)), rel=0.01)
        assert abs(a.Xy.mean()) < 0.02 * W
    if kernel == "heaviside":
        assert second_moment(kernel, 2.0) == pytest.approx(4.0 / 12.0)


@pytest.mark.parametrize("kernel", ["heaviside", "lucy", "gaussian"])
def test_mass_integrates_to_total_mass(shear_dir, kernel):
    # disk centres lie in [0.5, H - 0.5]: the support of W = 1 stays on the grid [0, H]
    df = average(read_run(shear_dir), windows=(1,), methods=("artoni",), kernel=kernel)
    P = pd.read_parquet(shear_dir / "particles.parquet")
    total = P[P.kind == 0].groupby("snapshot").mass.sum().mean()
    tol = 1e-10 if kernel == "heaviside" else 1e-4
    for W in (1.0,):
        rho = df[df.window == W].rho.to_numpy()
        assert rho.sum() * 0.1 * 25.0 == pytest.approx(total, rel=tol)


def test_whole_cell_contact_stress_is_the_virial(shear_dir):
    H = 30.0  # disk centres (walls included) span exactly [0, H]
    df = average(read_run(shear_dir), windows=(H,), methods=("artoni",))
    row = df[np.isclose(df.y, H / 2)].iloc[0]
    C = pd.read_parquet(shear_dir / "contacts.parquet")
    S = C.snapshot.nunique()
    area = 25.0 * H
    for name, (a, b) in {"xx": ("lx", "fx"), "xy": ("lx", "fy"), "yx": ("ly", "fx"),
                         "yy": ("ly", "fy")}.items():  # fmt: skip
        virial = (C[a] * C[b]).sum() / S / area
        assert row[f"Tc_{name}"] == pytest.approx(virial, rel=1e-12, abs=1e-14)


def test_branch_weight_is_the_length_fraction_inside():
    # step window [-1, 1] (W = 2); branch from 0.2 to 1.2 has 0.8 of its length inside
    assert branch_weight(0.2, 1.2, 0.0, 2.0) * 2.0 == pytest.approx(0.8, abs=1e-15)
    assert branch_weight(1.2, 0.2, 0.0, 2.0) * 2.0 == pytest.approx(0.8, abs=1e-15)
    assert branch_weight(-1.5, 1.5, 0.0, 2.0) * 2.0 == pytest.approx(2 / 3, abs=1e-15)
    assert branch_weight(0.3, 0.3, 0.0, 2.0) * 2.0 == 1.0  # horizontal branch inside
    # smooth kernels: exact integral of the kernel along the branch (fine quadrature)
    for kernel in ("lucy", "gaussian"):
        s = (np.arange(200000) + 0.5) / 200000
        quad = phi(0.2 + s * 1.0, 2.0, kernel).mean()
        assert branch_weight(0.2, 1.2, 0.0, 2.0, kernel) == pytest.approx(quad, rel=1e-9)


def test_branch_crossing_window_edge_through_the_kernels(tmp_path):
    """One contact from y = 3.2 to 4.2 (|l| = 1.118 < r_p + r_q = 1.2); the window W = 2 at
    y = 3 holds 0.8 of it."""
    P = pd.DataFrame({"snapshot": 0, "t": 0.0, "id": [0, 1, 2, 3], "kind": [1, 0, 0, 2],
                      "x": [0.0, 1.0, 1.5, 0.0], "y": [0.0, 3.2, 4.2, 8.0], "vx": 0.0,
                      "vy": 0.0, "omega": 0.0, "radius": [0.5, 0.6, 0.6, 0.5],
                      "mass": 1.0})  # fmt: skip
    C = pd.DataFrame({"snapshot": [0], "p": [1], "q": [2], "fx": [0.3], "fy": [-2.0],
                      "lx": [0.5], "ly": [1.0], "fn": [2.0], "ft": [0.0],
                      "overlap": [0.0]})  # fmt: skip
    write_run(tmp_path, P, C, {"L_x": 10.0})
    df = average(read_run(tmp_path), windows=(2,), methods=("artoni",))
    row = df[np.isclose(df.y, 3.0)].iloc[0]
    assert row.Tc_yy == pytest.approx(1.0 * -2.0 * 0.8 / (2.0 * 10.0), rel=1e-14)
    assert row.Tc_xy == pytest.approx(0.5 * -2.0 * 0.8 / (2.0 * 10.0), rel=1e-14)
    # w^S: only p (y = 3.2) is inside
    assert row.Tcs_yy == pytest.approx(1.0 * -2.0 * 0.5 / (2.0 * 10.0), rel=1e-14)


@pytest.mark.parametrize("kernel", ["heaviside", "lucy", "gaussian"])
def test_kernels_agree_with_naive_reference(tmp_path, kernel):
    run = shear_run(tmp_path, n=25, L_x=5.0, H=5.0, gamma_dot=1.0, y_ref=2.5, n_snapshots=3,
                    seed=7, contacts_per_snapshot=20, cutoff=1.5)  # fmt: skip
    df = average(read_run(run), windows=(1.0, 2.0), methods=("babic", "artoni"), kernel=kernel)
    for W in (1.0, 2.0):
        for method in ("babic", "artoni"):
            got = df[(df.window == W) & (df.method == method)]
            assert_agrees(got, reference(run, W, method, kernel), FIELDS)


def test_output_table_columns(shear_profiles):
    df = shear_profiles
    for col in ("y", "window", "kernel", "method", "n_snapshots", "V_top", "seed", "N", "L_x"):
        assert col in df.columns
    for name in FIELDS:
        assert name in df and f"{name}_se" in df
    assert "snapshot_times" not in df.columns  # non-scalar run.json entries are left out
    assert (df.n_snapshots == 43).all()
    bulk = _bulk(df, 2.0, "artoni")
    assert (bulk.rho_se > 0).all() and (bulk.rho_se < 0.1 * bulk.rho).all()
    # gamma_gamma = Tcs_yx dvx_dy (Eq. (20) [ggg]) holds as an identity
    assert np.allclose(df.gamma_gamma, df.Tcs_yx * df.dvx_dy, equal_nan=True)


def test_run_parameters_flatten_the_simulator_metadata():
    from granflow.rundir import run_parameters

    params = {"N": 3, "L_x": 60.0, "seed": 1, "snapshot_times": [0.5, 1.0],
              "parameters": {"V_top": 10.0, "N": 3, "y": 2.0},
              "steady_state": {"t": 4.0}}  # fmt: skip
    got = run_parameters(params, {"y", "window"})
    assert got == {"N": 3, "L_x": 60.0, "seed": 1, "V_top": 10.0, "parameters.y": 2.0,
                   "steady_state.t": 4.0}  # fmt: skip


def test_ratio_error_matches_independent_snapshots(shear_dir, shear_profiles):
    """vx = sum w m v / sum w m over independent snapshots: its error is
    sqrt(sigma_x^2 + gdot^2 Dy^2) sqrt(sum m^2) / sum m / sqrt(S) (noise and shear spread)."""
    P = pd.read_parquet(shear_dir / "particles.parquet")
    m = P[P.kind == 0].mass
    S = P.snapshot.nunique()
    for W in (1.0, 2.0):
        a = _bulk(shear_profiles, W, "artoni")
        n_w = a.rho * 25.0 * W / m.mean()  # disks in the window per snapshot
        spread = np.sqrt(SIGMA[0] ** 2 + GDOT**2 * W**2 / 12)
        expect = spread * np.sqrt((m**2).mean() / n_w) / m.mean() / np.sqrt(S)
        assert a.vx_se.mean() == pytest.approx(expect.mean(), rel=0.15)


def test_cg_never_imports_the_simulator():
    import subprocess

    code = (
        "import sys, granflow.cg, granflow.cg.cli; "
        "bad = [m for m in sys.modules if m.startswith('granflow.dem') or m == 'granflow.config']; "
        "assert not bad, bad"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
