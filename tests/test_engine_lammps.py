"""``granflow simulate --engine lammps`` (granflow.engines.lammps, issue 26): the input's
parameters parsed back against the config, the data file against granflow's initial state,
the errors (the missing extra, gamma_t); with LAMMPS installed (the ``lammps`` extra) a tiny run
with 1 and 2 MPI ranks through the import and ``granflow average``, and a run killed by SIGTERM
that continues from its newest restart."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granflow import schema
from granflow.cli import main
from granflow.config import ConfigError, make_config
from granflow.dem.setup import initial_state
from granflow.engines import lammps as E

REPO = Path(__file__).resolve().parents[1]
#: a tiny cell: 60 disks, every stage a few blocks of 0.5 time units (seconds of LAMMPS)
TINY = dict(progress=False, L_x=10, N=60, g_p=1000, init_fill=1.0, init_spacing=1.2,
            init_velocity=0.1, prep_compress_speed=10, prep_g_p=30, prep_time=1, prep_max_time=4,
            steady_min_time=0.5, steady_max_time=1, steady_block=0.5, steady_nblocks=3,
            t_production=1, snapshot_interval=0.25, V_top=2, seed=3)  # fmt: skip


def _have_lammps() -> bool:
    try:
        E.find_lammps()
    except E.LammpsMissing:
        return False
    return True


needs_lammps = pytest.mark.skipif(
    not _have_lammps(), reason="LAMMPS not installed (pip install -e '.[lammps]')"
)


def _sets(**extra) -> list[str]:
    return ["--set", *(f"{k}={v}" for k, v in {**TINY, **extra}.items())]


def test_input_parameters_are_the_config():
    cfg = make_config(dict(TINY, k_n=2e5, e_n=0.7, mu=0.3, dt=5e-5, V_top=-3.5, P0=2.0))
    text = E.input_script(cfg)
    var = dict(re.findall(r"^variable\s+(\w+) equal (\S+)$", text, re.M))
    assert {k: float(var[k]) for k in E.input_parameters(cfg)} == {
        "Lx": 10.0, "kn": 2e5, "kt": 2e5 * 2 / 7, "en": 0.7, "mu": 0.3, "dt": 5e-5,
        "Vtop": -3.5, "P0": 2.0, "skin": cfg["skin"],
        "nts": round(cfg["timeseries_interval"] / 5e-5),
        "nsnap": round(cfg["snapshot_interval"] / 5e-5),
    }  # fmt: skip
    pair = " ".join(re.search(r"^pair_coeff(.*?)$\n(.*?)$", text, re.M).groups())
    assert re.sub(r"[\s&]+", " ", pair).split() == [
        "*", "*", "hooke", "${kn}", "${en}", "tangential", "linear_history", "${kt}", "0.0",
        "${mu}", "damping", "coeff_restitution",
    ]  # fmt: skip
    assert "fix             frz walls freeze" in text
    assert "nve/sphere disc" in text
    assert f"density/disc {4 / np.pi!r}" in text


def test_data_file_is_granflows_initial_state(tmp_path):
    cfg = make_config(TINY)
    init = initial_state(cfg)
    box = E.write_data(init, cfg["L_x"], tmp_path / "start.data")
    lines = (tmp_path / "start.data").read_text().splitlines()
    n = len(init["x"])
    assert box["atoms"] == n and f"{n} atoms" in lines
    i = lines.index("Atoms # sphere") + 2
    atoms = np.array([ln.split() for ln in lines[i : i + n]], float)
    assert np.array_equal(atoms[:, 1], [E.TYPES[int(k)] for k in init["kind"]])
    assert np.array_equal(atoms[:, 2], 2 * init["radius"])
    assert np.array_equal(atoms[:, 4], init["x"]) and np.array_equal(atoms[:, 5], init["y"])
    j = lines.index("Velocities") + 2
    vel = np.array([ln.split() for ln in lines[j : j + n]], float)
    assert np.array_equal(vel[:, 1], init["vx"]) and np.array_equal(vel[:, 6], init["omega"])


def test_missing_extra_is_named(monkeypatch, tmp_path, capsys):
    import importlib.util

    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    with pytest.raises(E.LammpsMissing, match=re.escape("pip install -e '.[lammps]'")):
        E.find_lammps()
    rc = main(["simulate", "--engine", "lammps", "--out", str(tmp_path / "run"), *_sets()])
    err = capsys.readouterr().err
    assert rc == 2 and "pip install -e '.[lammps]'" in err and "\n" not in err.strip()
    assert not (tmp_path / "run").exists()


def test_missing_extra_in_the_workflow(tmp_path):
    """`engine: lammps` without LAMMPS: the workflow refuses the config before any job."""
    stub = tmp_path / "stub" / "lammps"  # a `lammps` package without its lmp executable
    stub.mkdir(parents=True)
    (stub / "__init__.py").write_text("")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path / "stub"), str(REPO)]))
    proc = subprocess.run(
        [sys.executable, "-m", "snakemake", "-n", "--configfile", "workflow/config/quick.yaml",
         "--config", "engine=lammps", f"results={tmp_path / 'results'}"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode != 0
    assert "engine: lammps" in proc.stderr + proc.stdout
    assert "pip install -e '.[lammps]'" in proc.stderr + proc.stdout


def test_gamma_t_is_refused(tmp_path, capsys):
    with pytest.raises(ConfigError, match="gamma_t"):
        E.check_config(make_config(dict(TINY, gamma_t=1.0)))


def test_ranks_needs_the_lammps_engine(tmp_path, capsys):
    rc = main(["simulate", "--ranks", "2", "--out", str(tmp_path / "run"), *_sets()])
    assert rc == 2 and "--engine lammps" in capsys.readouterr().err


def _check_run(run: Path, ranks: int):
    meta = json.loads((run / schema.RUN_JSON).read_text())
    assert meta["complete"] and meta["engine"]["name"] == "lammps"
    assert meta["engine"]["ranks"] == ranks
    assert meta["N"] == TINY["N"] and meta["L_x"] == TINY["L_x"]
    assert meta["parameters"]["V_top"] == TINY["V_top"]
    assert list(meta["preparation"])[1:] == ["compress", "prep", "steady", "production"]
    ts = pd.read_parquet(run / schema.TIMESERIES)
    assert len(ts) == round(TINY["t_production"] / 0.01)
    assert ts.P_w.mean() > 0 and np.all(np.diff(ts.t) > 0)
    # granflow's wall law, explicit Euler: <P_w> - P0 = g_p dH / (L_x T) over the production
    # (up to one step at each end: the wall moves with the force of the step before)
    T = ts.t.iloc[-1] - ts.t.iloc[0]
    dH = ts.H.iloc[-1] - ts.H.iloc[0]
    assert ts.P_w.iloc[1:].mean() - 1.0 == pytest.approx(TINY["g_p"] * dH / (TINY["L_x"] * T),
                                                       abs=5e-3)  # fmt: skip
    parts = pd.read_parquet(run / schema.PARTICLES)
    nsnap = round(TINY["t_production"] / TINY["snapshot_interval"])
    assert parts.snapshot.nunique() == nsnap == meta["production"]["n_snapshots"]
    t0 = meta["production"]["t_start"]
    assert np.allclose(sorted(parts.t.unique()), t0 + TINY["snapshot_interval"]
                       * np.arange(1, nsnap + 1))  # fmt: skip
    assert (run / E.KEPT_DIR / E.INPUT).is_file()
    assert not (run / "checkpoint").exists()
    return meta


@needs_lammps
@pytest.mark.parametrize("ranks", [1, 2])
def test_tiny_run_imports_and_averages(tmp_path, ranks):
    run = tmp_path / "run"
    assert main(["simulate", "--engine", "lammps", "--ranks", str(ranks), "--out", str(run),
                 *_sets()]) == 0  # fmt: skip
    _check_run(run, ranks)
    prof = tmp_path / "profiles.parquet"
    assert main(["average", str(run), "--window", "1", "--method", "artoni", "--out",
                 str(prof)]) == 0  # fmt: skip
    p = pd.read_parquet(prof)
    assert len(p) and np.isfinite(p["nu"]).any()
    # complete: the same command does nothing
    assert main(["simulate", "--engine", "lammps", "--ranks", str(ranks), "--out", str(run),
                 *_sets()]) == 0  # fmt: skip


@needs_lammps
def test_killed_run_continues_from_its_restart(tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "granflow.cli", "simulate", "--engine", "lammps", "--out",
           str(run), *_sets(t_production=2)]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    state = run / "checkpoint" / E.STATE
    deadline = time.monotonic() + 120
    done = 0
    while time.monotonic() < deadline and proc.poll() is None:
        if state.is_file():
            done = len(json.loads(state.read_text())["segments"])
            if done >= 3:
                break
        time.sleep(0.05)
    assert proc.poll() is None and done >= 3, "the run ended before it could be killed"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    kept = json.loads(state.read_text())["segments"]
    assert len(kept) >= 3 and not (run / schema.RUN_JSON).exists()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((run / schema.RUN_JSON).read_text())
    assert meta["engine"]["segments"] > len(kept)
    assert meta["wall_seconds_last_session"] < meta["engine"]["lammps_seconds"]  # 2 sessions
    # the continuation started from the restart of the last kept segment
    log = (run / E.KEPT_DIR / f"seg{len(kept):05d}.log").read_text()
    assert f"read_restart {kept[-1]}.restart" in log


def test_failed_lammps_is_one_line_and_keeps_the_work(tmp_path, capsys):
    """A LAMMPS process that fails (here `false` in place of lmp, as the user's own
    executable): exit code 3, one line naming the stretch and its log; the work directory
    stays to continue from."""
    run = tmp_path / "run"
    false = shutil.which("false")
    rc = main(["simulate", "--engine", "lammps", "--lmp", false, "--out", str(run), *_sets()])
    err = capsys.readouterr().err.strip()
    assert rc == 3 and "\n" not in err
    assert "LAMMPS stretch seg00000 failed (exit code 1)" in err and "seg00000.log" in err
    assert (run / "checkpoint" / E.STATE).is_file() and not (run / schema.RUN_JSON).exists()


def test_launcher_is_split_with_the_rank_count():
    assert E.launcher_command("srun -n {ranks} --mpi=pmi2", 4) == ["srun", "-n", "4", "--mpi=pmi2"]
    assert E.launcher_command("mpirun -np {ranks} 'a b'", 2) == ["mpirun", "-np", "2", "a b"]
    assert E.launcher_command(None, 2) is None
    for bad in ("", "srun -n {nodes}", "srun 'unclosed"):
        with pytest.raises(ConfigError, match="--launcher"):
            E.launcher_command(bad, 2)


def test_own_lammps_executable_is_found_or_named(tmp_path, monkeypatch):
    fake = tmp_path / "bin" / "my_lmp"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\nexit 0\n")
    with pytest.raises(E.LammpsMissing, match=r"--lmp .*my_lmp.*expected a LAMMPS executable"):
        E.find_lammps(fake)  # not executable
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ['PATH']}")
    found = E.find_lammps("my_lmp")  # a name on PATH
    assert found["lmp"] == str(fake) and found["source"] == "user"
    monkeypatch.setenv(E.LMP_ENV, str(tmp_path / "nowhere" / "lmp"))
    with pytest.raises(E.LammpsMissing, match=r"\$GRANFLOW_LMP .*nowhere"):
        E.find_lammps()
    monkeypatch.setenv(E.LMP_ENV, str(fake))
    assert E.find_lammps()["lmp"] == str(fake)


def test_lmp_and_launcher_need_the_lammps_engine(tmp_path, capsys):
    for option in (["--lmp", "lmp"], ["--launcher", "srun -n {ranks}"]):
        rc = main(["simulate", *option, "--out", str(tmp_path / "run"), *_sets()])
        err = capsys.readouterr().err
        assert rc == 2 and f"{option[0]} is an option of --engine lammps" in err
        assert not (tmp_path / "run").exists()


@needs_lammps
def test_own_executable_under_a_launcher(tmp_path, monkeypatch):
    """A user's LAMMPS (here the wheel's binary under another name, with the loader path its
    user would set) started by a launcher of theirs (a script that logs and execs its command,
    as srun would start it): every stretch goes through both, and run.json says so."""
    wheel = E.find_lammps()
    own = tmp_path / "modules" / "lmp_cluster"
    own.parent.mkdir()
    own.symlink_to(wheel["lmp"])
    monkeypatch.setenv("LD_LIBRARY_PATH", wheel["env"]["LD_LIBRARY_PATH"])
    calls = tmp_path / "launches.txt"
    launcher = tmp_path / "launch.sh"
    # its own option first (as srun's -n), then the command it starts
    launcher.write_text(f'#!/bin/sh\necho "$@" >> {calls}\nshift\nexec "$@"\n')
    launcher.chmod(0o755)
    run = tmp_path / "run"
    assert main(["simulate", "--engine", "lammps", "--lmp", str(own), "--launcher",
                 f"{launcher} --ranks={{ranks}}", "--out", str(run), *_sets()]) == 0  # fmt: skip
    meta = _check_run(run, 1)
    assert meta["engine"]["executable"] == str(own)
    assert meta["engine"]["launcher"] == [str(launcher), "--ranks=1"]
    assert meta["engine"]["lammps_version"] and meta["engine"]["lammps_version"][0].isdigit()
    lines = calls.read_text().splitlines()
    assert len(lines) == meta["engine"]["segments"] > 1
    assert all(ln.startswith(f"--ranks=1 {own} -in {E.INPUT}") for ln in lines)


def test_workflow_passes_the_users_lammps_and_launcher(tmp_path):
    """The config's `lammps:` block reaches the simulate rule's command (quoted, `{ranks}`
    left for the engine); a missing executable stops the workflow before any job."""
    fake = tmp_path / "lmp_mpi"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    overlay = tmp_path / "cluster.yaml"
    overlay.write_text(f"engine: lammps\nlammps:\n  executable: {fake}\n"
                       "  launcher: 'srun -n {ranks} --mpi=pmix'\n")  # fmt: skip

    def dry_run():
        return subprocess.run(
            [sys.executable, "-m", "snakemake", "-n", "-p", "-j1", "--snakefile",
             str(REPO / "Snakefile"), "--configfile", str(REPO / "workflow/config/quick.yaml"),
             str(overlay), "--directory", str(tmp_path), "results/runs/V10/seed1/run.json"],
            cwd=REPO, capture_output=True, text=True, timeout=300,
        )  # fmt: skip

    proc = dry_run()
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    launcher = "--launcher 'srun -n {ranks} --mpi=pmix'"
    assert f"--engine lammps --ranks 1 --lmp {fake} {launcher}" in out
    fake.unlink()
    proc = dry_run()
    assert proc.returncode != 0 and "expected a LAMMPS executable" in proc.stdout + proc.stderr


def _segment(work: Path, lmp: dict, k: int, nsteps: int, wall: dict, box: dict):
    var = {"fresh": int(k == 0), "start": "start.data" if k == 0 else f"s{k - 1}.restart",
           "prefix": f"s{k}", "nsteps": nsteps, **wall, "dump": 0, "d0": 0, "d1": 0,
           **E.filter_atom(box)}  # fmt: skip
    cmd = [lmp["lmp"], "-in", E.INPUT, "-log", f"s{k}.log", "-screen", "none", "-nocite"]
    for name, v in var.items():
        cmd += ["-var", name, repr(v) if isinstance(v, float) else str(v)]
    proc = subprocess.run(cmd, cwd=work, env=lmp["env"], capture_output=True, text=True)
    assert proc.returncode == 0, (work / f"s{k}.log").read_text()[-2000:]


def _thermo(log: Path) -> np.ndarray:
    """(step, P_w, Pbar) of the thermo lines of a segment's log."""
    rows, cols = [], None
    for line in log.read_text().splitlines():
        words = line.split()
        if words[:1] == ["Step"]:
            cols = words
        elif cols and len(words) == len(cols) and words[0].isdigit():
            rows.append([float(words[cols.index(c)]) for c in ("Step", "v_Pw", "v_pbar")])
        elif words[:2] == ["Loop", "time"]:
            cols = None
    return np.array(rows)


@needs_lammps
def test_the_filtered_laws_pbar_is_granflows_running_mean_across_restarts(tmp_path):
    """Pbar (the filter atom's x - L_x / 2) follows granflow's recursion Pbar += (P_w - Pbar)
    dt / tau with the force of each step, from 0, bit for bit up to the printed digits, and
    on through a restart: it is not reset at a segment's start (before 2026-12-21 it was a
    window mean that restarted there, which left <P_w> 1-3 % above the law's P0 in the paper
    study's LAMMPS productions)."""
    cfg = make_config({**TINY, "timeseries_interval": 1e-4})  # rows (and P_w) of every step
    work = tmp_path / "work"
    work.mkdir()
    box = E.write_data(initial_state(cfg), cfg["L_x"], work / "start.data")
    (work / E.INPUT).write_text(E.input_script(cfg))
    lmp = E.find_lammps()
    rate = 1e-4 / 0.05  # dt / tau, tau = 0.05
    # a soft law (g_soft = 1: the wall comes down onto the lattice within the first segment)
    wall = {"filtered": 1, "gsoft": 1.0, "gfast": 1000.0, "frate": rate}
    for k in range(2):
        _segment(work, lmp, k, 400, wall, box)
    # P_w of every step (the .wall rows: means over one step), Pbar every 10 steps (thermo)
    pw = np.concatenate([np.loadtxt(work / f"s{k}.wall", comments="#", ndmin=2)
                         for k in range(2)])  # fmt: skip
    p_w = dict(zip(pw[:, 0].astype(int), pw[:, 1], strict=True))
    th = np.concatenate([_thermo(work / f"s{k}.log") for k in range(2)])
    pbar = dict(zip(th[:, 0].astype(int), th[:, 2], strict=True))
    assert pbar[0] == 0.0 and set(range(0, 801, 10)) <= set(pbar)
    # the restart's first line (step 400 of segment 2) repeats segment 1's last
    assert _thermo(work / "s1.log")[0, 2] == pytest.approx(pbar[400], rel=1e-12)
    ref = 0.0
    p_w[0] = _thermo(work / "s0.log")[0, 1]  # the force of the data file's state
    for n in range(1, 801):
        ref += (p_w[n - 1] - ref) * rate  # the force of the step before, as granflow's
        if n % 10 == 0:
            assert pbar[n] == pytest.approx(ref, rel=1e-6, abs=1e-9), n
    assert abs(ref) > 0.1  # it moved
