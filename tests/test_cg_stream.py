"""Averaging by snapshot chunks (granflow.cg.stream, issue 24 item 6): the same table as the
whole run read at once, in 2D (with the contacts' energy terms) and 3D, by the API and the CLI."""

import sys
from pathlib import Path

import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from cg_synthetic import shear_run  # noqa: E402
from synthetic3d import sphere_run  # noqa: E402
from test_cg_energy import with_energy  # noqa: E402

from granflow.cg import average  # noqa: E402
from granflow.cg.stream import SnapshotChunks, open_run  # noqa: E402
from granflow.cli import main  # noqa: E402
from granflow.rundir import Run, read_run  # noqa: E402


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d2 = tmp_path_factory.mktemp("s2")
    shear_run(d2, n=60, L_x=8.0, H=8.0, gamma_dot=1.0, y_ref=4.0, n_snapshots=5, seed=4,
              contacts_per_snapshot=40, cutoff=1.5)  # fmt: skip
    with_energy(d2)
    d3 = sphere_run(tmp_path_factory.mktemp("s3"), n=80, n_snapshots=5, seed=6, gamma_dot_z=0.3)
    return {2: d2, 3: d3}


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("size", [1, 2, 5])
def test_chunks_give_the_same_table(runs, dim, size):
    kw = {"windows": (1, 2.5), "methods": ("babic", "artoni"), "kernel": "lucy"}
    whole = average(read_run(runs[dim], dimensions=(2, 3)), **kw)
    chunks = SnapshotChunks(runs[dim], size)
    assert chunks.n_snapshots == 5 and chunks.dimension == dim
    assert whole.equals(average(chunks, **kw))


def test_open_run_chooses_by_budget(runs):
    assert isinstance(open_run(runs[3]), Run)
    assert isinstance(open_run(runs[3], budget=1), SnapshotChunks)
    assert open_run(runs[3], budget=1).size == 1
    assert isinstance(open_run(runs[3], snapshots_per_chunk=2), SnapshotChunks)


def test_cli_chunked_equals_whole(runs, tmp_path):
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    assert main(["average", str(runs[3]), "--window", "1", "--out", str(a)]) == 0
    assert main(["average", str(runs[3]), "--window", "1", "--chunk-snapshots", "2",
                 "--out", str(b)]) == 0  # fmt: skip
    assert pd.read_parquet(a).equals(pd.read_parquet(b))
