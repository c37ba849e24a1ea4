"""Layering on an exact row of disks, and the `granflow average` / `granflow layering` CLI."""

import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from cg_synthetic import shear_run, write_run  # noqa: E402

from granflow.cg import FIELDS, average, layering  # noqa: E402
from granflow.cli import main  # noqa: E402
from granflow.rundir import read_run  # noqa: E402


@pytest.fixture(scope="module")
def row_dir(tmp_path_factory):
    """Ten disks r = 0.4 at y = 2 in L_x = 10, wall disks at y = 0 and y = 4; two snapshots."""
    n = 10
    frames = []
    for s in range(2):
        frames.append(pd.DataFrame({
            "snapshot": s, "t": float(s), "id": np.arange(n + 2),
            "kind": [0] * n + [1, 2], "x": list(np.arange(n) + 0.5) + [0.0, 0.0],
            "y": [2.0] * n + [0.0, 4.0], "vx": 0.0, "vy": 0.0, "omega": 0.0,
            "radius": [0.4] * n + [0.5, 0.5], "mass": 1.0,
        }))  # fmt: skip
    C = pd.DataFrame({c: pd.Series(dtype="float64") for c in ("fx", "fy", "lx", "ly")})
    C["snapshot"] = pd.Series(dtype="int32")
    C["p"] = pd.Series(dtype="int32")
    C["q"] = pd.Series(dtype="int32")
    return write_run(tmp_path_factory.mktemp("row"), pd.concat(frames), C,
                     {"L_x": 10.0, "V_top": 0.0, "seed": 3})  # fmt: skip


def test_layering_on_a_row_of_disks(row_dir):
    df = layering(read_run(row_dir), dy=0.1, slice_width=1.0, window=1.0)
    at = df.set_index(np.round(df.y, 6))
    assert at.loc[2.0, "nu_line"] == pytest.approx(0.8, rel=1e-12)
    assert at.loc[2.2, "nu_line"] == pytest.approx(2 * math.sqrt(0.16 - 0.04), rel=1e-12)
    assert at.loc[2.5, "nu_line"] == 0.0
    full = math.pi * 0.16  # per unit length x: 10 disks / L_x = 10
    assert at.loc[2.0, "nu_slice"] == pytest.approx(full, rel=1e-12)
    assert at.loc[2.5, "nu_slice"] == pytest.approx(full / 2, rel=1e-12)
    assert at.loc[2.0, "nu_window"] == pytest.approx(full, rel=1e-12)
    assert at.loc[3.0, "nu_window"] == 0.0
    assert (df.nu_line_se == 0).all() and (df.n_snapshots == 2).all()
    assert (df.V_top == 0.0).all() and (df.seed == 3).all()


def test_average_cli_writes_the_table(tmp_path, capsys):
    run = shear_run(tmp_path / "run", n=60, L_x=8.0, H=8.0, n_snapshots=4,
                    contacts_per_snapshot=40)  # fmt: skip
    out = tmp_path / "profiles.parquet"
    rc = main(["average", str(run), "--window", "1", "2", "--method", "babic", "artoni",
               "--kernel", "lucy", "--dy", "0.2", "--out", str(out)])  # fmt: skip
    assert rc == 0 and out.exists()
    df = pd.read_parquet(out)
    ref = average(read_run(run), windows=(1, 2), kernel="lucy", dy=0.2)
    pd.testing.assert_frame_equal(df, ref)
    assert set(df.method) == {"babic", "artoni"} and set(df.window) == {1.0, 2.0}
    for name in FIELDS:
        assert f"{name}_se" in df
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left no temporary


def test_layering_cli(row_dir, tmp_path):
    out = tmp_path / "layering.parquet"
    assert main(["layering", str(row_dir), "--out", str(out)]) == 0
    df = pd.read_parquet(out)
    assert {"y", "nu_line", "nu_slice", "nu_window", "nu_line_se"} <= set(df.columns)


def test_cli_reports_a_bad_run_directory(tmp_path, capsys):
    out = tmp_path / "x.parquet"
    assert main(["average", str(tmp_path), "--out", str(out)]) == 2
    assert "run.json" in capsys.readouterr().err
    assert not out.exists()
    assert main(["layering", str(tmp_path / "nope"), "--out", str(out)]) == 2
