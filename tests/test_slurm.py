"""The study on a real (one-node) SLURM cluster, compared with the same study run locally.

What it does (docs/workflow.md, "Try it on one machine", lists the same commands):

1. starts a throw-away one-node cluster in a temporary directory
   (workflow/profiles/slurm/one_node.py: munged, slurmctld, slurmd, accounting off);
2. runs the reduced study (the quick cell, V_top = 10, seed 1) twice at the same time: locally
   (`snakemake -j2`) and through the SLURM profile, every job a separate sbatch job;
3. in the SLURM run, cancels the `granflow simulate` job with `scancel` once it has written a
   checkpoint with production snapshots; that run fails (retries 0), and rerunning the same
   command resumes the simulation from the checkpoint (run.json: its last session ran only
   the steps after the checkpoint);
4. compares every output file of the two runs (below), then stops the daemons by
   their process ids (teardown fails if one survives).

Bit for bit (file bytes): all figures (PNG, and PDF with SOURCE_DATE_EPOCH fixed: a PDF
records its creation date), the timeseries, tables/scale_dependence, tables/layering and
tables/dissipation_checks. Same data, not same bytes: particles/contacts.parquet (row groups
follow the checkpoint chunks, written every `checkpoint_interval_s` wall seconds). Equal except
the wall-clock fields (WALL_CLOCK): run.json and the tables that carry run parameters
(profiles/*, layering/*, tables/profiles). Logs carry timestamps and are not compared.

Skipped, with the reason, without root, without Debian's slurm-wlm and munge (`.ci/run`
installs them when run as root) or without the executor plugin (`pip install -e '.[slurm]'`).
"""

import importlib.util
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "workflow" / "config" / "quick.yaml"
PROFILE = ROOT / "workflow" / "profiles" / "slurm"
V_TOP, SEED = 10, 1
#: the reduced study: quick.yaml with these overrides (a checkpoint every 0.5 s wall time, so
#: that even a fast machine leaves one in production for the scancel)
CONFIG_ARGS = [
    "--config",
    f"V_top=[{V_TOP}]",
    f"seeds=[{SEED}]",
    "simulate={checkpoint_interval_s: 0.5}",
]
#: what a cluster without accounting needs (docs/workflow.md): squeue for the job states
SLURM_ARGS = [
    "--default-resources",
    "slurm_partition=main",
    "--slurm-status-command",
    "squeue",
    "--slurm-init-seconds-before-status-checks",
    "2",
]
#: run.json keys and table columns that are wall-clock measurements of the simulation
WALL_CLOCK = ("wall_seconds_last_session", "particle_steps_per_s", "threads_last_session")
RUN_TIMEOUT_S = 900
N_JOBS = 10  # simulate, average, layering, region_series, 4 tables, figures, checks_summary

pytestmark = [pytest.mark.slow, pytest.mark.slurm]


def _load_one_node():
    spec = importlib.util.spec_from_file_location("one_node", PROFILE / "one_node.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


one_node = _load_one_node()


def _cluster_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("slurm")
    if len(str(d / "munge" / "munge.socket")) > 100:  # AF_UNIX paths are limited to 108 bytes
        d = Path(tempfile.mkdtemp(prefix="granflow-slurm-", dir="/tmp"))
    return d


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    reason = one_node.unavailable()
    if reason:
        pytest.skip(f"no one-node SLURM cluster: {reason}")
    if importlib.util.find_spec("snakemake_executor_plugin_slurm") is None:
        pytest.skip("snakemake-executor-plugin-slurm not installed (pip install -e '.[slurm]')")
    root = _cluster_dir(tmp_path_factory)
    procs = one_node.start(root)
    try:
        yield root, procs
    finally:
        if procs["slurmctld"].poll() is None:
            one_node.cancel_jobs(root)
        one_node.stop_pids({k: p.pid for k, p in procs.items()})
        alive = [f"{k} ({p.pid})" for k, p in procs.items() if p.poll() is None]
        assert not alive, f"daemons still running after stop: {alive}"


def _snakemake(work: Path, *args, environ, log: Path) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "snakemake",
        "--snakefile",
        str(ROOT / "Snakefile"),
        "--configfile",
        str(QUICK),
        *CONFIG_ARGS,
        "--directory",
        str(work),
        *args,
    ]
    with open(log, "w") as fh:
        return subprocess.Popen(
            cmd, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT, env=environ, start_new_session=True
        )


def _finish(proc: subprocess.Popen, log: Path, timeout=RUN_TIMEOUT_S) -> str:
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=60)
        tail = log.read_text()[-4000:]
        raise AssertionError(f"snakemake timed out after {timeout} s:\n{tail}") from None
    return log.read_text()


def _wait_for(what, check, timeout, proc=None, log=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = check()
        if found:
            return found
        if proc is not None and proc.poll() is not None:
            tail = log.read_text()[-4000:]
            raise AssertionError(f"snakemake exited while waiting {what}:\n{tail}")
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout} s waiting {what}")


def _in_production(run_dir: Path) -> bool:
    """The simulation has checkpointed production snapshots (meta.json is written atomically)."""
    meta = run_dir / "checkpoint" / "meta.json"
    if not meta.exists():
        assert not (run_dir / "run.json").exists(), "the simulation ended before a scancel"
        return False
    protocol = json.loads(meta.read_text())["protocol"]  # granflow.dem.checkpoint.META_KEYS
    return protocol["phase"] == "production" and protocol["snap_done"] > 0


@pytest.fixture(scope="module")
def study(cluster, tmp_path_factory):
    root, _ = cluster
    base = tmp_path_factory.mktemp("study")
    local, slurm = base / "local", base / "slurm"
    local.mkdir()
    slurm.mkdir()
    environ = dict(one_node.env(root), SOURCE_DATE_EPOCH="0")
    plain = {k: v for k, v in environ.items() if not k.startswith("SLURM")}
    t0 = time.perf_counter()
    procs, ends = [], []
    try:
        procs.append(p_local := _snakemake(local, "-j2", environ=plain, log=base / "local.log"))
        local_done = threading.Thread(
            target=lambda: (p_local.wait(), ends.append(time.perf_counter()))
        )
        local_done.start()
        slurm_args = ["--workflow-profile", str(PROFILE), *SLURM_ARGS]
        # 1st SLURM run: retries 0, so that the cancelled job stops it instead of being retried
        log1 = base / "slurm1.log"
        procs.append(
            p1 := _snakemake(slurm, *slurm_args, "--retries", "0", environ=environ, log=log1)
        )
        run_dir = slurm / "results" / "runs" / f"V{V_TOP}" / f"seed{SEED}"
        _wait_for("for a checkpoint in production", lambda: _in_production(run_dir), 600, p1, log1)
        sim = [j for j, state, comment in one_node.jobs(root) if "simulate" in comment]
        assert len(sim) == 1, one_node.jobs(root)
        subprocess.run(["scancel", sim[0]], env=environ, check=True, timeout=30)
        out1 = _finish(p1, log1)
        meta = json.loads((run_dir / "checkpoint" / "meta.json").read_text())
        step_killed = int(meta["state"].split("_")[1].split(".")[0])  # state_{step}.npz
        t_cancel = time.perf_counter() - t0
        # rerun the same command: the simulation resumes from its checkpoint
        log2 = base / "slurm2.log"
        procs.append(p2 := _snakemake(slurm, *slurm_args, environ=environ, log=log2))
        out2 = _finish(p2, log2)
        t_slurm = time.perf_counter() - t0
        out_local = _finish(p_local, base / "local.log")
        local_done.join()
        t_local = ends[0] - t0
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=60)
    print(
        f"SLURM study with scancel + rerun: {t_slurm:.0f} s (scancel at {t_cancel:.0f} s); "
        f"local run at the same time: {t_local:.0f} s"
    )
    return {
        "local": local / "results",
        "slurm": slurm / "results",
        "jobs": one_node.jobs(root),
        "runs": [(p_local.returncode, out_local), (p1.returncode, out1), (p2.returncode, out2)],
        "sim_job": sim[0],
        "step_killed": step_killed,
    }


def test_local_and_slurm_runs_complete(study):
    (rc_local, out_local), (rc1, out1), (rc2, out2) = study["runs"]
    assert rc_local == 0, out_local[-4000:]
    assert rc1 != 0 and f"SLURM-job '{study['sim_job']}' failed" in out1, out1[-4000:]
    assert "CANCELLED" in out1, out1[-4000:]
    assert rc2 == 0, out2[-4000:]
    assert out2.count("has been submitted with SLURM jobid") == N_JOBS, out2[-4000:]


def test_every_job_ran_on_the_cluster(study):
    states = {j: (state, comment) for j, state, comment in study["jobs"]}
    assert states.pop(study["sim_job"])[0] == "CANCELLED"
    assert len(states) == N_JOBS and {s for s, _ in states.values()} == {"COMPLETED"}, states
    rules = sorted(c.split("_wildcards")[0] for _, c in states.values())
    assert rules == sorted(
        f"rule_{r}"
        for r in (
            "simulate",
            "average",
            "layering",
            "region_series",
            "profiles_table",
            "layering_table",
            "scale_dependence",
            "dissipation_checks",
            "figures",
            "checks_summary",
        )
    )


def test_cancelled_simulation_resumed_from_its_checkpoint(study):
    run = json.loads(next(study["slurm"].glob("runs/*/*/run.json")).read_text())
    assert run["complete"] and study["step_killed"] > 0
    last_session = sum(run["threads_last_session"]["steps"].values())
    # the rerun integrated only the steps after the checkpoint the cancelled job left
    assert last_session == run["steps"] - study["step_killed"], (last_session, run["steps"])
    assert not (study["slurm"] / f"runs/V{V_TOP}/seed{SEED}/checkpoint").exists()


def _wall_clock(name: str) -> bool:
    """A wall-clock field: one of WALL_CLOCK, or a column flattened from one ('a.b.c')."""
    return name.split(".")[0] in WALL_CLOCK


def _without_wall_clock(d: dict) -> dict:
    return {k: v for k, v in d.items() if not _wall_clock(k)}


def _compare(local: Path, slurm: Path):
    """{file: 'bytes' | 'data' | 'except wall clock'}; AssertionError on any other difference."""
    files = sorted(
        p.relative_to(local)
        for p in local.rglob("*")
        if p.is_file() and p.relative_to(local).parts[0] != "logs"
    )
    other = sorted(
        p.relative_to(slurm)
        for p in slurm.rglob("*")
        if p.is_file() and p.relative_to(slurm).parts[0] != "logs"
    )
    assert files == other
    how = {}
    for f in files:
        a, b = local / f, slurm / f
        if a.read_bytes() == b.read_bytes():
            how[str(f)] = "bytes"
        elif f.suffix == ".json":
            ja, jb = json.loads(a.read_text()), json.loads(b.read_text())
            assert _without_wall_clock(ja) == _without_wall_clock(jb), f
            how[str(f)] = "except wall clock"
        elif f.suffix == ".parquet":
            ta, tb = pq.read_table(a), pq.read_table(b)
            assert ta.schema.equals(tb.schema, check_metadata=True), f
            da, db = ta.to_pandas(), tb.to_pandas()  # NaN at the same place counts as equal
            differ = [c for c in da.columns if not da[c].equals(db[c])]
            assert all(_wall_clock(c) for c in differ), (f, differ)
            how[str(f)] = "except wall clock" if differ else "data"
        else:
            raise AssertionError(f"{f} differs between the local and the SLURM run")
    return how


def test_outputs_match_the_local_run(study):
    how = _compare(study["local"], study["slurm"])
    print(json.dumps(how, indent=1))
    figures = [f for f in how if f.startswith("figures/")]
    assert len(figures) == 2 * 11  # Figs. 1-10 and the checks summary, PNG and PDF
    run = f"runs/V{V_TOP}/seed{SEED}"
    expected_bytes = figures + [
        f"{run}/{t}.parquet" for t in ("timeseries", "timeseries_preparation")
    ]
    expected_bytes += [
        f"tables/{t}.parquet" for t in ("scale_dependence", "layering", "dissipation_checks")
    ]
    assert {f: how[f] for f in expected_bytes} == dict.fromkeys(expected_bytes, "bytes")
    assert {how[f"{run}/{t}.parquet"] for t in ("particles", "contacts")} <= {"bytes", "data"}
    carry_run_parameters = [f"{d}/V{V_TOP}_seed{SEED}.parquet" for d in ("profiles", "layering")]
    carry_run_parameters.append("tables/profiles.parquet")
    for f in [f"{run}/run.json", *carry_run_parameters]:
        assert how[f] == "except wall clock", (f, how[f])


def test_unavailable_without_root_says_why(monkeypatch):
    monkeypatch.setattr(one_node.os, "geteuid", lambda: 1000)
    assert "needs root" in one_node.unavailable()


def test_cluster_files_stay_in_their_directory(tmp_path):
    conf = one_node.write_config(tmp_path).read_text()
    paths = re.findall(r"=(/[^\s]+)", conf)  # every path the daemons and commands use
    assert paths and all(p.startswith(f"{tmp_path.resolve()}/") for p in paths), paths
    ports = [int(w.split("=")[1]) for w in conf.split() if w.split("=")[0].endswith("Port")]
    assert len(set(ports)) == 2
    shim = tmp_path / "bin" / "srun"
    assert os.access(shim, os.X_OK) and f"{tmp_path.resolve()}/slurm.conf" in shim.read_text()
    environ = one_node.env(tmp_path)
    assert environ["SLURM_CONF"] == str(tmp_path.resolve() / "slurm.conf")
    assert environ["PATH"].split(os.pathsep)[0] == str(tmp_path.resolve() / "bin")
