"""`granflow simulate` refuses bad input with exit code 2 and one line naming what is wrong,
before any work, and leaves an existing output untouched; SIGINT ends with one line and a
checkpoint the same command resumes; a clamped thread count is said in the log and run.json."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from bad_input import assert_one_line_error, digest  # noqa: E402

from granflow import schema  # noqa: E402
from granflow.dem import simulation as S  # noqa: E402
from granflow.dem.cli import main  # noqa: E402

TINY = dict(
    N=100, L_x=12.0, V_top=2.0, seed=3, t_production=0.3, snapshot_interval=0.05,
    timeseries_interval=0.01, prep_time=0.1, prep_max_time=0.2, steady_min_time=0.05,
    steady_max_time=0.1, steady_block=0.05, steady_nblocks=3, progress=False,
)  # fmt: skip
SETS = [f"{k}={v}" for k, v in TINY.items()]


def simulate(capsys, out, *extra):
    rc = main(["--out", str(out), "--set", *SETS, *extra])
    return rc, capsys.readouterr().err


def read_only_dir(tmp_path) -> Path:
    """A directory this process cannot write in: a chmod 0o555 one, or (as root, who may write
    anywhere) /sys, read-only for everyone; skip if neither is."""
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    for cand in (d, Path("/sys")):
        try:
            with open(cand / ".granflow-probe", "w"):
                pass
            os.unlink(cand / ".granflow-probe")
        except OSError:
            return cand
    pytest.skip("no read-only directory available")


@pytest.mark.parametrize(
    "make_out,fragments",
    [
        (
            lambda t: (t / "file").write_text("mine") and t / "file",
            ["file", "existing file", "expected a directory"],
        ),
        (lambda t: "", ["--out is empty", "expected a path"]),
        (lambda t: "   ", ["--out is empty"]),
        (lambda t: read_only_dir(t) / "run", ["cannot write", "expected a writable location"]),
    ],
    ids=["existing-file", "empty", "blank", "read-only"],
)
def test_bad_out_is_refused_before_work(tmp_path, capsys, make_out, fragments):
    out = make_out(tmp_path)
    before = digest(tmp_path)
    rc, err = simulate(capsys, out)
    assert rc == 2
    assert_one_line_error(err, *fragments)
    assert digest(tmp_path) == before


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A run directory holding a checkpoint (the run killed right after one)."""
    out = tmp_path_factory.mktemp("ck") / "run"
    cfg = dict(TINY, checkpoint_interval_s=1e-9)
    original = S._Runner.checkpoint

    def killing_checkpoint(self):
        original(self)
        if self.phase == "production" and self.snap_done >= 2:
            raise KeyboardInterrupt

    S._Runner.checkpoint = killing_checkpoint
    try:
        with pytest.raises(KeyboardInterrupt):
            S.run(cfg, out)
    finally:
        S._Runner.checkpoint = original
    return out, cfg


def _copy(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


def _break_meta(ck):
    (ck / "meta.json").write_text('{"config": {"N": 1')


def _meta_without_keys(ck):
    (ck / "meta.json").write_text('{"config": {}}')


def _drop_state(ck):
    name = json.loads((ck / "meta.json").read_text())["state"]
    (ck / name).unlink()


def _corrupt_state(ck):
    name = json.loads((ck / "meta.json").read_text())["state"]
    (ck / name).write_bytes(b"not a zip file")


def _state_without_arrays(ck):
    name = json.loads((ck / "meta.json").read_text())["state"]
    with np.load(ck / name) as z:
        d = {k: z[k] for k in ("kind", "ts_prep", "ts_prod")}
    with open(ck / name, "wb") as fh:
        np.savez(fh, **d)


def _drop_chunk(ck):
    name = json.loads((ck / "meta.json").read_text())["chunks"][0][1]
    (ck / name).unlink()


@pytest.mark.parametrize(
    "damage,fragments",
    [
        (_break_meta, ["meta.json", "not readable as JSON", "delete"]),
        (_meta_without_keys, ["meta.json", "missing", "'state'"]),
        (_drop_state, ["state_", ".npz", "missing"]),
        (_corrupt_state, ["state_", "not readable"]),
        (_state_without_arrays, ["state_", "can continue", "state lacks"]),
        (_drop_chunk, ["contacts_00000.parquet", "missing"]),
    ],
    ids=[
        "meta-not-json",
        "meta-keys",
        "state-missing",
        "state-corrupt",
        "state-arrays",
        "chunk-missing",
    ],  # fmt: skip
)
def test_damaged_checkpoint_is_refused_naming_the_file(interrupted, tmp_path, capsys, damage,
                                                       fragments):  # fmt: skip
    src, cfg = interrupted
    out = _copy(src, tmp_path / "run")
    damage(out / S.CHECKPOINT_DIR)
    before = digest(out)
    rc = main(["--out", str(out), "--set", *[f"{k}={v}" for k, v in cfg.items()]])
    err = capsys.readouterr().err
    assert rc == 2
    assert_one_line_error(err, *fragments)
    assert digest(out) == before


@pytest.mark.parametrize("text", ["{not json", "", "[1, 2]"])
def test_run_json_not_json_names_the_file(tmp_path, capsys, text):
    out = tmp_path / "run"
    out.mkdir()
    (out / schema.RUN_JSON).write_text(text)
    before = digest(out)
    rc, err = simulate(capsys, out)
    assert rc == 2
    assert_one_line_error(err, str(out / schema.RUN_JSON))
    assert digest(out) == before


def test_the_advertised_maximum_N_is_refused_by_its_memory_estimate(tmp_path, capsys,
                                                                    monkeypatch):  # fmt: skip
    """N = 10^7 (the top of N's range) needs ~14 GiB; with 4 GiB available it is refused before
    anything is allocated or written."""
    monkeypatch.setenv("GRANFLOW_MAX_MEMORY_MB", "4096")
    out = tmp_path / "big"
    rc = main(["--out", str(out), "--set", "N=10000000", "progress=false"])
    err = capsys.readouterr().err
    assert rc == 2
    assert_one_line_error(err, "N = 10000000", "needs about", "GiB", "4 GiB available",
                          "GRANFLOW_MAX_MEMORY_MB")  # fmt: skip
    assert not out.exists()


def test_memory_estimate_grows_with_N_and_the_snapshots():
    from granflow.config import make_config, run_memory_estimate

    sizes = [sum(run_memory_estimate(make_config({"N": n})).values())
             for n in (3000, 30_000, 300_000, 10_000_000)]  # fmt: skip
    assert sizes == sorted(sizes)
    assert 0.3 * 2**30 < sizes[0] < 2**30  # measured: 309-316 MiB for the paper-size run
    assert sizes[-1] > 10 * 2**30


def test_bad_memory_limit_variable_is_named(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GRANFLOW_MAX_MEMORY_MB", "lots")
    rc, err = simulate(capsys, tmp_path / "run")
    assert rc == 2
    assert_one_line_error(err, "GRANFLOW_MAX_MEMORY_MB", "'lots'", "expected a number")
    assert not (tmp_path / "run").exists()


def test_clamped_thread_count_is_said_in_the_log_and_run_json(tmp_path, capsys):
    out = tmp_path / "run"
    rc, err = simulate(capsys, out, "threads=1000")
    assert rc == 0
    limit = numba.config.NUMBA_NUM_THREADS
    assert f"threads = 1000 but numba has {limit}" in err
    meta = json.loads((out / schema.RUN_JSON).read_text())
    th = meta["threads_last_session"]
    assert th["requested"] == 1000 and th["numba_num_threads"] == limit
    assert th["configured"] == min(1000, limit)


@pytest.mark.slow
def test_sigint_ends_with_one_line_and_a_checkpoint_the_same_command_resumes(tmp_path):
    out = tmp_path / "run"
    # Long enough (about 3 s here) that even a fast machine with a warm numba cache is still
    # running when the first checkpoint (0.2 s of wall clock) is written.
    long = dict(TINY, t_production=30.0, snapshot_interval=1.0)
    sets = [f"{k}={v}" for k, v in dict(long, checkpoint_interval_s=0.2).items()]
    cmd = [sys.executable, "-m", "granflow.cli", "simulate", "--out", str(out), "--set", *sets]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    meta = out / S.CHECKPOINT_DIR / "meta.json"
    deadline = time.monotonic() + 240
    while not meta.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "run ended before its first checkpoint"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert_one_line_error(stderr, "interrupted by SIGINT at step", "checkpoint written to",
                          "run the same command again")  # fmt: skip
    assert len([ln for ln in stderr.splitlines() if "interrupted" in ln]) == 1
    step = int(stderr.split("at step ")[1].split(";")[0])
    state = json.loads(meta.read_text())["state"]
    assert state == f"state_{step:012d}.npz"  # the checkpoint is of the moment it stopped
    assert not (out / schema.RUN_JSON).exists()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    ref = tmp_path / "ref"
    S.run(long, ref)
    for name in (schema.PARTICLES, schema.CONTACTS, schema.TIMESERIES):
        import pandas as pd

        a, b = pd.read_parquet(out / name), pd.read_parquet(ref / name)
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert np.isfinite(json.loads((out / schema.RUN_JSON).read_text())["steps"])


@pytest.mark.parametrize(
    "text,fragments",
    [
        ("N: 100\nL_x: 12\nN: 200\n", ["c.yaml", "line 3", "key 'N' given twice",
                                       "first on line 1"]),
        ("N: [100\n", ["c.yaml", "line 2", "not valid YAML"]),
        ("N: 100\n  L_x: 12\n", ["c.yaml", "line 2", "not valid YAML"]),
        ("- 1\n", ["c.yaml", "must hold a mapping"]),
        (None, ["c.yaml", "cannot read config file", "No such file"]),
    ],
    ids=["duplicate-key", "unclosed-list", "bad-indent", "not-a-mapping", "missing"],
)  # fmt: skip
def test_bad_config_file_names_file_and_line(tmp_path, capsys, text, fragments):
    path = tmp_path / "c.yaml"
    if text is not None:
        path.write_text(text)
    out = tmp_path / "run"
    rc = main([str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert_one_line_error(err, *fragments)
    assert not out.exists()


@pytest.mark.parametrize(
    "sets,fragments",
    [
        (["N"], ["--set expects KEY=VALUE, got 'N'"]),
        (["N="], ["parameter 'N' must be an integer", "got null"]),
        (["seed=1e30"], ["parameter 'seed' must be an integer in [0,"]),
        (["V_top=.nan"], ["parameter 'V_top' must be a number in [-10000, 10000]", "nan"]),
    ],
    ids=["no-equals", "empty-value", "seed-too-large", "V_top-nan"],
)
def test_bad_set_is_refused(tmp_path, capsys, sets, fragments):
    out = tmp_path / "run"
    rc = main(["--out", str(out), "--set", *sets])
    assert rc == 2
    assert_one_line_error(capsys.readouterr().err, *fragments)
    assert not out.exists()
