"""Outputs are never destructive nor half-written: a path that is not a regular file (a device,
a FIFO, a socket, also through a link) or a file path with a trailing '/' is refused; `simulate
--out` refuses a directory of someone else's files; a failure while writing (a full disk)
leaves nothing that looks like output; a lock keeps a second `simulate` out of a run directory
in use; `export --dt` takes only a sensible time step."""

import errno
import importlib
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from bad_input import assert_one_line_error, digest  # noqa: E402
from cg_synthetic import shear_run  # noqa: E402
from test_bad_input_simulate import SETS, TINY  # noqa: E402

from granflow import schema  # noqa: E402
from granflow._io import DirectoryLock  # noqa: E402
from granflow.cli import main  # noqa: E402
from granflow.dem import runner as R  # noqa: E402


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return shear_run(tmp_path_factory.mktemp("good"), n=60, L_x=8.0, H=8.0, n_snapshots=3,
                     contacts_per_snapshot=40)  # fmt: skip


@pytest.fixture
def short_tmp():
    """A short directory (a Unix socket path must be below 108 bytes)."""
    with tempfile.TemporaryDirectory(dir="/tmp") as d:
        yield Path(d)


def _fifo(d):
    os.mkfifo(d / "fifo")
    return d / "fifo"


def _socket(d):
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(d / "sock"))
    s.close()
    return d / "sock"


def _link_to_devnull(d):
    (d / "null").symlink_to("/dev/null")
    return d / "null"


def _link_to_fifo(d):
    (d / "l").symlink_to(_fifo(d))
    return d / "l"


SPECIAL = [(_fifo, "a FIFO"), (_socket, "a socket"), (_link_to_devnull, "a character device"),
           (_link_to_fifo, "a FIFO")]  # fmt: skip
SPECIAL_IDS = ["fifo", "socket", "link-to-dev-null", "link-to-fifo"]


def _kinds(d):
    return {p.name: (p.is_symlink(), p.is_fifo(), p.is_socket(), p.is_char_device())
            for p in d.iterdir()}  # fmt: skip


@pytest.mark.parametrize("make,kind", SPECIAL, ids=SPECIAL_IDS)
@pytest.mark.parametrize("command", ["average", "layering"])
def test_a_special_file_as_out_is_refused(run_dir, short_tmp, capsys, make, kind, command):
    out = make(short_tmp)
    before, kinds = digest(run_dir), _kinds(short_tmp)
    assert main([command, str(run_dir), "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, "--out", str(out), kind, "not a regular file")
    assert digest(run_dir) == before and _kinds(short_tmp) == kinds


@pytest.mark.parametrize("make,kind", SPECIAL, ids=SPECIAL_IDS)
def test_a_special_file_as_an_out_directory_is_refused(run_dir, short_tmp, capsys, make, kind):
    out = make(short_tmp)
    kinds = _kinds(short_tmp)
    assert main(["export", str(run_dir), "--format", "vtk", "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, "--out", kind, "expected a directory")
    rc = main(["simulate", "--out", str(out), "--set", *SETS])
    assert rc == 2
    assert_one_line_error(capsys.readouterr().err, "--out", kind, "expected a directory")
    assert _kinds(short_tmp) == kinds


@pytest.mark.parametrize("command", ["average", "layering", "simulate"])
def test_a_path_below_a_fifo_names_the_fifo(run_dir, short_tmp, capsys, command):
    out = _fifo(short_tmp) / "x"
    argv = ["simulate", "--out", str(out), "--set", *SETS] if command == "simulate" else [
        command, str(run_dir), "--out", str(out)]  # fmt: skip
    assert main(argv) == 2
    assert_one_line_error(capsys.readouterr().err, "is a FIFO (named pipe), expected a directory")


def test_dev_null_itself_is_refused(run_dir, capsys):
    for command in ("average", "layering"):
        assert main([command, str(run_dir), "--out", "/dev/null"]) == 2
        assert_one_line_error(capsys.readouterr().err, "'/dev/null' is a character device")
    assert Path("/dev/null").is_char_device()


@pytest.mark.parametrize(
    "name", ["newdir/", "newdir//", "a/b/", "existing.parquet/", "newdir/.", "x.parquet/.."]
)
@pytest.mark.parametrize("command", ["average", "layering"])
def test_a_file_path_with_a_trailing_slash_is_refused(run_dir, tmp_path, capsys, monkeypatch,
                                                      name, command):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    (tmp_path / "existing.parquet").write_bytes(b"mine")
    before = digest(tmp_path)
    assert main([command, str(run_dir), "--out", name]) == 2
    err = capsys.readouterr().err
    assert "is a file" in err or "ends with '" in err, err
    assert_one_line_error(err, "--out", name)
    assert digest(tmp_path) == before


# ----------------------------------------------------------------- simulate into a foreign dir
def _user_files(d):
    (d / "notes.txt").write_text("mine")
    (d / "data.csv").write_text("1,2\n")


def _user_subdir(d):
    (d / "thesis").mkdir()
    (d / "thesis" / "ch1.tex").write_text("x")


def _hidden_file(d):
    (d / ".bashrc").write_text("x")


def _checkpoint_as_file(d):
    (d / "checkpoint").write_text("not granflow's")


@pytest.mark.parametrize("fill,name", [(_user_files, "data.csv"), (_user_subdir, "thesis"),
                                       (_hidden_file, ".bashrc"),
                                       (_checkpoint_as_file, "checkpoint")],
                         ids=["files", "subdir", "hidden", "checkpoint-file"])  # fmt: skip
def test_simulate_refuses_a_directory_of_other_files(tmp_path, capsys, fill, name):
    out = tmp_path / "mine"
    out.mkdir()
    fill(out)
    before = digest(out)
    assert main(["simulate", "--out", str(out), "--set", *SETS]) == 2
    assert_one_line_error(capsys.readouterr().err, str(out), repr(name), "no run.json",
                          "checkpoint/", "expected a new or empty directory")  # fmt: skip
    assert digest(out) == before


def test_simulate_accepts_an_empty_directory_and_its_own_leftovers(tmp_path):
    from granflow.config import make_config
    from granflow.dem.outdir import existing_run

    cfg = make_config(TINY)
    out = tmp_path / "run"
    out.mkdir()
    assert existing_run(out, cfg) is False
    (out / "timeseries_preparation.parquet").write_bytes(b"")  # a job killed after its run
    (out / ".particles.parquet.abc.tmp").write_bytes(b"")  # a write killed before its rename
    (out / "checkpoint").mkdir()
    assert existing_run(out, cfg) is False


# ----------------------------------------------------------------- a failure while writing
def _full_disk_on_call(monkeypatch, name, n):
    """Make the n-th call of the runner's writer ``name`` raise ENOSPC."""
    original = getattr(R, name)
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == n:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return original(*args, **kwargs)

    monkeypatch.setattr(R, name, failing)


@pytest.mark.parametrize("writer,n", [("_concat_parquet", 1), ("_concat_parquet", 2),
                                      ("write_parquet_atomic", 1), ("write_parquet_atomic", 2),
                                      ("write_json_atomic", 1)],
                         ids=["particles", "contacts", "timeseries", "prep-timeseries",
                              "run.json"])  # fmt: skip
@pytest.mark.parametrize("checkpoints", [False, True], ids=["no-checkpoint", "checkpoints"])
def test_a_full_disk_while_simulate_writes_leaves_no_output(tmp_path, capsys, monkeypatch,
                                                            writer, n, checkpoints):  # fmt: skip
    _full_disk_on_call(monkeypatch, writer, n)
    out = tmp_path / "run"
    extra = ["checkpoint_interval_s=1e-9"] if checkpoints else []
    assert main(["simulate", "--out", str(out), "--set", *SETS, *extra]) == 1
    err = capsys.readouterr().err
    assert_one_line_error(err, "No space left on device")
    left = sorted(p.name for p in out.iterdir()) if out.exists() else []
    # nothing that looks like output; the checkpoint to continue from, if one was written
    assert left == (["checkpoint"] if checkpoints else []), left
    if checkpoints:
        monkeypatch.undo()
        assert main(["simulate", "--out", str(out), "--set", *SETS, *extra]) == 0
        assert sorted(p.name for p in out.iterdir()) == sorted(
            [schema.RUN_JSON, schema.PARTICLES, schema.CONTACTS, schema.TIMESERIES,
             "timeseries_preparation.parquet"])  # fmt: skip


def test_a_completed_run_leaves_no_checkpoint_nor_lock(tmp_path):
    out = tmp_path / "run"
    R.run(dict(TINY, checkpoint_interval_s=1e-9), out)
    assert not (out / "checkpoint").exists()
    assert not (out / DirectoryLock.NAME).exists()


@pytest.mark.parametrize("fmt", ["extxyz", "vtk", "lammps"])
@pytest.mark.parametrize("existing", [False, True], ids=["new-out", "existing-out"])
@pytest.mark.parametrize("n", [1, 2], ids=["first-file", "second-file"])
def test_a_failure_while_export_writes_leaves_out_as_it_was(
    run_dir, tmp_path, capsys, monkeypatch, fmt, existing, n
):
    E = importlib.import_module("granflow.io.export")

    out = tmp_path / "out"
    if existing:
        out.mkdir()
        (out / "particles.extxyz").write_text("an earlier export")
    before_out, before_run = digest(out), digest(run_dir)
    original, calls = E._write, []

    def failing(path, text):
        calls.append(path)
        if len(calls) == n:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        original(path, text)

    monkeypatch.setattr(E, "_write", failing)
    rc = main(["export", str(run_dir), "--format", fmt, "--out", str(out), "--dt", "0.25"])
    err = capsys.readouterr().err
    assert rc in (1, 2)
    assert_one_line_error(err)
    assert digest(out) == before_out and digest(run_dir) == before_run
    assert sorted(p.name for p in tmp_path.iterdir()) == (["out"] if existing else [])


def test_export_into_an_existing_directory_replaces_only_its_files(run_dir, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("mine")
    (out / "particles.extxyz").write_text("an earlier export")
    assert main(["export", str(run_dir), "--format", "extxyz", "--out", str(out)]) == 0
    assert (out / "mine.txt").read_text() == "mine"
    assert "Lattice=" in (out / "particles.extxyz").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_export_over_a_directory_of_an_output_name_moves_nothing(run_dir, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "contacts.dump").mkdir()  # the second file of the extxyz export
    before = digest(out)
    assert main(["export", str(run_dir), "--format", "extxyz", "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, "contacts.dump", "is a directory",
                          "cannot replace it")  # fmt: skip
    assert digest(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


# ----------------------------------------------------------------- export --dt
@pytest.mark.parametrize("dt", ["0", "-1", "nan", "inf", "-inf", "1e-300", "1e300", "1e-16",
                                "2e6", "abc", ""])  # fmt: skip
def test_export_dt_outside_its_bounds_is_refused(run_dir, tmp_path, capsys, dt):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["export", str(run_dir), "--format", "lammps", "--out", str(out), f"--dt={dt}"])
    assert exc.value.code == 2
    assert_one_line_error(capsys.readouterr().err, "argument --dt", "expected a time step in",
                          "1e-15", "1e+06", repr(dt))  # fmt: skip
    assert not out.exists()


@pytest.mark.parametrize("value", [0, -1.0, 1e-300, 1e300, "0.1", True])
def test_a_run_json_dt_outside_the_bounds_is_named(run_dir, tmp_path, capsys, value):
    import json
    import shutil

    run = shutil.copytree(run_dir, tmp_path / "run")
    meta = json.loads((run / schema.RUN_JSON).read_text())
    (run / schema.RUN_JSON).write_text(json.dumps(dict(meta, dt=value)))
    before = digest(run)
    out = tmp_path / "out"
    assert main(["export", str(run), "--format", "lammps", "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, "run.json", "key 'dt'", "expected a time step")
    assert digest(run) == before and not out.exists()


def test_the_time_step_bounds_are_shared():
    from granflow.config import TIME_STEP_BOUNDS, ConfigError, check_time_step

    lo, hi = TIME_STEP_BOUNDS
    assert check_time_step(lo) == lo and check_time_step(hi) == hi
    assert check_time_step("1e-4") == 1e-4
    for bad in (lo / 2, hi * 2, float("nan"), None, False, "x"):
        with pytest.raises(ConfigError, match="--dt"):
            check_time_step(bad)


# ----------------------------------------------------------------- the lock
def test_a_run_directory_in_use_is_refused_in_process(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    with DirectoryLock(out):
        before = digest(out)
        assert main(["simulate", "--out", str(out), "--set", *SETS]) == 2
        assert_one_line_error(capsys.readouterr().err, str(out), "is in use",
                              f"pid {os.getpid()}", "another process")  # fmt: skip
        assert digest(out) == before
    assert not (out / DirectoryLock.NAME).exists()
    with DirectoryLock(out):  # released: it can be taken again
        pass


def test_a_lock_name_taken_by_a_directory_is_named(tmp_path, capsys):
    out = tmp_path / "run"
    (out / DirectoryLock.NAME).mkdir(parents=True)
    before = digest(out)
    assert main(["simulate", "--out", str(out), "--set", *SETS]) == 2
    assert_one_line_error(capsys.readouterr().err, "cannot open its lock file", DirectoryLock.NAME)
    assert digest(out) == before


def test_a_stale_lock_file_of_a_killed_process_does_not_block(tmp_path, capsys):
    """A lock file left by a process killed with SIGKILL holds no flock: the run goes on."""
    out = tmp_path / "run"
    out.mkdir()
    (out / DirectoryLock.NAME).write_text("99999\n")
    assert main(["simulate", "--out", str(out), "--set", *SETS]) == 0
    assert not (out / DirectoryLock.NAME).exists() and (out / schema.RUN_JSON).exists()


@pytest.mark.slow
def test_two_simulate_into_one_directory(tmp_path):
    """The second of two concurrent `granflow simulate` fails at once naming the directory; the
    first completes, with neither checkpoint nor lock left."""
    out = tmp_path / "run"
    sets = [f"{k}={v}" for k, v in dict(TINY, t_production=100.0, snapshot_interval=2.0,
                                         checkpoint_interval_s=0.2).items()]  # fmt: skip
    cmd = [sys.executable, "-m", "granflow.cli", "simulate", "--out", str(out), "--set", *sets]
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while not (out / DirectoryLock.NAME).exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert first.poll() is None, first.communicate()
    t0 = time.monotonic()
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert second.returncode == 2, second.stderr
    assert time.monotonic() - t0 < 60  # at once: without starting the run
    assert_one_line_error(second.stderr, str(out), "is in use", f"pid {first.pid}")
    _, err = first.communicate(timeout=600)
    assert first.returncode == 0, err
    assert not (out / "checkpoint").exists() and not (out / DirectoryLock.NAME).exists()
    assert (out / schema.RUN_JSON).exists()
