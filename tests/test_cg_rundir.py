"""Each bad run directory raises RunDirError naming the file, the column and the expectation."""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from cg_synthetic import shear_run, write_run  # noqa: E402

from granflow.cg import average, layering  # noqa: E402
from granflow.rundir import RunDirError, read_run  # noqa: E402


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = shear_run(tmp_path_factory.mktemp("good"), n=40, L_x=6.0, H=6.0, n_snapshots=3,
                  contacts_per_snapshot=20)  # fmt: skip
    P = pd.read_parquet(d / "particles.parquet")
    C = pd.read_parquet(d / "contacts.parquet")
    return P, C, json.loads((d / "run.json").read_text())


def _write(tmp_path, P, C, params):
    return write_run(tmp_path, P, C, params)


def test_good_run_reads(good, tmp_path):
    run = read_run(_write(tmp_path, *good))
    assert run.n_snapshots == 3 and run.L_x == 6.0
    assert len(run.arrays.cp) == len(good[1])


def _raises(path, *fragments):
    with pytest.raises(RunDirError) as exc:
        read_run(path)
    msg = str(exc.value)
    for f in fragments:
        assert f in msg, msg
    return msg


def test_missing_run_json(good, tmp_path):
    d = _write(tmp_path, *good)
    (d / "run.json").unlink()
    _raises(d, "run.json", "missing", "L_x")


def test_run_json_without_L_x(good, tmp_path):
    P, C, params = good
    _raises(_write(tmp_path, P, C, {k: v for k, v in params.items() if k != "L_x"}),
            "run.json", "'L_x'", "positive")  # fmt: skip


def test_missing_particles_file(good, tmp_path):
    d = _write(tmp_path, *good)
    (d / "particles.parquet").unlink()
    _raises(d, "particles.parquet", "missing")


@pytest.mark.parametrize("col", ["vx", "radius", "kind", "snapshot"])
def test_missing_particle_column(good, tmp_path, col):
    P, C, params = good
    _raises(_write(tmp_path, P.drop(columns=col), C, params),
            "particles.parquet", f"'{col}'", "missing")  # fmt: skip


@pytest.mark.parametrize("col", ["fx", "ly", "q"])
def test_missing_contact_column(good, tmp_path, col):
    P, C, params = good
    _raises(_write(tmp_path, P, C.drop(columns=col), params),
            "contacts.parquet", f"'{col}'", "missing")  # fmt: skip


def test_optional_contact_columns_may_be_absent(good, tmp_path):
    P, C, params = good
    read_run(_write(tmp_path, P, C.drop(columns=["fn", "ft", "overlap"]), params))


def test_wrong_dtype(good, tmp_path):
    P, C, params = good
    d = _write(tmp_path, P, C, params)
    P2 = P.astype({"y": "float32"})
    P2.to_parquet(d / "particles.parquet", index=False)
    _raises(d, "particles.parquet", "'y'", "float32", "expected float64")
    P.to_parquet(d / "particles.parquet", index=False)
    C.astype({"p": "int64"}).to_parquet(d / "contacts.parquet", index=False)
    _raises(d, "contacts.parquet", "'p'", "int64", "expected int32")


def test_nan_in_snapshot(good, tmp_path):
    P, C, params = good
    P = P.copy()
    P.loc[P.index[P.snapshot == 1][3], "vy"] = np.nan
    _raises(_write(tmp_path, P, C, params), "particles.parquet", "'vy'", "NaN", "[1]")


def test_nan_in_contact(good, tmp_path):
    P, C, params = good
    C = C.copy()
    C.loc[C.index[0], "fx"] = np.inf
    _raises(_write(tmp_path, P, C, params), "contacts.parquet", "'fx'", "NaN")


def test_empty_snapshot(good, tmp_path):
    P, C, params = good
    P = P[~((P.snapshot == 2) & (P.kind == 0))]  # snapshot 2 keeps only wall disks
    C = C[C.snapshot != 2]
    _raises(_write(tmp_path, P, C, params), "particles.parquet", "snapshot 2", "'kind'")


def test_no_rows(good, tmp_path):
    P, C, params = good
    _raises(_write(tmp_path, P.iloc[:0], C.iloc[:0], params), "particles.parquet", "no rows")


def test_contact_naming_unknown_id(good, tmp_path):
    P, C, params = good
    C = C.copy()
    C.loc[C.index[C.snapshot == 1][0], "q"] = 9999
    _raises(_write(tmp_path, P, C, params), "contacts.parquet", "'q'", "9999", "snapshot 1")


def test_contact_in_unknown_snapshot(good, tmp_path):
    P, C, params = good
    C = C.copy()
    C.loc[C.index[0], "snapshot"] = 77
    _raises(_write(tmp_path, P, C, params), "contacts.parquet", "'snapshot'", "77")


def test_bad_kind_and_radius(good, tmp_path):
    P, C, params = good
    _raises(_write(tmp_path, P.assign(kind=np.where(P.kind == 2, 5, P.kind)), C, params),
            "particles.parquet", "'kind'", "0, 1 or 2")  # fmt: skip
    _raises(_write(tmp_path, P.assign(radius=0.0), C, params),
            "particles.parquet", "'radius'", "> 0")  # fmt: skip


def test_duplicate_id(good, tmp_path):
    P, C, params = good
    P = P.copy()
    P.loc[P.index[1], "id"] = P.loc[P.index[0], "id"]
    _raises(_write(tmp_path, P, C, params), "particles.parquet", "'id'", "unique")


def test_window_wider_than_cell(good, tmp_path):
    d = _write(tmp_path, *good)
    with pytest.raises(
        RunDirError, match=r"particles.parquet.*window W = 7.0.*wider than the cell"
    ):
        average(read_run(d), windows=(1, 7))
    with pytest.raises(RunDirError, match="wider than the cell"):
        layering(read_run(d), window=7.0)
    with pytest.raises(RunDirError, match="dy"):
        average(read_run(d), windows=(1,), dy=0.0)


def test_unknown_method_and_kernel(good, tmp_path):
    d = _write(tmp_path, *good)
    with pytest.raises(ValueError, match="unknown method 'glasser'"):
        average(read_run(d), methods=("glasser",))
    with pytest.raises(ValueError, match="unknown kernel 'box'"):
        average(read_run(d), kernel="box")


def test_branch_vector_with_the_wrong_sign(good, tmp_path):
    P, C, params = good
    _raises(_write(tmp_path, P, C.assign(ly=-C.ly, lx=-C.lx), params),
            "contacts.parquet", "'lx'", "x_q - x_p")  # fmt: skip
    C2 = C.copy()
    C2.loc[C2.index[2], "ly"] += 0.01
    _raises(_write(tmp_path, P, C2, params), "contacts.parquet", "'ly'", "y_q - y_p")


def test_negative_id(good, tmp_path):
    P, C, params = good
    P = P.copy()
    P.loc[P.index[0], "id"] = -1
    _raises(_write(tmp_path, P, C, params), "particles.parquet", "'id'", "negative")
