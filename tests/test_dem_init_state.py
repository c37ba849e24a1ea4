"""Starting a run from a saved state (``init_state``): the state file of a run's snapshots,
the seed's choice of snapshot, the skipped compression, and the errors that name the file."""

import json

import numpy as np
import pandas as pd
import pytest

from granflow import schema
from granflow.config import ConfigError, make_config
from granflow.dem import runner
from granflow.dem.setup import state_from_file, write_states
from granflow.schema import KIND_FLOWING, KIND_TOP_WALL

TINY = dict(
    N=100, L_x=12.0, V_top=2.0, seed=3, t_production=0.3, snapshot_interval=0.1,
    timeseries_interval=0.01, prep_time=0.1, prep_max_time=0.2, steady_min_time=0.05,
    steady_max_time=0.1, steady_block=0.05, steady_nblocks=3, progress=False,
)  # fmt: skip


@pytest.fixture(scope="module")
def states(tmp_path_factory):
    """A run and a state file of its snapshots 0 and 2."""
    root = tmp_path_factory.mktemp("states")
    run = runner.run(TINY, root / "run")
    parts = pd.read_parquet(run / schema.PARTICLES)
    path = root / "states.parquet"
    write_states(parts, [0, 2], path, L_x=12.0, provenance={"run": str(run)})
    return run, parts, path


def test_the_seed_picks_a_snapshot_and_the_flowing_disks_keep_their_state(states):
    _run, parts, path = states
    for seed, snap in ((1, 0), (2, 2), (3, 0)):  # (seed - 1) mod 2 of the snapshots [0, 2]
        cfg = make_config({**TINY, "seed": seed, "init_state": str(path), "init_velocity": 0.0})
        init = state_from_file(cfg)
        ref = parts[parts.snapshot == snap]
        flow = ref[ref.kind == KIND_FLOWING]
        np.testing.assert_array_equal(init["x"][: len(flow)], flow.x.to_numpy())
        np.testing.assert_array_equal(init["vx"][: len(flow)], flow.vx.to_numpy())
        assert init["H"] == pytest.approx(ref[ref.kind == KIND_TOP_WALL].y.mean())
        assert init["source"]["provenance"] == {"run": str(_run)}
        assert init["n_flow"] == 100
    noisy = state_from_file(make_config({**TINY, "seed": 1, "init_state": str(path),
                                         "init_velocity": 0.5}))  # fmt: skip
    dv = noisy["vx"][:100] - parts[(parts.snapshot == 0) & (parts.kind == 0)].vx.to_numpy()
    assert 0.3 < dv.std() < 0.7  # the seed's noise, std init_velocity


def test_a_run_from_a_state_skips_the_preparation_and_records_its_source(states, tmp_path):
    _run, _parts, path = states
    out = runner.run({**TINY, "init_state": str(path)}, tmp_path / "branch")
    meta = json.loads((out / schema.RUN_JSON).read_text())
    assert "compress" not in meta["preparation"] and "prep" not in meta["preparation"]
    assert meta["preparation"]["steady"]["t_start"] == 0.0
    # the file renumbers the run's snapshots [0, 2] as 0, 1: seed 3 picks (3 - 1) mod 2 = 0
    assert meta["init_state"]["snapshot"] == 0
    assert meta["init_state"]["t"] == _parts[_parts.snapshot == 0].t.iloc[0]
    assert len(meta["init_state"]["sha256"]) == 64


def test_state_files_that_do_not_fit_the_cell_are_refused(states, tmp_path):
    _run, parts, path = states
    with pytest.raises(ConfigError, match="'init_state'.*expected parameter 'N' = 99"):
        state_from_file(make_config({**TINY, "N": 99, "init_state": str(path)}))
    with pytest.raises(ConfigError, match="L_x = 12.*expected parameter 'L_x' = 13"):
        state_from_file(make_config({**TINY, "L_x": 13.0, "init_state": str(path)}))
    with pytest.raises(ConfigError, match="no file"):
        make_config({**TINY, "init_state": str(tmp_path / "none.parquet")})
    bad = tmp_path / "bad.parquet"
    parts.drop(columns=["omega"]).to_parquet(bad)
    with pytest.raises(ConfigError, match="no column 'omega'"):
        state_from_file(make_config({**TINY, "init_state": str(bad)}))
    nowall = tmp_path / "nowall.parquet"
    parts[parts.kind != KIND_TOP_WALL].to_parquet(nowall)
    with pytest.raises(ConfigError, match="no bottom or no top wall"):
        state_from_file(make_config({**TINY, "init_state": str(nowall)}))
    text = tmp_path / "text.parquet"
    text.write_text("not parquet")
    with pytest.raises(ConfigError, match="not a readable Parquet file"):
        state_from_file(make_config({**TINY, "init_state": str(text)}))


def test_the_workflow_script_writes_the_snapshots_nearest_the_times(states, tmp_path):
    """workflow/scripts/relaxed_state.py: production times -> the nearest snapshots, in a
    state file whose metadata names the run and its parameters."""
    import importlib.util
    from pathlib import Path

    import pyarrow.parquet as pq

    from granflow.dem.setup import STATE_META_KEY

    run, parts, _path = states
    script = Path(__file__).resolve().parents[1] / "workflow/scripts/relaxed_state.py"
    spec = importlib.util.spec_from_file_location("relaxed_state", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "V2.parquet"
    mod.main([str(run), str(out), "0.1", "0.29"])  # snapshots at 0.1 and 0.3 after the start
    table = pq.read_table(out)
    meta = json.loads(table.schema.metadata[STATE_META_KEY])
    t0 = json.loads((run / schema.RUN_JSON).read_text())["production"]["t_start"]
    assert meta["provenance"]["snapshot_times"] == pytest.approx([t0 + 0.1, t0 + 0.3])
    assert meta["provenance"]["parameters"]["N"] == 100 and meta["L_x"] == 12.0
    got = table.to_pandas()
    assert sorted(got.snapshot.unique()) == [0, 1]
    ref = parts[parts.snapshot == 2]
    np.testing.assert_array_equal(got[got.snapshot == 1].x.to_numpy(), ref.x.to_numpy())
