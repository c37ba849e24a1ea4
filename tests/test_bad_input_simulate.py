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
from granflow.dem import runner as R  # noqa: E402
from granflow.dem import simulation as S  # noqa: E402
from granflow.dem.checkpoint import CHECKPOINT_DIR  # noqa: E402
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
    original = R._Runner.checkpoint

    def killing_checkpoint(self):
        original(self)
        if self.phase == "production" and self.snap_done >= 2:
            raise KeyboardInterrupt

    R._Runner.checkpoint = killing_checkpoint
    try:
        with pytest.raises(KeyboardInterrupt):
            R.run(cfg, out)
    finally:
        R._Runner.checkpoint = original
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
    damage(out / CHECKPOINT_DIR)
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
    meta = out / CHECKPOINT_DIR / "meta.json"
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
    R.run(long, ref)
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


# ------------------------------------------------------------------ issue 27, part A
@pytest.mark.parametrize(
    "data,byte",
    [
        ("N: 100  # caf\u00e9\n".encode("latin-1"), "0xe9"),
        ("N: 100\n".encode("utf-16"), "0xff"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "0x89"),
        (b"N: 100\nL_x: 12\n\x80\n", "0x80"),
    ],
    ids=["latin-1", "utf-16", "binary", "bad-byte-line-3"],
)
def test_a_config_file_that_is_not_utf8_is_named(tmp_path, capsys, data, byte):
    path = tmp_path / "c.yaml"
    path.write_bytes(data)
    before = digest(path)
    out = tmp_path / "run"
    assert main([str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert_one_line_error(err, "c.yaml", "not UTF-8 text", byte, "expected a YAML text file")
    if byte == "0x80":
        assert "line 3" in err
    assert digest(path) == before and not out.exists()


@pytest.mark.parametrize(
    "meta,key",
    [
        ({"complete": "yes", "parameters": {}}, "complete"),
        ({"complete": 1, "parameters": {}}, "complete"),
        ({"parameters": {}}, "complete"),
        ({"complete": True, "parameters": [1, 2]}, "parameters"),
        ({"complete": True, "parameters": "N=100"}, "parameters"),
        ({"complete": True}, "parameters"),
        ({"complete": True, "parameters": None}, "parameters"),
        ({"complete": False, "parameters": {}}, "complete"),
    ],
    ids=["complete-str", "complete-int", "complete-missing", "parameters-list",
         "parameters-str", "parameters-missing", "parameters-null", "complete-false"],
)  # fmt: skip
def test_a_run_json_of_wrong_types_names_the_key(tmp_path, capsys, meta, key):
    out = tmp_path / "run"
    out.mkdir()
    (out / schema.RUN_JSON).write_text(json.dumps(meta))
    before = digest(out)
    rc, err = simulate(capsys, out)
    assert rc == 2
    assert_one_line_error(err, str(out / schema.RUN_JSON), f"key {key!r}", "expected")
    assert digest(out) == before


EXTREME = [
    ("dt", 1e-300, ["'dt'", "steps", "expected at most"]),
    ("dt", 1e-12, ["'dt'", "steps"]),
    ("H_init", 1e300, ["'H_init'", "in (0, 500000]"]),
    ("H_init", 6e5, ["'H_init'"]),
    ("L_x", 1e300, ["'L_x'", "[10, 1e+06]"]),
    ("L_x", 2e6, ["'L_x'"]),
    ("P0", 1e-300, ["'P0'", "'k_n'", "k_n / P0"]),
    ("P0", 1e300, ["'P0'", "k_n / P0"]),
    ("k_n", 1e-300, ["'k_n'"]),
    ("k_n", 5.0, ["'k_n'", "k_n / P0"]),
    ("k_t", 1e300, ["'k_t'", "[0, 1e+12]"]),
    ("gamma_t", 1e300, ["'gamma_t'"]),
    ("mu", 1e300, ["'mu'"]),
    ("g_p", 1e-300, ["'g_p'", "the wall would move"]),
    ("prep_g_p", 1e-300, ["'prep_g_p'"]),
    ("production_g_p", 1e-300, ["'production_g_p'"]),
    ("prep_compress_speed", 1e300, ["'prep_compress_speed'"]),
    ("init_velocity", 1e300, ["'init_velocity'", "a disk would move"]),
    ("init_spacing", 1e300, ["'init_spacing'"]),
    ("init_spacing", 200.0, ["'init_spacing'", "in (0, 100]"]),
    ("prep_filter_time", 1e-300, ["'prep_filter_time'", ">= dt"]),
    ("V_top", 5000.0, ["'V_top'", "0.1 d / dt"]),
    ("V_top", -5000.0, ["'V_top'", "absolute value"]),
    ("t_production", 1e300, ["'t_production'", "steps"]),
    ("prep_max_time", 1e300, ["'prep_max_time'", "steps"]),
    ("steady_max_time", 1e300, ["'steady_max_time'", "steps"]),
    ("steady_block", 1e300, ["'steady_block'", "steps"]),  # a stage runs at least one block
    ("P0", 1000.0, ["'P0'", "k_n / P0 = 100,"]),  # blows up in a small run
]


@pytest.mark.parametrize("name,value,fragments", EXTREME,
                         ids=[f"{n}={v:g}" for n, v, _ in EXTREME])  # fmt: skip
def test_an_extreme_value_is_refused_naming_the_parameter(tmp_path, capsys, name, value,
                                                          fragments):  # fmt: skip
    out = tmp_path / "run"
    sets = [s for s in SETS if s.split("=")[0] != name] + [f"{name}={value!r}"]
    rc = main(["--out", str(out), "--set", *sets])
    assert rc == 2
    assert_one_line_error(capsys.readouterr().err, *fragments)
    assert not out.exists()


def test_a_large_cell_of_the_largest_N_is_refused_by_its_height(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["--out", str(out), "--set", "N=10000000", "L_x=10", "progress=false"]) == 2
    assert_one_line_error(capsys.readouterr().err, "'N'", "'L_x'", "initial cell would be",
                          "expected at most 500000 d")  # fmt: skip
    assert not out.exists()


def test_many_timeseries_rows_are_in_the_memory_estimate(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GRANFLOW_MAX_MEMORY_MB", "2048")
    out = tmp_path / "run"
    sets = [s for s in SETS if not s.startswith(("timeseries_interval", "t_production"))]
    rc = main(["--out", str(out), "--set", *sets, "timeseries_interval=1e-4",
               "t_production=1e5"])  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    assert_one_line_error(err, "timeseries rows", "timeseries_interval = 0.0001", "needs about")
    assert not out.exists()


@pytest.mark.parametrize("H_init,N", [(0.5, 100), (2.0, 100), (10.0, 100), (20.0, 5000),
                                      (3.0, 10)])  # fmt: skip
def test_an_H_init_too_low_names_H_init(tmp_path, capsys, H_init, N):
    out = tmp_path / "run"
    sets = [s for s in SETS if not s.startswith("N=")]
    assert main(["--out", str(out), "--set", *sets, f"N={N}", f"H_init={H_init}"]) == 2
    err = capsys.readouterr().err
    assert_one_line_error(err, "parameter 'H_init' must be >=", f"N = {N} disks",
                          "init_spacing", f"got {H_init!r}")  # fmt: skip
    assert "parameter 'N'" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    "sets,key",
    [
        (["N=61", "N=62"], "N"),
        (["N=61", "N=61"], "N"),
        (["N=61", "L_x=12", " N=62"], "N"),
        (["V_top=1", "V_top=1.0"], "V_top"),
    ],
    ids=["different", "same-value", "spaces", "V_top"],
)
def test_a_set_key_given_twice_is_refused(tmp_path, capsys, sets, key):
    out = tmp_path / "run"
    assert main(["--out", str(out), "--set", *sets]) == 2
    assert_one_line_error(capsys.readouterr().err, f"--set: key {key!r} given twice",
                          "expected each key once")  # fmt: skip
    assert not out.exists()


def test_a_set_key_given_twice_in_two_set_options_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["--out", str(out), "--set", "N=61", "--set", "progress=false", "N=62"]) == 2
    assert_one_line_error(capsys.readouterr().err, "'N=61' and 'N=62'")
    assert not out.exists()


@pytest.mark.parametrize("checkpoint", [False, True], ids=["no-checkpoint", "checkpoint"])
def test_a_blow_up_says_the_truth_about_the_checkpoint(tmp_path, capsys, monkeypatch,
                                                       checkpoint):  # fmt: skip
    from granflow.dem.system import BlowUpError

    original = S.Simulation.advance

    def blowing(self, nsteps, ts_every=0):
        if self.step > 600:
            raise BlowUpError(f"DEM blow-up at step {self.step}: test", self.step)
        return original(self, nsteps, ts_every=ts_every)

    monkeypatch.setattr(S.Simulation, "advance", blowing)
    out = tmp_path / "run"
    extra = ["checkpoint_interval_s=1e-9"] if checkpoint else []
    rc, err = simulate(capsys, out, *extra)
    assert rc == 3
    if checkpoint:
        assert_one_line_error(err, "DEM blow-up at step", str(out / CHECKPOINT_DIR),
                              "is intact", "repeats the blow-up")  # fmt: skip
        assert (out / CHECKPOINT_DIR / "meta.json").exists()
    else:
        assert_one_line_error(err, "DEM blow-up at step", "no checkpoint had been written")
        assert "intact" not in err
        assert not out.exists()
