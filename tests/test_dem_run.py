"""run(): the run directory follows the schema; checkpoints resume bit-identically."""

import json
import shutil

import numba
import numpy as np
import pandas as pd
import pytest

from granflow import schema
from granflow.config import ConfigError
from granflow.dem import runner
from granflow.dem import state as DS
from granflow.dem.checkpoint import CHECKPOINT_DIR
from granflow.dem.cli import main
from granflow.dem.diagnostics import TS_STATE_COLUMNS
from granflow.dem.protocol import PREP_TIMESERIES
from granflow.dem.system import BlowUpError

TINY = dict(
    N=100, L_x=12.0, V_top=2.0, seed=3, t_production=0.3, snapshot_interval=0.05,
    timeseries_interval=0.01, prep_time=0.1, prep_max_time=0.2, steady_min_time=0.05,
    steady_max_time=0.1, steady_block=0.05, steady_nblocks=3, progress=False,
)  # fmt: skip


def tables(out):
    return {
        name: pd.read_parquet(out / name)
        for name in (schema.PARTICLES, schema.CONTACTS, schema.TIMESERIES, PREP_TIMESERIES)
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "run"
    runner.run(TINY, out)
    return out


def test_run_directory_follows_schema(reference):
    t = tables(reference)
    meta = json.loads((reference / schema.RUN_JSON).read_text())
    for name, cols in [
        (schema.PARTICLES, schema.PARTICLE_COLUMNS),
        (schema.CONTACTS, {**schema.CONTACT_COLUMNS, **schema.CONTACT_ENERGY_COLUMNS}),
        (schema.TIMESERIES, schema.TIMESERIES_COLUMNS),
    ]:
        df = t[name]
        assert list(df.columns) == list(cols), name
        assert {c: str(df[c].dtype) for c in df.columns} == cols, name
    p, c = t[schema.PARTICLES], t[schema.CONTACTS]
    nsnap = 6
    n = meta["n_particles"]
    assert meta["N"] == TINY["N"] and meta["L_x"] == TINY["L_x"] and meta["seed"] == TINY["seed"]
    assert len(meta["snapshot_times"]) == nsnap == p.snapshot.nunique()
    assert len(p) == nsnap * n
    assert ((p.x >= 0) & (p.x < TINY["L_x"])).all()
    for _, g in p.groupby("snapshot"):  # ids stable, every disk once per snapshot
        assert (g.id.to_numpy() == np.arange(n)).all()
    kinds = p[p.snapshot == 0].kind.to_numpy()
    assert (kinds[: TINY["N"]] == schema.KIND_FLOWING).all()
    assert (kinds[TINY["N"] :] != schema.KIND_FLOWING).all()
    np.testing.assert_allclose(p.groupby("snapshot").t.first().to_numpy(), meta["snapshot_times"])
    assert meta["steady_state_time"] is not None and meta["steady_state_time"] < p.t.min()
    assert meta["parameters"]["dt"] == 1e-4 and "git_commit" in meta
    # contacts: each once, p < q, branch vector = minimum image of x_q - x_p
    assert (c.p < c.q).all() and not c.duplicated(["snapshot", "p", "q"]).any()
    assert (c.overlap > 0).all()
    snap0 = p[p.snapshot == 0].set_index("id")
    c0 = c[c.snapshot == 0]
    lx = snap0.x.to_numpy()[c0.q] - snap0.x.to_numpy()[c0.p]
    lx -= TINY["L_x"] * np.round(lx / TINY["L_x"])
    np.testing.assert_allclose(c0.lx, lx, atol=1e-12)
    assert (c.q >= TINY["N"]).any()  # contacts with wall disks are included
    ts = t[schema.TIMESERIES]
    assert ts.step.is_monotonic_increasing and (ts.t >= meta["production"]["t_start"]).all()
    assert not (reference / CHECKPOINT_DIR).exists()


def test_a_run_without_the_contact_energy_columns_is_still_averaged(reference, tmp_path):
    """Older runs and imported LAMMPS runs have no energy columns: read, averaged and
    exported as before, with the same profiles, only without the dissipation fields."""
    from granflow.cg import average
    from granflow.cg.fields import ENERGY_FIELDS
    from granflow.io import export
    from granflow.rundir import read_run

    old = tmp_path / "old"
    shutil.copytree(reference, old)
    C = pd.read_parquet(old / schema.CONTACTS)
    assert set(schema.CONTACT_ENERGY_COLUMNS) <= set(C.columns)
    C.drop(columns=list(schema.CONTACT_ENERGY_COLUMNS)).to_parquet(old / schema.CONTACTS,
                                                                    index=False)  # fmt: skip
    kw = dict(windows=(2,), methods=("babic", "artoni"))
    new_prof = average(read_run(reference), **kw)
    old_prof = average(read_run(old), **kw)
    energy = [c for f in ENERGY_FIELDS for c in (f, f"{f}_se")]
    assert set(energy) <= set(new_prof.columns) and not set(energy) & set(old_prof.columns)
    pd.testing.assert_frame_equal(old_prof, new_prof.drop(columns=energy))
    export(old, "extxyz", tmp_path / "xyz")
    assert any((tmp_path / "xyz").iterdir())


def test_complete_run_directory_is_not_rerun(reference):
    before = (reference / schema.RUN_JSON).stat().st_mtime_ns
    runner.run(TINY, reference)
    assert (reference / schema.RUN_JSON).stat().st_mtime_ns == before
    with pytest.raises(ConfigError, match="another configuration"):
        runner.run(dict(TINY, seed=4), reference)


def test_a_run_of_an_earlier_granflow_matches_its_configuration(reference, tmp_path):
    """run.json of a granflow before a parameter was added (energy_ledger): the run had the
    default, so the same command finds it complete, and another value is another run."""
    old = tmp_path / "old"
    shutil.copytree(reference, old)
    meta = json.loads((old / schema.RUN_JSON).read_text())
    del meta["parameters"]["energy_ledger"]
    (old / schema.RUN_JSON).write_text(json.dumps(meta))
    before = (old / schema.RUN_JSON).stat().st_mtime_ns
    runner.run(TINY, old)
    assert (old / schema.RUN_JSON).stat().st_mtime_ns == before
    with pytest.raises(ConfigError, match="another configuration"):
        runner.run(dict(TINY, energy_ledger=False), old)


def test_a_run_without_the_energy_ledger_says_so(reference, tmp_path):
    """``energy_ledger = false``: the same particles as with it, run.json's ledger null and
    the timeseries without its columns (as the LAMMPS engine writes them), not zeros."""
    off = runner.run(dict(TINY, energy_ledger=False), tmp_path / "off")
    for name in (schema.PARTICLES, schema.CONTACTS):
        pd.testing.assert_frame_equal(pd.read_parquet(reference / name),
                                      pd.read_parquet(off / name))  # fmt: skip
    on_meta = json.loads((reference / schema.RUN_JSON).read_text())
    assert on_meta["energy_ledger"]["production"]["closes"]
    assert json.loads((off / schema.RUN_JSON).read_text())["energy_ledger"] is None
    ta = pd.read_parquet(reference / schema.TIMESERIES)
    tb = pd.read_parquet(off / schema.TIMESERIES)
    assert list(tb.columns) == list(TS_STATE_COLUMNS) and "diss_slip" in ta.columns
    pd.testing.assert_frame_equal(ta[list(TS_STATE_COLUMNS)], tb)


def assert_same_run(a, b):
    ta, tb = tables(a), tables(b)
    for name in ta:
        pd.testing.assert_frame_equal(ta[name], tb[name], check_exact=True)
    ma = json.loads((a / schema.RUN_JSON).read_text())
    mb = json.loads((b / schema.RUN_JSON).read_text())
    for key in ("snapshot_times", "steady_state", "steps", "production"):
        assert ma[key] == mb[key], key


def test_checkpoint_restart_is_bit_identical(reference, tmp_path, monkeypatch):
    out = tmp_path / "run"
    cfg = dict(TINY, checkpoint_interval_s=1e-9)  # checkpoint after every chunk
    original = runner._Runner.checkpoint
    calls = {"n": 0}

    def killing_checkpoint(self):
        original(self)
        calls["n"] += 1
        if self.phase == "production" and self.snap_done >= 2:
            raise KeyboardInterrupt  # as if killed right after this checkpoint

    monkeypatch.setattr(runner._Runner, "checkpoint", killing_checkpoint)
    with pytest.raises(KeyboardInterrupt):
        runner.run(cfg, out)
    meta_path = out / CHECKPOINT_DIR / "meta.json"
    assert not (out / schema.RUN_JSON).exists()
    # the checkpoint as a granflow before energy_ledger existed wrote it: it ran with the
    # default, and resumes under this granflow
    meta = json.loads(meta_path.read_text())
    del meta["config"]["energy_ledger"]
    meta_path.write_text(json.dumps(meta))
    monkeypatch.setattr(runner._Runner, "checkpoint", original)
    runner.run(cfg, out)  # the same command again: resumes
    assert_same_run(reference, out)


#: TINY with the preparation's law also in production: every stage has its own wall law
FILTERED = dict(TINY, production_wall="filtered", production_g_p=20.0)


@pytest.fixture(scope="module")
def filtered(tmp_path_factory):
    out = tmp_path_factory.mktemp("filtered") / "run"
    runner.run(FILTERED, out)
    return out


@pytest.mark.parametrize("stage", ["compress", "prep", "steady", "production"])
def test_a_checkpoint_of_any_stage_resumes_bit_identically(filtered, tmp_path, monkeypatch,
                                                           stage):  # fmt: skip
    """Killed right after the first checkpoint of a stage, the run resumes to the uninterrupted
    one bit for bit: the stage's wall law and its parameters are saved with the arrays (the
    parameter record), the stage and its bookkeeping in the protocol state."""
    out = tmp_path / "run"
    original = runner._Runner.checkpoint

    def killing_checkpoint(self):
        original(self)
        if self.phase == stage:
            raise KeyboardInterrupt

    monkeypatch.setattr(runner._Runner, "checkpoint", killing_checkpoint)
    with pytest.raises(KeyboardInterrupt):
        runner.run(dict(FILTERED, checkpoint_interval_s=1e-9), out)
    meta = json.loads((out / CHECKPOINT_DIR / "meta.json").read_text())
    assert meta["protocol"]["phase"] == stage
    monkeypatch.setattr(runner._Runner, "checkpoint", original)
    runner.run(dict(FILTERED, checkpoint_interval_s=1e-9), out)
    assert_same_run(filtered, out)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_two_threads_give_the_same_run(reference, tmp_path):
    out = tmp_path / "run2"
    runner.run(dict(TINY, threads=2), out)
    assert_same_run(reference, out)


def test_blow_up_stops_with_step_and_keeps_checkpoint(reference, tmp_path, monkeypatch, capsys):
    """A disk thrown at 1e4 d per time unit right after a checkpoint: the run stops with the
    step, the checkpoint (taken before the throw) is intact, and resuming from it completes
    the undisturbed run bit for bit."""
    out = tmp_path / "boom"
    cfg = dict(TINY, checkpoint_interval_s=1e-9)
    original = runner._Runner.checkpoint
    taken = []

    def throwing_checkpoint(self):
        original(self)
        taken.append(self.sim.step)
        if len(taken) == 3:
            self.sim.system.set_velocity(0, 1e4, 0.0)

    monkeypatch.setattr(runner._Runner, "checkpoint", throwing_checkpoint)
    with pytest.raises(BlowUpError, match=r"step \d+") as exc:
        runner.run(cfg, out)
    assert len(taken) == 3 and taken[2] < exc.value.step <= taken[2] + 5
    assert not (out / schema.RUN_JSON).exists()
    meta = json.loads((out / CHECKPOINT_DIR / "meta.json").read_text())
    with np.load(out / CHECKPOINT_DIR / meta["state"]) as z:
        assert int(z["ctr"]["step"][0]) == taken[2]
        assert np.isfinite(z["P"]).all() and np.abs(z["P"][:, DS.VX]).max() < 100
    monkeypatch.setattr(runner._Runner, "checkpoint", original)
    runner.run(cfg, out)  # resumes from the checkpoint before the throw
    assert_same_run(reference, out)
    bad = dict(TINY, init_velocity=60.0)
    sets = [f"{k}={v}" for k, v in bad.items()]
    assert main(["--out", str(tmp_path / "boom2"), "--set", *sets]) == 3
    assert "step" in capsys.readouterr().err


def test_cli_quick_run(tmp_path):
    out = tmp_path / "cli"
    sets = [f"{k}={v}" for k, v in TINY.items()]
    assert main(["--out", str(out), "--set", *sets]) == 0
    meta = json.loads((out / schema.RUN_JSON).read_text())
    assert meta["complete"] is True and meta["N"] == TINY["N"] and meta["seed"] == TINY["seed"]
    parts = pd.read_parquet(out / schema.PARTICLES)
    n_snap = meta["production"]["n_snapshots"]
    assert parts["snapshot"].nunique() == n_snap == len(meta["snapshot_times"]) > 0
    assert (parts.groupby("snapshot").size() == meta["n_particles"]).all()
    assert np.isfinite(parts[["x", "y", "vx", "vy"]].to_numpy()).all()
    ts = pd.read_parquet(out / schema.TIMESERIES)
    assert len(ts) > 0 and (ts["P_w"] > 0).any()


@pytest.mark.slow
def test_small_sheared_system_wall_settles_to_P0(tmp_path):
    """The pressure-controlled wall settles where the time-averaged P_w equals P0."""
    cfg = dict(
        N=150, L_x=12.0, V_top=3.0, seed=2, prep_g_p=20.0, prep_time=5.0, prep_max_time=80.0,
        steady_block=1.0, steady_min_time=0.5, steady_max_time=1.0, t_production=1.0,
        snapshot_interval=0.5, steady_tol_H=0.005, progress=False,
        steady_tol_power=0.5,  # 150 disks cannot resolve a drift at 1 % of the wall power
    )  # fmt: skip
    out = runner.run(cfg, tmp_path / "p0")
    meta = json.loads((out / schema.RUN_JSON).read_text())
    prep = meta["preparation"]["prep"]
    assert prep["criterion_met"]
    ts = pd.read_parquet(out / PREP_TIMESERIES)
    last = ts[(ts.t > prep["t_end"] - 4.0) & (ts.t <= prep["t_end"])]
    assert last.P_w.mean() == pytest.approx(1.0, abs=0.1)
    assert last.H.std() / last.H.mean() < 0.01


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_switching_thread_counts_chunk_by_chunk_gives_the_same_run(reference, tmp_path,
                                                                   monkeypatch):  # fmt: skip
    """The run loop may change the thread count between chunks (the governor falls back to 1
    thread on a busy core): here it alternates 2, 1, 2, ... and the run is bit-identical."""
    used = []

    class Alternating(runner.ThreadGovernor):
        def next_threads(self):
            return 1 + len(used) % 2

        def record(self, threads, steps, seconds):
            used.append(threads)
            super().record(threads, steps, seconds)

    monkeypatch.setattr(runner, "ThreadGovernor", Alternating)
    out = tmp_path / "alternating"
    runner.run(dict(TINY, threads=2), out)
    assert_same_run(reference, out)
    assert used[:4] == [1, 2, 1, 2] and len(used) > 4
    meta = json.loads((out / schema.RUN_JSON).read_text())
    assert meta["threads_last_session"]["configured"] == 2
    assert set(meta["threads_last_session"]["steps"]) == {"1", "2"}
    assert sum(meta["threads_last_session"]["steps"].values()) == meta["steps"]


@pytest.mark.slow
def test_filtered_production_wall_holds_P0_over_the_production(tmp_path):
    """production_wall = 'filtered': the steady stage and production move the wall with the
    preparation law and production_g_p (recorded in run.json), so the production mean of P_w
    is P0 up to the boundary terms (g/L_x) dH/T + tau dPbar/T: here a few percent, while the
    pressure of a short preparation left at the paper's wall may be off by tens of percent."""
    cfg = dict(
        N=150, L_x=12.0, V_top=3.0, seed=2, prep_g_p=20.0, prep_time=5.0, prep_max_time=80.0,
        steady_block=1.0, steady_min_time=0.5, steady_max_time=1.0, t_production=40.0,
        snapshot_interval=0.5, steady_tol_H=0.005, progress=False,
        production_wall="filtered", production_g_p=20.0,
        steady_tol_power=0.5,  # 150 disks cannot resolve a drift at 1 % of the wall power
    )  # fmt: skip
    out = runner.run(cfg, tmp_path / "filtered")
    meta = json.loads((out / schema.RUN_JSON).read_text())
    for stage in ("steady", "production"):
        rec = meta["preparation"][stage]
        assert rec["g_p"] == 20.0 and "Pbar" in rec["wall_law"]
    ts = pd.read_parquet(out / schema.TIMESERIES)
    T = ts.t.iloc[-1] - ts.t.iloc[0]
    boundary = 20.0 / 12.0 * abs(ts.H.iloc[-1] - ts.H.iloc[0]) / T
    assert abs(ts.P_w.mean() - 1.0) <= boundary + 0.05


def test_a_steady_stage_under_the_preparation_law_continues_its_window(tmp_path):
    """production_wall = 'filtered' with production_g_p = prep_g_p: the steady stage is the
    preparation's dynamics, its first test (after steady_min_time, shorter than the window)
    may use rows of the preparation; with another g it waits for a window of its own."""
    base = dict(TINY, production_wall="filtered", prep_g_p=20.0, steady_min_time=0.05,
                steady_block=0.05, steady_nblocks=4, steady_max_time=0.3,
                steady_tol_power=10.0, steady_tol_ke=10.0, steady_tol_P=1e9)  # fmt: skip
    same = runner.run({**base, "production_g_p": 20.0}, tmp_path / "same")
    other = runner.run({**base, "production_g_p": 30.0}, tmp_path / "other")
    stage = {}
    for name, out in (("same", same), ("other", other)):
        rec = json.loads((out / schema.RUN_JSON).read_text())["preparation"]["steady"]
        stage[name] = rec["t_end"] - rec["t_start"]
        assert rec["criterion_met"]  # tolerances wide open: the first test passes
    assert stage["same"] == pytest.approx(0.05, abs=1e-9)  # steady_min_time
    assert stage["other"] == pytest.approx(0.2, abs=1e-9)  # its own window, 4 x 0.05
