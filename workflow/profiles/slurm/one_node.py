"""A throw-away one-node SLURM cluster in one directory, to try the SLURM profile on one machine.

    python workflow/profiles/slurm/one_node.py start DIR   # as root; prints export SLURM_CONF=...
    python workflow/profiles/slurm/one_node.py stop DIR    # scancel its jobs, stop its daemons

Contract: ``start`` writes ``DIR/slurm.conf`` (one node with this machine's CPUs and memory, one
partition ``main``, accounting off, ``proctrack/linuxproc``, ``task/none``, free TCP ports), a
MUNGE key and socket under ``DIR/munge``, state, spool and logs under ``DIR``, starts ``munged``,
``slurmctld`` and ``slurmd`` (in that order, each in the foreground of its own session so that
its process id is the daemon's), records the ids in ``DIR/pids.json`` and returns once ``sinfo``
shows the node idle. Nothing is written outside ``DIR``: the SLURM commands find the cluster
through the environment variable ``SLURM_CONF=DIR/slurm.conf``, several such clusters can run
side by side, and a second ``start`` in a new directory needs no cleanup of the first.
``stop`` cancels the cluster's jobs, waits for them to leave the node, then stops the daemons by
the recorded process ids (SIGTERM, SIGKILL after a grace period), slurmd first.

Needs root (slurmd launches jobs as their user) and Debian's ``slurm-wlm`` and ``munge``
packages (``apt-get install slurm-wlm munge``; ``.ci/run`` installs them on a CI machine).
:func:`unavailable` says why a cluster cannot be started here, or returns None.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

DAEMONS = ("munged", "mungekey", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "squeue", "sinfo", "scancel", "scontrol", "srun")
PARTITION = "main"
NODE = "gfnode"
START_TIMEOUT_S = 60


def unavailable() -> str | None:
    """Why a one-node cluster cannot be started on this machine (None: it can)."""
    if not sys.platform.startswith("linux"):
        return f"a SLURM cluster needs Linux, this is {sys.platform}"
    if os.geteuid() != 0:
        return "starting munged, slurmctld and slurmd needs root (slurmd runs jobs as their user)"
    missing = [c for c in DAEMONS + CLIENTS if _which(c) is None]
    if missing:
        return (
            f"SLURM/MUNGE commands not found: {', '.join(missing)} "
            "(apt-get install slurm-wlm munge; .ci/run installs them when run as root)"
        )
    return None


def _which(cmd: str) -> str | None:
    return shutil.which(cmd, path=os.environ.get("PATH", "") + ":/usr/sbin:/sbin")


def _free_ports(n: int) -> list[int]:
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _memory_mb() -> int:
    with open("/proc/meminfo") as fh:
        for line in fh:
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) // 1024
    raise RuntimeError("no MemTotal in /proc/meminfo")


def env(root) -> dict:
    """The environment of SLURM commands for the cluster in ``root`` (SLURM_CONF, PATH)."""
    root = Path(root).resolve()
    path = f"{root / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}"
    return dict(os.environ, SLURM_CONF=str(root / "slurm.conf"), PATH=path)


def _write_srun_shim(root: Path) -> None:
    # snakemake-executor-plugin-slurm-jobstep (0.6.1) removes every SLURM_* variable, SLURM_CONF
    # included, before it calls srun inside a job; on a cluster whose slurm.conf is not at the
    # default path that srun finds no configuration. This srun, first on PATH, puts it back.
    real = _which("srun") or "/usr/bin/srun"
    shim = root / "bin" / "srun"
    shim.parent.mkdir(parents=True, exist_ok=True)
    shim.write_text(
        "#!/bin/sh\n"
        f"# written by {Path(__file__).name}: srun with SLURM_CONF of the cluster in {root}\n"
        f': "${{SLURM_CONF:={root}/slurm.conf}}"\n'
        "export SLURM_CONF\n"
        f'exec {real} "$@"\n'
    )
    shim.chmod(0o755)


def write_config(root) -> Path:
    """Write ``root/slurm.conf`` and create the directories it names; return its path."""
    root = Path(root).resolve()
    for sub in ("munge", "state", "spool", "log"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    os.chmod(root / "munge", 0o700)
    host = socket.gethostname().split(".")[0]
    ctld_port, d_port = _free_ports(2)
    cpus = os.cpu_count() or 1
    mem = int(_memory_mb() * 0.9)
    conf = f"""\
# one-node cluster written by workflow/profiles/slurm/one_node.py; SLURM_CONF={root}/slurm.conf
ClusterName=granflow
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={ctld_port}
SlurmdPort={d_port}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={root}/munge/munge.socket
StateSaveLocation={root}/state
SlurmdSpoolDir={root}/spool
SlurmctldPidFile={root}/state/slurmctld.pid
SlurmdPidFile={root}/spool/slurmd.pid
SlurmctldLogFile={root}/log/slurmctld.log
SlurmdLogFile={root}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
SlurmdParameters=config_overrides
KillWait=5
# squeue shows a finished job for an hour (the executor's squeue status needs > 180 s)
MinJobAge=3600
NodeName={NODE} NodeHostname={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={mem} State=UNKNOWN
PartitionName={PARTITION} Nodes={NODE} Default=YES MaxTime=INFINITE State=UP
"""
    path = root / "slurm.conf"
    path.write_text(conf)
    _write_srun_shim(root)
    return path


def _spawn(cmd, log, environ) -> subprocess.Popen:
    with open(log, "ab") as fh:
        return subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=fh,
            stderr=subprocess.STDOUT,
            env=environ,
            start_new_session=True,
        )


def _wait(what, check, timeout, procs):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for name, p in procs.items():
            if p.poll() is not None:
                raise RuntimeError(f"{name} exited with code {p.returncode} while waiting {what}")
        if check():
            return
        time.sleep(0.2)
    raise TimeoutError(f"timed out after {timeout} s waiting {what}")


def start(root, timeout: float = START_TIMEOUT_S) -> dict:
    """Start the cluster in ``root`` (see the module docstring); return {daemon: Popen}.

    On any failure the daemons already started are stopped before the error propagates.
    """
    reason = unavailable()
    if reason:
        raise RuntimeError(reason)
    root = Path(root).resolve()
    conf = write_config(root)
    environ = env(root)
    m = root / "munge"
    log = root / "log"
    subprocess.run(
        [_which("mungekey"), "--create", "--force", "--keyfile", str(m / "munge.key")],
        check=True,
        capture_output=True,
        timeout=30,
    )
    procs: dict = {}
    try:
        procs["munged"] = _spawn(
            [
                _which("munged"),
                "--foreground",
                "--force",
                f"--socket={m}/munge.socket",
                f"--key-file={m}/munge.key",
                f"--pid-file={m}/munged.pid",
                f"--seed-file={m}/munged.seed",
                f"--log-file={log}/munged.log",
            ],
            log / "munged.out",
            environ,
        )
        _record(root, procs)
        _wait("for the MUNGE socket", (m / "munge.socket").exists, timeout, procs)
        procs["slurmctld"] = _spawn(
            [_which("slurmctld"), "-D", "-i", "-f", str(conf)], log / "slurmctld.out", environ
        )
        _record(root, procs)
        _wait("for slurmctld", lambda: _ok(["scontrol", "ping"], environ, "UP"), timeout, procs)
        procs["slurmd"] = _spawn(
            [_which("slurmd"), "-D", "-N", NODE, "-f", str(conf)], log / "slurmd.out", environ
        )
        _record(root, procs)
        _wait(
            "for the node to be idle",
            lambda: _ok(["sinfo", "-h", "-n", NODE, "-o", "%t"], environ, "idle"),
            timeout,
            procs,
        )
    except BaseException:
        stop_pids({k: p.pid for k, p in procs.items()})
        raise
    return procs


def _ok(cmd, environ, expect) -> bool:
    try:
        out = subprocess.run(cmd, env=environ, capture_output=True, text=True, timeout=10)
    except subprocess.TimeoutExpired:
        return False
    return out.returncode == 0 and expect in out.stdout


def _record(root, procs):
    (Path(root) / "pids.json").write_text(json.dumps({k: p.pid for k, p in procs.items()}))


def jobs(root, states: str = "all") -> list[list[str]] | None:
    """[job id, state, comment] of the cluster's jobs in ``states`` (None: squeue failed)."""
    q = subprocess.run(
        ["squeue", "-h", "-t", states, "-o", "%i|%T|%k"],
        env=env(root),
        capture_output=True,
        text=True,
        timeout=30,
    )
    return [line.split("|") for line in q.stdout.split()] if q.returncode == 0 else None


def cancel_jobs(root, timeout: float = 30) -> None:
    """Cancel every job of the cluster in ``root`` and wait until none is left on the node."""
    subprocess.run(
        ["scancel", "--full", "--user", str(os.geteuid())],
        env=env(root),
        capture_output=True,
        timeout=30,
    )
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and jobs(root, "PD,R,CG,S"):
        time.sleep(0.5)


def stop_pids(pids: dict, grace: float = 10) -> list[str]:
    """Stop the given {daemon: pid} (slurmd, slurmctld, munged order); return what was killed."""
    order = [k for k in ("slurmd", "slurmctld", "munged") if k in pids]
    stopped = []
    for name in order:
        pid = pids[name]
        if not _alive(pid):
            continue
        os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + grace
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
            while _alive(pid) and time.monotonic() < deadline + grace:
                time.sleep(0.1)
        stopped.append(f"{name} ({pid})")
    return stopped


def _alive(pid: int) -> bool:
    try:
        done, _ = os.waitpid(pid, os.WNOHANG)  # reap it if it is our child
        if done == pid:
            return False
    except ChildProcessError:
        pass
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie that is not our child is gone for our purposes
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def stop(root) -> list[str]:
    """Cancel the jobs and stop the daemons of the cluster in ``root`` (pids from pids.json)."""
    path = Path(root) / "pids.json"
    if not path.exists():
        return []
    pids = json.loads(path.read_text())
    if "slurmctld" in pids and _alive(pids["slurmctld"]):
        cancel_jobs(root)
    return stop_pids(pids)


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="one_node.py", description=__doc__.split("\n\n")[0])
    p.add_argument("action", choices=["start", "stop"])
    p.add_argument("dir", help="directory of the cluster (created by start)")
    a = p.parse_args(argv)
    if a.action == "start":
        reason = unavailable()
        if reason:
            print(f"one_node.py: error: {reason}", file=sys.stderr)
            return 2
        procs = start(a.dir)
        print(f"# started {', '.join(f'{k} ({p.pid})' for k, p in procs.items())}")
        e = env(a.dir)
        print(f"export SLURM_CONF={e['SLURM_CONF']} PATH={Path(a.dir).resolve() / 'bin'}:$PATH")
    else:
        print("stopped " + (", ".join(stop(a.dir)) or "nothing"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
