"""Reading 3D run directories (granflow.rundir, the 3D contract of granflow.schema): the arrays
it exposes, each violation a RunDirError naming the file, the column and the expectation, and
2D runs read as before with the 3D arrays zero."""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from cg_synthetic import shear_run  # noqa: E402
from synthetic3d import sphere_run, write_run3d  # noqa: E402

from granflow import schema  # noqa: E402
from granflow.rundir import (  # noqa: E402
    RunArrays,
    RunDirError,
    parquet_columns,
    read_params,
    read_run,
    read_snapshots,
)

BOTH = (2, 3)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = sphere_run(tmp_path_factory.mktemp("good3d"))
    P = pd.read_parquet(d / "particles.parquet")
    C = pd.read_parquet(d / "contacts.parquet")
    return P, C, json.loads((d / "run.json").read_text())


def _raises(path, *fragments, dimensions=BOTH):
    with pytest.raises(RunDirError) as exc:
        read_run(path, dimensions=dimensions)
    msg = str(exc.value)
    assert "\n" not in msg
    for f in fragments:
        assert f in msg, msg
    return msg


def test_good_3d_run_reads_with_every_array(good, tmp_path):
    P, C, params = good
    run = read_run(write_run3d(tmp_path, P, C, params), dimensions=BOTH)
    assert run.dimension == 3 and run.L_z == 5.0 and run.L_x == 6.0 and run.n_snapshots == 3
    a = run.arrays
    Ps = P.sort_values(["snapshot", "id"], kind="stable", ignore_index=True)
    for col in ("x", "y", "z", "vx", "vy", "vz", "omega_x", "omega_y", "omega_z", "radius",
                "mass"):  # fmt: skip
        got = getattr(a, col)
        assert got.dtype == np.float64 and got.flags.c_contiguous
        np.testing.assert_array_equal(got, Ps[col].to_numpy())
    Cs = C.sort_values("snapshot", kind="stable", ignore_index=True)
    for col in ("fx", "fy", "fz", "lx", "ly", "lz"):
        np.testing.assert_array_equal(getattr(a, col), Cs[col].to_numpy())
    pid = Ps["id"].to_numpy()
    np.testing.assert_array_equal(pid[a.cp], Cs["p"].to_numpy())
    np.testing.assert_array_equal(pid[a.cq], Cs["q"].to_numpy())
    assert list(a.poff) == [0, 140, 280, 420] and a.coff[-1] == len(C)


def test_contacts_across_the_z_period_are_minimum_image(good, tmp_path):
    P, C, params = good
    z = P.set_index(["snapshot", "id"])["z"]
    raw = (
        z.loc[list(zip(C.snapshot, C.q, strict=True))].to_numpy()
        - z.loc[list(zip(C.snapshot, C.p, strict=True))].to_numpy()
    )
    across = np.abs(raw) > params["L_z"] / 2
    assert across.any()  # the fixture has some
    np.testing.assert_allclose(C.lz[across], raw[across] - params["L_z"] * np.sign(raw[across]))
    read_run(write_run3d(tmp_path, P, C, params), dimensions=BOTH)
    C2 = C.assign(lz=np.where(across, raw, C.lz))  # another image: the spheres do not touch
    _raises(write_run3d(tmp_path / "b", P, C2, params), "contacts.parquet", "|(lx, ly, lz)|",
            "touching spheres")  # fmt: skip
    C3 = C.assign(lz=C.lz + 0.01)  # not z_q - z_p
    _raises(write_run3d(tmp_path / "c", P, C3, params), "contacts.parquet", "'lz'",
            "z_q - z_p (minimum image)")  # fmt: skip


def test_3d_run_refused_by_a_2d_reader(good, tmp_path):
    d = write_run3d(tmp_path, *good)
    _raises(d, "run.json", "'dimension' = 3", "dimension 2 only", dimensions=(2,))
    with pytest.raises(RunDirError, match="dimension 2 only"):
        read_run(d)  # the default: 2D only


@pytest.mark.parametrize("value", [4, 1, "3", 3.0, True, None, [3]])
def test_wrong_dimension_value(good, tmp_path, value):
    P, C, params = good
    _raises(write_run3d(tmp_path, P, C, {**params, "dimension": value}), "run.json",
            "'dimension'", "expected one of 2, 3")  # fmt: skip


@pytest.mark.parametrize("value", [0, -5.0, "5", None, True, float("inf")])
def test_bad_L_z(good, tmp_path, value):
    P, C, params = good
    _raises(write_run3d(tmp_path, P, C, {**params, "L_z": value}), "run.json", "'L_z'",
            "positive finite")  # fmt: skip


def test_missing_L_z(good, tmp_path):
    P, C, params = good
    params = {k: v for k, v in params.items() if k != "L_z"}
    _raises(write_run3d(tmp_path, P, C, params), "run.json", "'L_z' missing", "3D run")


@pytest.mark.parametrize("col", ["z", "vz", "omega_x", "omega_y", "omega_z"])
def test_missing_3d_particle_column(good, tmp_path, col):
    P, C, params = good
    _raises(write_run3d(tmp_path, P.drop(columns=col), C, params), "particles.parquet",
            f"'{col}'", "missing")  # fmt: skip


@pytest.mark.parametrize("col", ["fz", "lz"])
def test_missing_3d_contact_column(good, tmp_path, col):
    P, C, params = good
    _raises(write_run3d(tmp_path, P, C.drop(columns=col), params), "contacts.parquet",
            f"'{col}'", "missing")  # fmt: skip


def test_optional_3d_contact_columns_may_be_absent(good, tmp_path):
    P, C, params = good
    opt = ["fn", "ft", "overlap", "ftx", "fty", "ftz"]
    read_run(write_run3d(tmp_path, P, C.drop(columns=opt), params), dimensions=BOTH)


def test_3d_tables_with_a_2d_run_json_say_so(good, tmp_path):
    P, C, params = good
    params = {k: v for k, v in params.items() if k != "dimension"}
    _raises(write_run3d(tmp_path, P, C, params), "particles.parquet", "'omega' missing",
            "columns of a 3D run", "'dimension' = 2 (2 when absent)")  # fmt: skip


def _set_first(df, col, value, snapshot=None):
    df = df.copy()
    rows = df.index if snapshot is None else df.index[df.snapshot == snapshot]
    df.loc[rows[0], col] = value
    return df


@pytest.mark.parametrize(
    "change, fragments",
    [
        (lambda P, C: (P.astype({"vz": "float32"}), C),
         ("particles.parquet", "'vz'", "float32", "expected float64")),
        (lambda P, C: (_set_first(P, "omega_y", np.nan, snapshot=2), C),
         ("particles.parquet", "'omega_y'", "NaN", "[2]")),
        (lambda P, C: (P, _set_first(C, "fz", np.inf)), ("contacts.parquet", "'fz'", "NaN")),
        (lambda P, C: (P, C.astype({"lz": "float32"})), ("contacts.parquet", "'lz'", "float32")),
    ],
)  # fmt: skip
def test_bad_3d_values_and_dtypes(good, tmp_path, change, fragments):
    P, C, params = good
    _raises(write_run3d(tmp_path, *change(P, C), params, cast=False), *fragments)


def test_z_outside_the_period(good, tmp_path):
    P, C, params = good
    _raises(write_run3d(tmp_path, P, C, {**params, "L_z": 4.0}), "particles.parquet",
            "column 'z'", "outside [0, L_z)", "L_z = 4")  # fmt: skip


def test_a_too_large_L_z_leaves_an_empty_strip(good, tmp_path):
    P, C, params = good
    _raises(write_run3d(tmp_path, P, C, {**params, "L_z": 50.0}), "particles.parquet",
            "column 'z'", "empty strip along z", "L_z = 50")  # fmt: skip


def test_spheres_filling_more_than_the_volume(good, tmp_path):
    P, C, params = good
    P2 = P.assign(radius=np.where(P.kind == 0, 3.0 * P.radius, P.radius))
    _raises(write_run3d(tmp_path, P2, C, params), "particles.parquet", "flowing spheres cover",
            "L_x x L_z x height", "is L_x, L_z in run.json right?")  # fmt: skip


def test_3d_branch_and_force_conventions(good, tmp_path):
    P, C, params = good
    _raises(write_run3d(tmp_path, P, C.assign(lz=-C.lz), params), "contacts.parquet", "'lz'")
    C2 = C.assign(fx=-C.fx, fy=-C.fy, fz=-C.fz)
    _raises(write_run3d(tmp_path / "f", P, C2, params), "contacts.parquet",
            "columns 'fx', 'fy', 'fz'", "(lx, ly, lz)", "negate fx, fy, fz")  # fmt: skip


def test_3d_far_contact(good, tmp_path):
    P, C, params = good
    P2 = P.copy()
    ends = pd.concat([C[["snapshot", "p"]].set_axis(["s", "id"], axis=1),
                      C[["snapshot", "q"]].set_axis(["s", "id"], axis=1)])  # fmt: skip
    once = ends.value_counts()
    k = next(i for i, c in C.iterrows() if once[(c.snapshot, c.q)] == 1)  # q's only contact
    c = C.loc[k]
    row = P2.index[(P2.snapshot == c.snapshot) & (P2.id == c.q)][0]
    P2.loc[row, "z"] = (P2.loc[row, "z"] + 1.5) % params["L_z"]
    C2 = C.copy()
    C2.loc[k, "lz"] = (c.lz + 1.5 + 2.5) % 5.0 - 2.5  # consistent with the positions
    _raises(write_run3d(tmp_path, P2, C2, params), "contacts.parquet", "spheres are",
            "|(lx, ly, lz)|", "touching spheres")  # fmt: skip


def test_repeated_3d_snapshot(good, tmp_path):
    P, C, params = good
    s1 = P[P.snapshot == 1].assign(snapshot=2, t=0.5)
    P2 = pd.concat([P[P.snapshot < 2], s1], ignore_index=True)
    C2 = pd.concat([C[C.snapshot < 2], C[C.snapshot == 1].assign(snapshot=2)], ignore_index=True)
    _raises(write_run3d(tmp_path, P2, C2, params), "particles.parquet", "repeats snapshot 1",
            "positions x, y, z and velocities vx, vy, vz", "moving spheres")  # fmt: skip


def test_parquet_columns_and_snapshots_of_a_3d_run(good, tmp_path):
    d = write_run3d(tmp_path, *good)
    assert parquet_columns(d, schema.PARTICLES) == list(schema.PARTICLE_COLUMNS_3D)
    assert parquet_columns(d, schema.CONTACTS) == list(schema.CONTACT_COLUMNS_3D)
    rows = read_snapshots(d, schema.PARTICLES, [1])
    assert set(rows.snapshot) == {1} and "omega_y" in rows
    assert read_params(d)["dimension"] == 3


def test_2d_arrays_unchanged_and_the_3d_ones_zero(tmp_path):
    d = shear_run(tmp_path, n=40, L_x=6.0, H=6.0, n_snapshots=3, contacts_per_snapshot=20)
    run = read_run(d)
    assert run.dimension == 2 and run.L_z is None
    assert read_run(d, dimensions=BOTH).dimension == 2  # a 3D-aware reader reads it too
    P = pd.read_parquet(d / "particles.parquet").sort_values(["snapshot", "id"], kind="stable")
    C = pd.read_parquet(d / "contacts.parquet").sort_values("snapshot", kind="stable")
    a = run.arrays
    assert RunArrays._fields[:15] == tuple(
        "poff kind x y vx vy radius mass coff cp cq fx fy lx ly".split()
    )
    for col in ("x", "y", "vx", "vy", "radius", "mass"):
        np.testing.assert_array_equal(getattr(a, col), P[col].to_numpy())
    np.testing.assert_array_equal(a.kind, P["kind"].to_numpy().astype(np.int64))
    for col in ("fx", "fy", "lx", "ly"):
        np.testing.assert_array_equal(getattr(a, col), C[col].to_numpy())
    np.testing.assert_array_equal(a.omega_z, P["omega"].to_numpy())
    for col in ("z", "vz", "omega_x", "omega_y"):
        got = getattr(a, col)
        assert got.shape == (len(P),) and got.dtype == np.float64 and not got.any()
    for col in ("lz", "fz"):
        got = getattr(a, col)
        assert got.shape == (len(C),) and got.dtype == np.float64 and not got.any()


def test_2d_run_json_may_state_dimension_2(tmp_path):
    d = shear_run(tmp_path, n=40, L_x=6.0, H=6.0, n_snapshots=2, contacts_per_snapshot=10)
    params = json.loads((d / "run.json").read_text())
    (d / "run.json").write_text(json.dumps({**params, "dimension": 2}))
    assert read_run(d).dimension == 2
