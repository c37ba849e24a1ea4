"""Atomic writes: the final file appears whole or not at all, with ordinary permissions."""

import os
import stat

import pandas as pd
import pytest

from granflow._io import atomic_path, write_json_atomic, write_parquet_atomic


@pytest.fixture
def umask():
    def set_mask(mask):
        os.umask(mask)

    old = os.umask(0o022)
    yield set_mask
    os.umask(old)


@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077])
def test_atomic_files_get_the_permissions_of_an_ordinary_file(tmp_path, umask, mask):
    umask(mask)
    write_json_atomic(tmp_path / "run.json", {"a": 1})
    write_parquet_atomic(pd.DataFrame({"x": [1.0, 2.0]}), tmp_path / "t.parquet")
    for name in ("run.json", "t.parquet"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o666 & ~mask
    assert pd.read_parquet(tmp_path / "t.parquet")["x"].tolist() == [1.0, 2.0]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "run.json"
    write_json_atomic(target, {"version": 1})
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_path(target) as tmp:
            tmp.write_text('{"version": 2, "trunc')
            raise RuntimeError("disk full")
    assert target.read_text() == '{\n  "version": 1\n}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.json"]
