"""The reduced study with ``engine: lammps`` on 2 MPI ranks through the SLURM profile, on the
one-node cluster of tests/test_slurm.py (issue 26, item 3): the simulation job is cancelled
with ``scancel`` once it has finished a production stretch, the same command continues it from
its newest LAMMPS restart, and the study completes.

Skipped, with the reason, without root, SLURM and MUNGE, the executor plugin (as
tests/test_slurm.py) or LAMMPS (``pip install -e '.[lammps]'``).
"""

import json
import os
import signal
import subprocess
import sys

import pytest

from granflow.engines import lammps as E
from tests.test_slurm import (  # noqa: F401 (cluster: the module's fixture)
    PROFILE,
    QUICK,
    ROOT,
    SLURM_ARGS,
    _finish,
    _wait_for,
    cluster,
    one_node,
)

V_TOP, SEED, RANKS = 10, 1, 2
#: the overlay of quick.yaml (a second --configfile: --config cannot give integers in a mapping)
OVERLAY = f"""engine: lammps
V_top: [{V_TOP}]
seeds: [{SEED}]
resources:
  simulate: {{threads: {RANKS}, mem_mb: 2000, runtime: 30}}
"""

pytestmark = [pytest.mark.slow, pytest.mark.slurm]


@pytest.fixture(scope="module")
def lammps_study(cluster, tmp_path_factory):  # noqa: F811
    try:
        E.find_lammps()
    except E.LammpsMissing as exc:
        pytest.skip(str(exc))
    root, _ = cluster
    work = tmp_path_factory.mktemp("lammps_study")
    environ = dict(one_node.env(root), SOURCE_DATE_EPOCH="0")
    args = ["--workflow-profile", str(PROFILE), *SLURM_ARGS]
    overlay = work / "lammps.yaml"
    overlay.write_text(OVERLAY)

    def snakemake(log, *extra):
        cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"),
               "--configfile", str(QUICK), str(overlay), "--directory", str(work), *args,
               *extra]  # fmt: skip
        with open(log, "w") as fh:
            return subprocess.Popen(cmd, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT,
                                    env=environ, start_new_session=True)  # fmt: skip

    run_dir = work / "results" / "runs" / f"V{V_TOP}" / f"seed{SEED}"
    state = run_dir / "checkpoint" / E.STATE

    def in_production():
        if not state.exists():
            return False
        st = json.loads(state.read_text())
        return st["phase"] == "production" and st["snap_done"] > 0

    procs = []
    try:
        log1 = work / "slurm1.log"
        procs.append(p1 := snakemake(log1, "--retries", "0"))
        _wait_for("for a production stretch", in_production, 900, p1, log1)
        sim = [j for j, _state, comment in one_node.jobs(root) if "simulate" in comment]
        assert len(sim) == 1, one_node.jobs(root)
        subprocess.run(["scancel", sim[0]], env=environ, check=True, timeout=30)
        out1 = _finish(p1, log1)
        kept = json.loads(state.read_text())["segments"]  # the stretches done before the kill
        log2 = work / "slurm2.log"
        procs.append(p2 := snakemake(log2))
        out2 = _finish(p2, log2)
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                p.wait(timeout=60)
    return {"run": run_dir, "results": work / "results", "kept": kept,
            "runs": [(p1.returncode, out1), (p2.returncode, out2)]}  # fmt: skip


def test_cancelled_lammps_study_completes_from_its_restart(lammps_study):
    (rc1, _), (rc2, out2) = lammps_study["runs"]
    assert rc1 != 0, "the cancelled run should fail (retries 0)"
    assert rc2 == 0, out2[-4000:]
    run = lammps_study["run"]
    meta = json.loads((run / "run.json").read_text())
    assert meta["engine"]["name"] == "lammps" and meta["engine"]["ranks"] == RANKS
    kept = lammps_study["kept"]
    assert meta["engine"]["segments"] > len(kept)
    log = (run / E.KEPT_DIR / f"seg{len(kept):05d}.log").read_text()
    assert f"read_restart {kept[-1]}.restart" in log  # continued from the newest restart
    assert f"on {RANKS} procs" in log
    res = lammps_study["results"]
    for table in ("profiles", "scale_dependence", "layering", "dissipation_checks"):
        assert (res / "tables" / f"{table}.parquet").is_file()
