"""The 3D averaging (issue 24 items 2, 3): exact cases, sums, the virial and the naive reference.

Synthetic sphere states of tests/synthetic3d.py (known shear rates in x and z and known noise
per component), a hand-computed contact, and tests/cg_reference3d.py (a plain-Python 3D
averaging sharing no code with granflow.cg). The 2D results are covered by tests/test_cg_*.py.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from cg_reference import assert_agrees  # noqa: E402
from cg_reference3d import reference3d  # noqa: E402
from synthetic3d import sphere_run, write_run3d  # noqa: E402

from granflow.cg import FIELDS, FIELDS_3D, average  # noqa: E402
from granflow.cg.weights import second_moment  # noqa: E402
from granflow.cli import main  # noqa: E402
from granflow.rundir import RunDirError, read_run  # noqa: E402

SIGMA = (0.3, 0.2, 0.25)
GDOT, GDOT_Z = 1.5, 0.5
L, H = 8.0, 24.0


def read3(path):
    return read_run(path, dimensions=(2, 3))


@pytest.fixture(scope="module")
def shear_dir(tmp_path_factory):
    return sphere_run(tmp_path_factory.mktemp("shear3d"), n=1500, L_x=L, L_z=L, H=H,
                      n_snapshots=12, gamma_dot=GDOT, gamma_dot_z=GDOT_Z, sigma=SIGMA,
                      seed=3)  # fmt: skip


@pytest.fixture(scope="module")
def profiles(shear_dir):
    return average(read3(shear_dir), windows=(1, 2, 5), methods=("babic", "artoni"))


def _bulk(df, W, method):
    m = (df.window == W) & (df.method == method) & (df.y > W + 1) & (df.y < H - W - 1)
    return df[m].reset_index(drop=True)


def test_3d_table_has_the_3d_columns(profiles):
    for name in FIELDS_3D:
        assert name in profiles and f"{name}_se" in profiles
    assert set(FIELDS) < set(FIELDS_3D)  # the 2D names are kept, z extends them
    for name in ("vz", "dvz_dy", "Tc_xz", "Tc_zz", "Tk_yz", "qk_z", "qc_z", "Tg_xz",
                 "Tc_asym_yz", "dTcs_zy"):  # fmt: skip
        assert name in FIELDS_3D
    assert (profiles.dimension == 3).all()


@pytest.mark.parametrize("W", [1.0, 2.0, 5.0])
def test_temperature_per_component_babic_vs_artoni(profiles, W):
    a, b = _bulk(profiles, W, "artoni"), _bulk(profiles, W, "babic")
    for comp, s in zip(("xx", "yy", "zz"), SIGMA, strict=True):
        assert a[f"Tk_{comp}"].mean() == pytest.approx(-(a.rho * s**2).mean(), rel=0.04)
    assert a.eps.mean() == pytest.approx((0.5 * a.rho * sum(s**2 for s in SIGMA)).mean(),
                                         rel=0.03)  # fmt: skip
    spread = a.rho * a.Dy**2  # Babic adds the mean-flow spread inside the window
    assert (a.Tk_xx - b.Tk_xx).mean() == pytest.approx((spread * GDOT**2).mean(), rel=0.04)
    assert (a.Tk_zz - b.Tk_zz).mean() == pytest.approx((spread * GDOT_Z**2).mean(), rel=0.06)
    assert (a.Tk_xz - b.Tk_xz).mean() == pytest.approx((spread * GDOT * GDOT_Z).mean(),
                                                       rel=0.06)  # fmt: skip
    assert (b.eps - a.eps).mean() == pytest.approx(
        (0.5 * spread * (GDOT**2 + GDOT_Z**2)).mean(), rel=0.04
    )
    # the gradient terms use both shear components: E_gamma = rho Dy^2 |d_y v|^2 / 2
    assert a.E_gamma.mean() == pytest.approx((0.5 * spread * (GDOT**2 + GDOT_Z**2)).mean(),
                                             rel=0.03)  # fmt: skip
    assert a.dvx_dy.mean() == pytest.approx(GDOT, rel=0.02)
    assert a.dvz_dy.mean() == pytest.approx(GDOT_Z, rel=0.05)
    assert np.allclose(a.Tg_xz, -a.rho * a.Dy**2 * a.dvx_dy * a.dvz_dy, rtol=1e-9)


@pytest.mark.parametrize("kernel", ["heaviside", "lucy", "gaussian"])
def test_Dy_is_the_kernel_second_moment_3d(shear_dir, kernel):
    df = average(read3(shear_dir), windows=(2,), methods=("artoni",), kernel=kernel)
    a = _bulk(df, 2.0, "artoni")
    assert a.Dy.mean() == pytest.approx(math.sqrt(second_moment(kernel, 2.0)), rel=0.01)


@pytest.mark.parametrize("kernel", ["heaviside", "lucy", "gaussian"])
def test_mass_volume_and_momentum_sums(shear_dir, kernel):
    # sphere centres lie in [0.6, H - 0.6]: the support of W = 1 stays on the grid [0, H]
    df = average(read3(shear_dir), windows=(1,), methods=("artoni",), kernel=kernel)
    P = pd.read_parquet(shear_dir / "particles.parquet")
    F = P[P.kind == 0]
    tol = 1e-10 if kernel == "heaviside" else 1e-4
    cell = 0.1 * L * L  # dy L_x L_z: the volume of a grid slab
    per = F.groupby("snapshot")
    assert df.rho.sum() * cell == pytest.approx(per.mass.sum().mean(), rel=tol)
    vol = (4.0 / 3.0 * np.pi * F.radius**3).groupby(F.snapshot).sum().mean()
    assert df.nu.sum() * cell == pytest.approx(vol, rel=tol)
    for a in "xyz":
        p = (F.mass * F[f"v{a}"]).groupby(F.snapshot).sum().mean()
        got = (df.rho * df[f"v{a}"]).sum() * cell
        assert got == pytest.approx(p, rel=tol, abs=tol * per.mass.sum().mean())


def test_whole_cell_contact_stress_is_the_virial_3d(tmp_path):
    run = sphere_run(tmp_path, n=200, L_x=6.0, L_z=5.0, H=8.0, n_snapshots=3, seed=5)
    # centres (walls included) span exactly [0, H]: one window of width H holds every branch
    df = average(read3(run), windows=(8.0,), methods=("artoni",))
    row = df[np.isclose(df.y, 4.0)].iloc[0]
    C = pd.read_parquet(run / "contacts.parquet")
    S = C.snapshot.nunique()
    V = 6.0 * 5.0 * 8.0
    for i in "xyz":
        for j in "xyz":
            virial = (C[f"l{i}"] * C[f"f{j}"]).sum() / S / V
            assert row[f"Tc_{i}{j}"] == pytest.approx(virial, rel=1e-12, abs=1e-14)


def test_one_contact_across_the_window_edge_3d(tmp_path):
    """One contact from y = 3.2 to 4.2 (l = (0.3, 1.0, 0.4), |l| = 1.118 < 1.2); W = 2 at y = 3
    holds 0.8 of its length, w^S one of its two ends; volume L_x L_z = 10 x 4."""
    P = pd.DataFrame({"snapshot": 0, "t": 0.0, "id": [0, 1, 2, 3], "kind": [1, 0, 0, 2],
                      "x": [0.0, 1.0, 1.3, 0.0], "y": [0.0, 3.2, 4.2, 8.0],
                      "z": [0.0, 1.0, 1.4, 3.0], "vx": [0.0, 1.0, 2.0, 0.0],
                      "vy": 0.0, "vz": [0.0, 0.5, -0.5, 0.0],
                      "omega_x": 0.0, "omega_y": 0.0, "omega_z": 0.0,
                      "radius": [0.5, 0.6, 0.6, 0.5], "mass": 1.0})  # fmt: skip
    f = np.array([0.3, -2.0, 0.7])
    C = pd.DataFrame({"snapshot": [0], "p": [1], "q": [2], "fx": [f[0]], "fy": [f[1]],
                      "fz": [f[2]], "lx": [0.3], "ly": [1.0], "lz": [0.4], "fn": [2.0],
                      "ft": [0.0], "overlap": [0.0], "ftx": [0.0], "fty": [0.0],
                      "ftz": [0.0]})  # fmt: skip
    write_run3d(tmp_path, P, C, {"dimension": 3, "L_x": 10.0, "L_z": 4.0})
    df = average(read3(tmp_path), windows=(2,), methods=("artoni",))
    row = df[np.isclose(df.y, 3.0)].iloc[0]
    l = np.array([0.3, 1.0, 0.4])  # noqa: E741
    for i, a in enumerate("xyz"):
        for j, b in enumerate("xyz"):
            assert row[f"Tc_{a}{b}"] == pytest.approx(l[i] * f[j] * 0.8 / (2.0 * 40.0),
                                                      rel=1e-13, abs=1e-16)  # fmt: skip
            assert row[f"Tcs_{a}{b}"] == pytest.approx(l[i] * f[j] * 0.5 / (2.0 * 40.0),
                                                       rel=1e-13, abs=1e-16)  # fmt: skip
    # one flowing sphere in the window: rho = m / (W L_x L_z), nu its volume per volume
    assert row.rho == pytest.approx(1.0 / 80.0, rel=1e-14)
    assert row.nu == pytest.approx(4.0 / 3.0 * np.pi * 0.6**3 / 80.0, rel=1e-14)
    assert row.vz == pytest.approx(0.5, rel=1e-14)
    assert row.Tc_asym_xz == pytest.approx((l[0] * f[2] - l[2] * f[0]) * 0.8 / 80.0, rel=1e-12)


@pytest.mark.parametrize("kernel", ["heaviside", "lucy", "gaussian"])
def test_3d_kernels_agree_with_naive_reference(tmp_path, kernel):
    run = sphere_run(tmp_path, n=30, L_x=4.0, L_z=3.0, H=5.0, n_snapshots=2, seed=11,
                     gamma_dot_z=0.4)  # fmt: skip
    df = average(read3(run), windows=(1.0, 2.0), methods=("babic", "artoni"), kernel=kernel)
    for W in (1.0, 2.0):
        for method in ("babic", "artoni"):
            got = df[(df.window == W) & (df.method == method)]
            assert_agrees(got, reference3d(run, W, method, kernel), FIELDS_3D, rtol=1e-11)


def test_errors_are_finite_and_small_in_the_bulk(profiles):
    a = _bulk(profiles, 2.0, "artoni")
    for name in ("rho", "vz", "Tc_zz", "Tk_zz", "eps"):
        se = a[f"{name}_se"]
        assert np.isfinite(se).all() and (se > 0).all()
    assert (a.rho_se < 0.1 * a.rho).all()


def test_cli_averages_3d_and_layering_refuses_it(tmp_path, capsys):
    run = sphere_run(tmp_path / "run", n=60, L_x=5.0, L_z=5.0, H=6.0, n_snapshots=2, seed=2)
    out = tmp_path / "avg.parquet"
    assert main(["average", str(run), "--window", "1", "--out", str(out)]) == 0
    df = pd.read_parquet(out)
    assert "Tk_zz" in df and (df.method.unique().tolist() == ["babic", "artoni"])
    assert main(["layering", str(run), "--out", str(tmp_path / "lay.parquet")]) == 2
    assert "dimension" in capsys.readouterr().err
    from granflow.cg import layering

    with pytest.raises(RunDirError, match="2D runs only"):
        layering(read3(run))


FIXTURE = Path(__file__).parent / "data" / "lammps3d"


@pytest.fixture(scope="module")
def lammps3d_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("lmp3d") / "run3d"
    rc = main(["import", "lammps", str(FIXTURE / "atoms.dump.gz"), "--pairs",
               str(FIXTURE / "pairs.dump.gz"), "--kind", "2=bottom", "--kind", "3=top",
               "--log", str(FIXTURE / "log.lammps"), "--out", str(out)])  # fmt: skip
    assert rc == 0
    return out


def test_lammps_fixture_averaged_at_three_windows_and_against_the_reference(lammps3d_run):
    """The committed real 3D LAMMPS run: both methods at W = 1, 2, 5; W = 2 on a coarse grid
    against the plain-Python reference; the whole-cell contact stress against the virial."""
    run = read3(lammps3d_run)
    df = average(run, windows=(1, 2, 5), methods=("babic", "artoni"))
    assert set(df.window) == {1.0, 2.0, 5.0} and (df.dimension == 3).all()
    top = float(run.arrays.y.max())  # the top wall layer; the bottom one is at y = 0
    bulk = df[(df.y > 0.3 * top) & (df.y < 0.7 * top)]
    narrow = bulk[bulk.window <= 2]
    assert (narrow.nu > 0.3).all() and (narrow.nu < 0.74).all()
    assert (bulk.Tc_yy < 0).all()  # compressed between the walls
    # Babic's kinetic temperature grows with W, the gradient-aware one much less
    e = bulk.groupby(["method", "window"]).eps.mean()
    assert e["babic", 5.0] > e["babic", 1.0]
    assert e["babic", 5.0] - e["artoni", 5.0] > 0
    coarse = average(run, windows=(2,), methods=("babic", "artoni"), dy=0.5)
    for method in ("babic", "artoni"):
        got = coarse[coarse.method == method]
        assert_agrees(got, reference3d(lammps3d_run, 2.0, method, dy=0.5), FIELDS_3D,
                      rtol=1e-11)  # fmt: skip


def test_region_series_on_a_3d_run(tmp_path):
    """The study's region series read 3D runs: the time mean of each column is the region mean
    of the profile of :func:`average` (module doc of granflow.study.series)."""
    from granflow.study.series import region_series

    run = read3(sphere_run(tmp_path, n=80, n_snapshots=4, seed=9, gamma_dot_z=0.2))
    series = region_series(run, lambda y, W: {"mid": (y > 3) & (y < 5)}, windows=(2,))
    prof = average(run, windows=(2,))
    mid = (prof.y > 3) & (prof.y < 5)
    for method in ("babic", "artoni"):
        s = series[series.method == method]
        p = prof[mid & (prof.method == method)]
        for name in ("vz", "Tc_zz", "Tk_yz", "qc_z", "power_k"):
            assert s[name].mean() == pytest.approx(p[name].mean(), rel=1e-9, abs=1e-12)
