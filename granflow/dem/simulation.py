"""Plane-shear simulation driver: preparation, steady state, production, run directory.

Public API
----------
:class:`Simulation`
    ``Simulation(config)`` builds the initial state of :mod:`granflow.dem.setup`;
    ``.advance(nsteps)`` steps with the current wall law (the paper's ``g_p`` unless a phase
    changed it) and writes nothing; ``.n_particles`` (all disks, walls included), ``.step``,
    ``.t``, ``.system`` (the :class:`granflow.dem.system.System`).
:func:`run`
    ``run(config, out_dir) -> Path``: the whole protocol, resumable from checkpoints.

Protocol (times in sqrt(m/P0); every choice is recorded in ``run.json``)
------------------------------------------------------------------------
0. ``compress``: the loose lattice is compressed with the preparation wall law below and
   ``g_p = P0 L_x / prep_compress_speed`` (unloaded, the wall comes down at that speed) until
   H stops decreasing: the mean H of the last block of length ``steady_block`` is below that of
   the block before by at most ``steady_tol_H`` (relative) (at most ``prep_max_time``).
1. ``prep``: the preparation wall law with the softened ``prep_g_p``
   (:attr:`granflow.dem.wall.WallLaw.PREPARATION`): the running mean Pbar of P_w over
   ``prep_filter_time`` moves the wall with the soft g_p, the fluctuations P_w - Pbar with the
   paper's g_p, so collisions meet the same stiff wall as in production (a wall that is soft
   for single collisions absorbs them and leaves a different, wrong H in collisional flows),
   while the mean relaxes fast. It runs until the steady-state test below passes and
   ``|<P_w>/P0 - 1| <= prep_tol_P`` over the same blocks (at least ``prep_time``, at most
   ``prep_max_time``). With the paper's g_p alone an unloaded wall moves ~2e-3 d per time unit
   and relaxes over ~1e3 time units near the steady state.
2. ``steady``: the paper's ``g_p`` with the explicit law ``dH/dt = (P_w - P0) L_x / g_p``;
   the steady-state test is applied at the end of every block (at least ``steady_min_time``,
   at most ``steady_max_time``). The time it passes is the steady-state time; if it never
   passes, production starts anyway with a warning and run.json says ``"reached": false``.
3. ``production``: ``t_production`` with the paper's law; snapshot ``k = 0, 1, ...`` at
   ``t_steady + (k+1) snapshot_interval``.

Steady-state test: at the end of a block, take the last ``steady_nblocks`` blocks of length
``steady_block`` of the timeseries (one row per ``timeseries_interval``); the block means of the
total kinetic energy (translational + rotational, flowing disks) and of H must each have a relative
spread ``(max - min) / mean`` at most ``steady_tol_ke`` and ``steady_tol_H``.

Checkpoints: every ``checkpoint_interval_s`` wall seconds (at a chunk boundary) the complete
state goes to ``OUT/checkpoint/`` (state + timeseries in ``state.npz``, snapshots since the last
checkpoint in numbered Parquet chunks, then ``meta.json`` last, all atomic). Running the same
command again resumes from it; since the kernels are split-invariant and deterministic, the
result is bit-identical to an uninterrupted run. The checkpoint is removed once the run
directory is complete (``run.json`` is written last). SIGINT (Ctrl-C) or SIGTERM stops the run
at the end of the current chunk of steps after writing a checkpoint of that moment
(:class:`Interrupted`); a second signal stops at once, leaving the previous checkpoint.

Before any work :func:`run` refuses an ``out_dir`` that is empty, a file or not writable
(:class:`granflow._io.OutputPathError`), a damaged ``run.json`` or checkpoint
(:class:`CheckpointError`, naming the file) and a run whose memory estimate
(:func:`granflow.config.run_memory_estimate`) exceeds the available memory
(:class:`granflow._memory.MemoryEstimateError`).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import pandas as pd

from granflow import schema
from granflow._io import atomic_path, check_output_dir, write_json_atomic, write_parquet_atomic
from granflow._memory import check_memory
from granflow._numba import set_threads
from granflow.config import ConfigError, make_config, run_memory_estimate
from granflow.dem.diagnostics import TS_COLUMNS
from granflow.dem.parallel.governor import ThreadGovernor
from granflow.dem.setup import initial_state
from granflow.dem.system import BlowUpError, System
from granflow.dem.wall import WallLaw

__all__ = [
    "Simulation", "run", "BlowUpError", "CheckpointError", "Interrupted", "steady_state_test",
    "RESULT_INDEPENDENT",
]  # fmt: skip

#: parameters that do not change the trajectory (may differ when resuming)
RESULT_INDEPENDENT = ("threads", "checkpoint_interval_s", "progress")

CHECKPOINT_DIR = "checkpoint"
PREP_TIMESERIES = "timeseries_preparation.parquet"


class CheckpointError(ConfigError):
    """A checkpoint or run.json of the run directory that cannot be read."""


class Interrupted(Exception):
    """SIGINT or SIGTERM stopped the run; a checkpoint of that moment is in ``checkpoint``."""

    def __init__(self, signum: int, step: int, checkpoint: Path):
        self.signum, self.step, self.checkpoint = signum, step, checkpoint
        super().__init__(
            f"interrupted by {signal.Signals(signum).name} at step {step}; checkpoint written "
            f"to {checkpoint}: run the same command again to continue"
        )


class _StopRequest:
    """Installs SIGINT/SIGTERM handlers that only note the signal (main thread only); the first
    signal restores the previous handlers, so a second one acts at once."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum = None
        self._old = {}

    def _note(self, signum, _frame):
        self.signum = signum
        self._restore()

    def _restore(self):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}

    def __enter__(self):
        import threading

        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._note)
        return self

    def __exit__(self, *exc):
        self._restore()
        return False


def _steps(t: float, dt: float) -> int:
    return max(1, int(round(t / dt)))


class Simulation:
    """One plane-shear system built from a config (see module docstring).

    Parameters
    ----------
    config : dict
        Parameters; validated with :func:`granflow.config.make_config` (missing ones default).
    """

    def __init__(self, config: dict | None = None):
        self.config = make_config(config)
        cfg = self.config
        set_threads(cfg["threads"])
        init = initial_state(cfg)
        self.kind = init["kind"]
        self.system = System(
            x=init["x"], y=init["y"], vx=init["vx"], vy=init["vy"], omega=init["omega"],
            radius=init["radius"], mass=init["mass"], n_flow=init["n_flow"],
            n_bottom=init["n_bottom"], L_x=cfg["L_x"], k_n=cfg["k_n"], k_t=cfg["k_t"],
            e_n=cfg["e_n"], mu=cfg["mu"], gamma_t=cfg["gamma_t"], P0=cfg["P0"], g_p=cfg["g_p"],
            V_top=cfg["V_top"], dt=cfg["dt"], skin=cfg["skin"], H=init["H"],
        )  # fmt: skip
        self.law = WallLaw.PAPER

    # --------------------------------------------------------------------------------- API
    @property
    def n_particles(self) -> int:
        """All disks, wall disks included."""
        return self.system.n

    @property
    def n_flow(self) -> int:
        return self.system.nf

    @property
    def step(self) -> int:
        return self.system.step

    @property
    def t(self) -> float:
        return self.system.t

    @property
    def H(self) -> float:
        return self.system.H

    def set_g_p(self, g_p: float) -> None:
        """Wall damping for subsequent steps (``inf`` freezes H)."""
        self.system.set_g_p(g_p)

    def advance(self, nsteps: int, ts_every: int = 0):
        """Advance ``nsteps`` steps (current wall law); return timeseries rows if requested."""
        return self.system.advance(nsteps, law=self.law, ts_every=ts_every)

    # --------------------------------------------------------------------------------- output
    def particles_frame(self, snapshot: int) -> pd.DataFrame:
        """The current state as rows of ``particles.parquet`` (schema.PARTICLE_COLUMNS)."""
        s = self.system
        n = s.n
        data = {
            "snapshot": np.full(n, snapshot, np.int32),
            "t": np.full(n, s.t),
            "id": np.arange(n, dtype=np.int32),
            "kind": self.kind.astype(np.int8),
            "x": s.x.copy(),
            "y": s.y.copy(),
            "vx": s.vx.copy(),
            "vy": s.vy.copy(),
            "omega": s.omega.copy(),
            "radius": s.radius.copy(),
            "mass": s.mass.copy(),
        }
        return pd.DataFrame(
            {c: np.asarray(data[c], dt) for c, dt in schema.PARTICLE_COLUMNS.items()}
        )

    def contacts_frame(self, snapshot: int) -> pd.DataFrame:
        """The current contacts as rows of ``contacts.parquet`` (schema.CONTACT_COLUMNS)."""
        pq, f = self.system.contacts()
        m = pq.shape[0]
        data = {
            "snapshot": np.full(m, snapshot, np.int32),
            "p": pq[:, 0],
            "q": pq[:, 1],
            "fx": f[:, 0],
            "fy": f[:, 1],
            "lx": f[:, 2],
            "ly": f[:, 3],
            "fn": f[:, 4],
            "ft": f[:, 5],
            "overlap": f[:, 6],
        }
        return pd.DataFrame(
            {c: np.asarray(data[c], dt) for c, dt in schema.CONTACT_COLUMNS.items()}
        )


def timeseries_frame(rows) -> pd.DataFrame:
    """Timeseries rows (kernel layout) as a DataFrame with schema.TIMESERIES_COLUMNS dtypes."""
    a = np.asarray(rows, np.float64).reshape(-1, len(TS_COLUMNS))
    return pd.DataFrame(
        {c: a[:, i].astype(schema.TIMESERIES_COLUMNS[c]) for i, c in enumerate(TS_COLUMNS)}
    )


def steady_state_test(ts: np.ndarray, t_end: float, block: float, nblocks: int):
    """Block statistics of the last ``nblocks`` blocks of length ``block`` ending at ``t_end``.

    Parameters
    ----------
    ts : ndarray (rows, 8)
        Timeseries rows (columns :data:`granflow.dem.diagnostics.TS_COLUMNS`).

    Returns
    -------
    dict or None
        ``spread_ke``, ``spread_H`` (relative spreads (max-min)/mean of block means),
        ``H_drop`` (first minus last block mean of H, relative) and ``P_w`` (mean over the
        blocks); None if the blocks are not all covered by samples.
    """
    t = ts[:, 1]
    ke = ts[:, 4] + ts[:, 5]
    means_ke, means_H = [], []
    sel_all = np.zeros(t.shape, bool)
    for b in range(nblocks):
        hi = t_end - b * block
        lo = hi - block
        sel = (t > lo + 1e-12) & (t <= hi + 1e-12)
        if sel.sum() < 2:
            return None
        sel_all |= sel
        means_ke.append(ke[sel].mean())
        means_H.append(ts[sel, 2].mean())
    means_ke, means_H = np.array(means_ke), np.array(means_H)
    return {
        "H_drop": float((means_H[-1] - means_H[0]) / max(abs(means_H.mean()), 1e-300)),
        "spread_ke": float((means_ke.max() - means_ke.min()) / max(abs(means_ke.mean()), 1e-300)),
        "spread_H": float((means_H.max() - means_H.min()) / max(abs(means_H.mean()), 1e-300)),
        "P_w": float(ts[sel_all, 3].mean()),
    }


def _concat_parquet(items, dest) -> None:
    """Stream Parquet files / DataFrames into one Parquet file (atomic, one chunk in memory)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    with atomic_path(dest) as tmp:
        writer = None
        try:
            for item in items:
                if isinstance(item, pd.DataFrame):
                    table = pa.Table.from_pandas(item, preserve_index=False)
                else:
                    table = pq.read_table(item)
                if writer is None:
                    writer = pq.ParquetWriter(tmp, table.schema)
                writer.write_table(table.cast(writer.schema))
        finally:
            if writer is not None:
                writer.close()


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _result_config(cfg: dict) -> dict:
    return {k: v for k, v in cfg.items() if k not in RESULT_INDEPENDENT}


class _Runner:
    """The protocol of :func:`run` as a resumable state machine."""

    def __init__(self, cfg: dict, out_dir: Path):
        self.cfg = cfg
        self.out = out_dir
        self.ckdir = out_dir / CHECKPOINT_DIR
        dt = cfg["dt"]
        self.dt = dt
        self.ts_every = _steps(cfg["timeseries_interval"], dt)
        self.block_steps = _steps(cfg["steady_block"], dt)
        self.snap_steps = _steps(cfg["snapshot_interval"], dt)
        self.nsnap = max(1, int(round(cfg["t_production"] / cfg["snapshot_interval"])))

    # ---------------------------------------------------------------- fresh / resume
    def fresh(self):
        self.sim = Simulation(self.cfg)
        self.phase = "compress"
        self.phase_start = 0
        self.ts_prep: list = []
        self.ts_prod: list = []
        self.snap_done = 0
        self.pending: list = []
        self.chunks: list = []
        self.info = {
            "H_initial": self.sim.H,
            "phases": {},
            "steady_state": {"reached": False},
            "snapshot_times": [],
        }
        self._enter("compress")

    def resume(self) -> bool:
        meta_path = self.ckdir / "meta.json"
        if not meta_path.exists():
            return False
        meta = self._read_meta(meta_path)
        if meta["config"] != json.loads(json.dumps(_result_config(self.cfg))):
            raise ConfigError(
                f"run directory {str(self.out)!r} holds a checkpoint of a different configuration;"
                " use another --out or delete it"
            )
        d = self._read_state(self.ckdir / str(meta["state"]))
        self.sim = Simulation.__new__(Simulation)
        self.sim.config = self.cfg
        set_threads(self.cfg["threads"])
        self.sim.kind = d.pop("kind")
        ts_prep = d.pop("ts_prep")
        ts_prod = d.pop("ts_prod")
        try:
            self.sim.system = System.from_state_dict(d)
            self.sim.law = WallLaw(int(meta["mode"]))
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            what = f"not a state this granflow can continue ({exc})"
            raise self._damaged(self.ckdir / str(meta["state"]), what) from None
        self.phase = meta["phase"]
        self.phase_start = int(meta["phase_start"])
        self.ts_prep = [ts_prep] if len(ts_prep) else []
        self.ts_prod = [ts_prod] if len(ts_prod) else []
        self.snap_done = int(meta["snap_done"])
        self.chunks = list(meta["chunks"])
        self.pending = []
        self.info = meta["info"]
        return True

    _META_KEYS = ("config", "state", "mode", "phase", "phase_start", "snap_done", "chunks", "info")

    def _damaged(self, path: Path, what: str) -> CheckpointError:
        return CheckpointError(
            f"{path}: {what}; the checkpoint cannot be resumed: delete {self.ckdir} to start "
            "the run afresh, or use another --out"
        )

    def _read_meta(self, path: Path) -> dict:
        try:
            meta = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise self._damaged(path, f"not readable as JSON ({exc})") from None
        missing = [k for k in self._META_KEYS if not isinstance(meta, dict) or k not in meta]
        if missing:
            raise self._damaged(path, f"keys {missing} missing (expected {list(self._META_KEYS)})")
        for names in meta["chunks"]:
            for name in names:
                if not (self.ckdir / name).is_file():
                    raise self._damaged(self.ckdir / name, "snapshot chunk listed in meta.json "
                                        "is missing")  # fmt: skip
        return meta

    def _read_state(self, path: Path) -> dict:
        if not path.is_file():
            raise self._damaged(path, "state file named by meta.json is missing")
        try:
            with np.load(path) as z:
                d = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError) as exc:
            raise self._damaged(path, f"not readable as a NumPy .npz file ({exc})") from None
        missing = [k for k in ("kind", "ts_prep", "ts_prod") if k not in d]
        if missing:
            raise self._damaged(path, f"arrays {missing} missing")
        return d

    def checkpoint(self):
        self.ckdir.mkdir(parents=True, exist_ok=True)
        if self.pending:
            idx = len(self.chunks)
            name_p, name_c = f"particles_{idx:05d}.parquet", f"contacts_{idx:05d}.parquet"
            write_parquet_atomic(pd.concat([p for p, _ in self.pending]), self.ckdir / name_p)
            write_parquet_atomic(pd.concat([c for _, c in self.pending]), self.ckdir / name_c)
            self.chunks.append([name_p, name_c])
            self.pending = []
        d = self.sim.system.state_dict()
        d["kind"] = self.sim.kind
        d["ts_prep"] = self._stack(self.ts_prep)
        d["ts_prod"] = self._stack(self.ts_prod)
        self.ts_prep = [d["ts_prep"]] if len(d["ts_prep"]) else []
        self.ts_prod = [d["ts_prod"]] if len(d["ts_prod"]) else []
        name = f"state_{self.sim.step:012d}.npz"
        with atomic_path(self.ckdir / name) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **d)
        meta = {
            "config": _result_config(self.cfg),
            "state": name,
            "mode": int(self.sim.law),
            "phase": self.phase,
            "phase_start": self.phase_start,
            "snap_done": self.snap_done,
            "chunks": self.chunks,
            "info": self.info,
        }
        old = None
        mp = self.ckdir / "meta.json"
        if mp.exists():
            old = json.loads(mp.read_text()).get("state")
        write_json_atomic(mp, meta)
        if old and old != name and (self.ckdir / old).exists():
            os.unlink(self.ckdir / old)

    @staticmethod
    def _stack(rows):
        if not rows:
            return np.zeros((0, len(TS_COLUMNS)))
        return np.concatenate(rows, axis=0)

    # ---------------------------------------------------------------- phases
    def _enter(self, phase):
        cfg = self.cfg
        sys_ = self.sim.system
        self.phase = phase
        self.phase_start = sys_.step
        self.info["phases"][phase] = {"t_start": sys_.t, "H_start": sys_.H}
        law = (
            "dH/dt = (Pbar - P0) L_x / g_p + (P_w - Pbar) L_x / g_p(paper), Pbar = running "
            "mean of P_w over prep_filter_time"
        )
        if phase in ("compress", "prep"):
            self.sim.law = WallLaw.PREPARATION
            if phase == "compress":
                g = cfg["P0"] * cfg["L_x"] / cfg["prep_compress_speed"]
            else:
                g = cfg["prep_g_p"]
            sys_.set_g_p(g)
            sys_.set_prep_law(cfg["g_p"], cfg["prep_filter_time"])
            self.info["phases"][phase].update(
                g_p=g, filter_time=cfg["prep_filter_time"], wall_law=law
            )
        elif phase in ("steady", "production"):
            self.sim.law = WallLaw.PAPER
            sys_.set_g_p(cfg["g_p"])
            self.info["phases"][phase]["g_p"] = cfg["g_p"]

    def _leave(self, phase, **extra):
        sys_ = self.sim.system
        self.info["phases"][phase].update({"t_end": sys_.t, "H_end": sys_.H, **extra})

    def _max_steps(self):
        cfg = self.cfg
        return {
            "compress": _steps(cfg["prep_max_time"], self.dt),
            "prep": _steps(cfg["prep_max_time"], self.dt),
            "steady": _steps(cfg["steady_max_time"], self.dt),
            "production": self.nsnap * self.snap_steps,
        }[self.phase]

    def _next_stop(self):
        """Step of the next decision point of the current phase."""
        rel = self.sim.step - self.phase_start
        every = {
            "compress": self.block_steps,
            "prep": self.block_steps,
            "steady": self.block_steps,
            "production": self.snap_steps,
        }[self.phase]
        nxt = (rel // every + 1) * every
        return self.phase_start + min(nxt, max(self._max_steps(), every))

    def _decide(self):
        """Called at a decision point: take snapshots, move to the next phase."""
        cfg = self.cfg
        sys_ = self.sim.system
        rel = sys_.step - self.phase_start
        ts = self._stack(self.ts_prep)
        self.ts_prep = [ts] if len(ts) else []
        if self.phase == "compress":
            stat = steady_state_test(ts, sys_.t, cfg["steady_block"], 2)
            ok = stat is not None and stat["H_drop"] <= cfg["steady_tol_H"]
            if ok or rel >= self._max_steps():
                self._leave("compress", criterion_met=bool(ok), test=stat)
                self._enter("prep")
        elif self.phase in ("prep", "steady"):
            min_t = cfg["prep_time"] if self.phase == "prep" else cfg["steady_min_time"]
            stat = steady_state_test(ts, sys_.t, cfg["steady_block"], cfg["steady_nblocks"])
            ok = False
            if stat is not None and rel * self.dt >= min_t - 1e-9:
                ok = (
                    stat["spread_ke"] <= cfg["steady_tol_ke"]
                    and stat["spread_H"] <= cfg["steady_tol_H"]
                )
                if self.phase == "prep":
                    ok = ok and abs(stat["P_w"] / cfg["P0"] - 1.0) <= cfg["prep_tol_P"]
            if ok or rel >= self._max_steps():
                self._leave(self.phase, criterion_met=bool(ok), test=stat)
                if self.phase == "steady":
                    self.info["steady_state"] = {
                        "reached": bool(ok),
                        "t": sys_.t,
                        "step": sys_.step,
                        "H": sys_.H,
                        "test": stat,
                    }
                    if not ok:
                        print(
                            f"granflow simulate: warning: steady-state test not passed after "
                            f"steady_max_time = {cfg['steady_max_time']:g}; production starts",
                            file=sys.stderr,
                        )
                    self._enter("production")
                else:
                    if not ok:
                        print(
                            "granflow simulate: warning: preparation did not meet its criterion"
                            f" within prep_max_time = {cfg['prep_max_time']:g}",
                            file=sys.stderr,
                        )
                    self._enter("steady")
        elif self.phase == "production":
            if rel > 0 and rel % self.snap_steps == 0:
                k = self.snap_done
                self.pending.append((self.sim.particles_frame(k), self.sim.contacts_frame(k)))
                self.info["snapshot_times"].append(sys_.t)
                self.snap_done += 1
            if self.snap_done >= self.nsnap:
                self._leave("production")
                self.phase = "done"

    # ---------------------------------------------------------------- main loop
    def loop(self, progress: bool):
        from tqdm import tqdm

        cfg = self.cfg
        last_ck = time.monotonic()
        chunk = 200
        bar = None
        bar_phase = None
        t_wall0 = time.monotonic()
        steps0 = self.sim.step
        # the thread count per chunk: the configured one, or 1 while that is faster (a busy
        # core); the trajectory does not depend on it
        governor = ThreadGovernor(set_threads(cfg["threads"]))
        nth = governor.configured
        if nth < cfg["threads"]:
            print(
                f"granflow simulate: warning: threads = {cfg['threads']} but numba has "
                f"{numba.config.NUMBA_NUM_THREADS} (NUMBA_NUM_THREADS, by default the cores of "
                f"this machine): running with {nth}",
                file=sys.stderr,
            )
        stop_req = _StopRequest().__enter__()
        try:
            while self.phase != "done":
                if progress and bar_phase != self.phase:
                    if bar is not None:
                        bar.close()
                    done_in_phase = self.sim.step - self.phase_start
                    bar = tqdm(
                        total=self._max_steps(),
                        initial=done_in_phase,
                        desc=f"{self.phase:<10}",
                        unit="step",
                        dynamic_ncols=True,
                        file=sys.stderr,
                        mininterval=0.5,
                    )
                    bar_phase = self.phase
                stop = self._next_stop()
                while self.sim.step < stop:
                    n = min(chunk, stop - self.sim.step)
                    want = governor.next_threads()
                    if want != nth:
                        nth = set_threads(want)
                    t0 = time.perf_counter()
                    rows = self.sim.advance(n, ts_every=self.ts_every)
                    el = time.perf_counter() - t0
                    governor.record(nth, n, el)
                    if len(rows):
                        (self.ts_prod if self.phase == "production" else self.ts_prep).append(rows)
                    if el > 0:  # aim at ~0.3 s per call
                        chunk = int(min(max(n * 0.3 / el, 50), 200_000))
                    if bar is not None:
                        bar.update(n)
                        bar.set_postfix(H=f"{self.sim.H:.2f}", refresh=False)
                    if self.sim.step < stop and (
                        stop_req.signum
                        or time.monotonic() - last_ck >= cfg["checkpoint_interval_s"]
                    ):
                        self.checkpoint()
                        last_ck = time.monotonic()
                        self._stop_if(stop_req)
                self._decide()
                if self.phase != "done" and (
                    stop_req.signum or time.monotonic() - last_ck >= cfg["checkpoint_interval_s"]
                ):
                    self.checkpoint()
                    last_ck = time.monotonic()
                    self._stop_if(stop_req)
        finally:
            stop_req.__exit__()
            if bar is not None:
                bar.close()
        set_threads(cfg["threads"])
        wall = time.monotonic() - t_wall0
        self.info["wall_seconds_last_session"] = wall
        self.info["threads_last_session"] = {
            **governor.summary(),
            "requested": cfg["threads"],
            "numba_num_threads": numba.config.NUMBA_NUM_THREADS,
        }
        if wall > 0:
            self.info["particle_steps_per_s"] = (
                (self.sim.step - steps0) * self.sim.n_particles / wall
            )

    def _stop_if(self, stop_req: _StopRequest) -> None:
        if stop_req.signum:
            raise Interrupted(stop_req.signum, self.sim.step, self.ckdir)

    def finish(self) -> Path:
        out = self.out
        parts = [self.ckdir / p for p, _ in self.chunks] + [p for p, _ in self.pending]
        conts = [self.ckdir / c for _, c in self.chunks] + [c for _, c in self.pending]
        _concat_parquet(parts, out / schema.PARTICLES)
        _concat_parquet(conts, out / schema.CONTACTS)
        write_parquet_atomic(timeseries_frame(self._stack(self.ts_prod)), out / schema.TIMESERIES)
        write_parquet_atomic(timeseries_frame(self._stack(self.ts_prep)), out / PREP_TIMESERIES)
        from granflow import __version__

        s = self.sim.system
        meta = {
            "complete": True,
            "granflow_version": __version__,
            "git_commit": _git_commit(),
            "N": self.cfg["N"],
            "L_x": self.cfg["L_x"],
            "seed": self.cfg["seed"],
            "n_particles": s.n,
            "n_flow": s.nf,
            "n_bottom_wall": s.nb,
            "n_top_wall": s.n - s.it0,
            "parameters": self.cfg,
            "preparation": {
                "protocol": "compress: g_p = P0 L_x / prep_compress_speed until <P_w> >= P0; "
                "prep: softened prep_g_p for the running mean of P_w, paper's g_p for its "
                "fluctuations, until steady and "
                "<P_w> = P0; steady: paper's g_p until the steady-state test passes "
                "(docs/dem.md)",
                **self.info["phases"],
            },
            "H_initial": self.info["H_initial"],
            "steady_state": self.info["steady_state"],
            "steady_state_time": self.info["steady_state"].get("t"),
            "steady_state_criterion": {
                "block": self.cfg["steady_block"],
                "nblocks": self.cfg["steady_nblocks"],
                "tol_ke": self.cfg["steady_tol_ke"],
                "tol_H": self.cfg["steady_tol_H"],
            },
            "production": {
                "t_start": self.info["phases"]["production"]["t_start"],
                "t_end": s.t,
                "n_snapshots": self.snap_done,
            },
            "snapshot_times": self.info["snapshot_times"],
            "timeseries_interval": self.ts_every * self.dt,
            "neighbour_list_builds": s.n_builds,
            "steps": s.step,
            "wall_seconds_last_session": self.info.get("wall_seconds_last_session"),
            "particle_steps_per_s": self.info.get("particle_steps_per_s"),
            "threads_last_session": self.info.get("threads_last_session"),
            "files": {
                "particles": schema.PARTICLES,
                "contacts": schema.CONTACTS,
                "timeseries": schema.TIMESERIES,
                "timeseries_preparation": PREP_TIMESERIES,
            },
        }
        write_json_atomic(out / schema.RUN_JSON, meta)
        shutil.rmtree(self.ckdir, ignore_errors=True)
        return out


def run(config: dict | None, out_dir, *, progress: bool | None = None) -> Path:
    """Run the whole protocol (module docstring) and write the run directory.

    Parameters
    ----------
    config : dict or None
        Parameters (validated by :func:`granflow.config.make_config` before any work).
    out_dir : str or Path
        Run directory. If it holds a checkpoint of the same configuration the run resumes; if
        it holds a complete run of the same configuration nothing is done.
    progress : bool, optional
        Progress bar on stderr (default: the ``progress`` parameter).

    Returns
    -------
    Path
        The run directory.

    Raises
    ------
    granflow.config.ConfigError
        Bad parameters, or a run directory that belongs to another configuration
        (:class:`CheckpointError`: a damaged run.json or checkpoint, naming the file).
    granflow._io.OutputPathError, granflow._memory.MemoryEstimateError
        ``out_dir`` empty, a file or not writable; the run would not fit in memory.
    granflow.dem.system.BlowUpError
        The integration blew up; the message names the step. The last checkpoint is intact.
    Interrupted
        SIGINT or SIGTERM; a checkpoint of that moment was written.
    """
    cfg = make_config(config)
    out = check_output_dir(out_dir)
    rj = out / schema.RUN_JSON
    if rj.exists():
        try:
            done = json.loads(rj.read_text())
            problem = None if isinstance(done, dict) else "not a JSON object"
        except (OSError, ValueError) as exc:
            problem = f"not readable as JSON ({exc})"
        if problem:
            raise CheckpointError(
                f"{rj}: {problem}; expected the run.json of a complete run: use another --out, "
                "or remove the damaged run.json"
            )
        if done.get("complete") and _result_config(done.get("parameters", {})) == json.loads(
            json.dumps(_result_config(cfg))
        ):
            return out
        raise ConfigError(
            f"run directory {str(out)!r} already holds a run of another configuration; "
            "use another --out"
        )
    parts = run_memory_estimate(cfg)
    check_memory(sum(parts.values()), f"the run (N = {cfg['N']})", parts)
    out.mkdir(parents=True, exist_ok=True)
    runner = _Runner(cfg, out)
    if not runner.resume():
        runner.fresh()
    runner.loop(cfg["progress"] if progress is None else progress)
    return runner.finish()
