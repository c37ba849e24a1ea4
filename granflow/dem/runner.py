"""The protocol of a run: preparation, steady state, production, the run directory.

:func:`run` runs the whole protocol into a run directory; :class:`_Runner` is the protocol as a
resumable state machine over :class:`granflow.dem.simulation.Simulation`, its stages one table
(:data:`PHASES`), its checkpoints plain arrays and protocol state saved and loaded by
:mod:`granflow.dem.checkpoint`. The chain of the driver: :mod:`granflow.dem.cli` ->
:mod:`granflow.dem.runner` -> {:mod:`granflow.dem.simulation`, :mod:`granflow.dem.checkpoint`}.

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
   while the mean relaxes fast. It runs until the stationarity test below passes and
   ``|<P_w>/P0 - 1|`` is at most ``prep_tol_P`` or twice the error of the window's mean (at
   least ``prep_time``, at most ``prep_max_time``).
2. ``steady``: the production wall law (below); the stationarity test is applied at the end
   of every block (at least ``steady_min_time`` and one test window, at most
   ``steady_max_time``; where the production law is the preparation's own, ``filtered`` with
   ``production_g_p = prep_g_p``, the stage continues the preparation's dynamics and its
   window may reach back into it: at least ``steady_min_time``). The time it passes is the
   steady-state time; if it never passes, production starts anyway with a warning and
   run.json says ``"reached": false``.
3. ``production``: ``t_production``; snapshot ``k = 0, 1, ...`` at
   ``t_steady + (k+1) snapshot_interval``.

The wall law of stages 2 and 3 is ``production_wall``: ``paper``, the paper's ``g_p`` with the
explicit law ``dH/dt = (P_w - P0) L_x / g_p`` (with the paper's g_p the wall barely moves in a
production: ``<P_w> - P0 = (g_p / L_x) (H_end - H_start) / t_production`` exactly, so each
run's pressure is what its preparation left), or ``filtered``, the preparation law with
``production_g_p``: the same relation holds with the soft g on the running mean, so ``<P_w>``
converges to P0 as 1/t_production (a pressure-imposed production, as in da Cruz et al. 2005,
used by the rheology study).

Stationarity test (:func:`granflow.dem.protocol.stationarity_test`): at the end of a block,
the last ``steady_nblocks`` blocks of length ``steady_block`` of the stage's timeseries (one
row per ``timeseries_interval``); a least-squares line through the block means of the total
kinetic energy (translational + rotational, flowing disks) and one through those of H. Each
drift fails the test when it is significant (slope beyond Student's 95 % quantile of its
error from the scatter about the line) and not negligible: a kinetic-energy change over the
window above ``steady_tol_ke`` (relative), an H drift whose pressure offset under the
stage's wall law (dH/dt = (P_w - P0) L_x / g; in the steady stage always the paper's g_p, also
with the filtered production wall, whose soft g would accept a compaction that moves the solid
fraction by percents over a long production) is above ``steady_tol_P`` P0. With the paper's g_p
a pressure off P0 by 0.2 P0 moves H by only 4e-4 d per time unit, but that drift is resolved.

Checkpoints: every ``checkpoint_interval_s`` wall seconds (at a chunk boundary) the complete
state goes to ``OUT/checkpoint/`` (:func:`granflow.dem.checkpoint.save`: the simulation's
arrays, wall law included, and the timeseries in ``state_<step>.npz``, snapshots since the last
checkpoint in numbered Parquet chunks, then ``meta.json`` last with the protocol state: stage,
its first step, snapshots taken, the run.json record; all atomic). Running the same
command again resumes from it; since the kernels are split-invariant and deterministic, the
result is bit-identical to an uninterrupted run. The checkpoint is removed once the run
directory is complete (``run.json`` is written last). SIGINT (Ctrl-C) or SIGTERM stops the run
at the end of the current chunk of steps after writing a checkpoint of that moment
(:class:`Interrupted`); a second signal stops at once, leaving the previous checkpoint.

Before any work :func:`run` refuses an ``out_dir`` that is empty, a file or not writable, or a
directory of files that are not a run of granflow (:class:`granflow._io.OutputPathError`), a
damaged ``run.json`` or checkpoint (:class:`granflow.dem.checkpoint.CheckpointError`, naming
the file) and a run whose memory estimate (:func:`granflow.config.run_memory_estimate`)
exceeds the available memory (:class:`granflow._memory.MemoryEstimateError`). While it runs,
``out_dir`` is locked (:class:`granflow._io.DirectoryLock`): a second ``run`` into it fails at
once (:class:`granflow._io.OutputInUseError`).
"""

from __future__ import annotations

import math
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np

from granflow import schema
from granflow._io import (
    DirectoryLock,
    check_output_dir,
    staged_files,
    write_json_atomic,
    write_parquet_atomic,
)
from granflow._memory import check_memory
from granflow._numba import set_threads
from granflow.config import ConfigError, make_config, run_memory_estimate, wall_extent
from granflow.dem import checkpoint
from granflow.dem.checkpoint import CHECKPOINT_DIR
from granflow.dem.diagnostics import TS_COLUMNS, TS_STATE_COLUMNS
from granflow.dem.ledger import closure
from granflow.dem.outdir import existing_run
from granflow.dem.parallel.governor import ThreadGovernor
from granflow.dem.protocol import (
    PREP_TIMESERIES,
    _concat_parquet,
    _result_config,
    _steps,
    compression_test,
    is_stationary,
    production_drift,
    run_metadata,
    stationarity_test,
    timeseries_frame,
)
from granflow.dem.simulation import Simulation
from granflow.dem.wall import WallLaw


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
        Bad parameters (``dimension`` 3: granflow's DEM is 2D), or a run directory that
        belongs to another configuration (:class:`granflow.dem.checkpoint.CheckpointError`:
        a damaged run.json or checkpoint, naming the file).
    granflow._io.OutputPathError, granflow._memory.MemoryEstimateError
        ``out_dir`` empty, a file or not writable, a directory of other files, or locked by
        another run (:class:`granflow._io.OutputInUseError`); the run would not fit in memory.
    granflow.dem.system.BlowUpError
        The integration blew up; the message names the step. A checkpoint written before it
        is kept.
    Interrupted
        SIGINT or SIGTERM; a checkpoint of that moment was written.
    """
    cfg = make_config(config)
    if cfg["dimension"] != 2:
        raise ConfigError(
            f"parameter 'dimension' = {cfg['dimension']!r}: granflow's own DEM simulates disks "
            "(dimension 2) only; run spheres with --engine lammps (docs/interop.md, 'LAMMPS as "
            "the engine', '3D')"
        )
    out = check_output_dir(out_dir)
    if existing_run(out, cfg):
        return out
    parts = run_memory_estimate(cfg)
    check_memory(sum(parts.values()), f"the run (N = {cfg['N']})", parts)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with DirectoryLock(out):
            if existing_run(out, cfg):  # completed by another process meanwhile
                return out
            runner = _Runner(cfg, out)
            if not runner.resume():
                runner.fresh()
            runner.loop(cfg["progress"] if progress is None else progress)
            return runner.finish()
    finally:
        if created:  # a failure before anything was kept leaves no empty directory
            try:
                out.rmdir()
            except OSError:
                pass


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


# ---------------------------------------------------------------------------- the stages
def _g_compress(cfg: dict) -> float:
    """The unloaded wall comes down at ``prep_compress_speed`` (g = P0 L_x / speed; 3D:
    P0 L_x L_z / speed, :func:`granflow.config.wall_extent`)."""
    return cfg["P0"] * wall_extent(cfg) / cfg["prep_compress_speed"]


def _g_prep(cfg: dict) -> float:
    return cfg["prep_g_p"]


def _g_production(cfg: dict) -> float | None:
    """``production_wall``: 'filtered' is the preparation law with ``production_g_p``."""
    return cfg["production_g_p"] if cfg["production_wall"] == "filtered" else None


class _Phase(NamedTuple):
    """One stage of the protocol (module docstring)."""

    #: config key of the interval between its decision points
    every: str
    #: config key of its shortest duration (None: none)
    shortest: str | None
    #: config key of its longest duration (None: ``t_production`` in whole snapshot intervals)
    longest: str | None
    #: g_p of the running mean under the preparation (split) law, from the config; None: the
    #: paper's law
    g_soft: object
    #: the :class:`_Runner` method deciding at a decision point: None to go on, else what the
    #: stage's run.json record adds on leaving it
    decide: str
    #: the stage after it
    next: str
    #: where its timeseries rows go: the attribute of :class:`_Runner` (``ts_prep`` is the
    #: preparation's table, ``ts_prod`` the production's)
    timeseries: str = "ts_prep"


#: the protocol's stages in order, and all that differs between them
PHASES = {
    "compress": _Phase(every="steady_block", shortest=None, longest="prep_max_time",
                       g_soft=_g_compress, decide="_compressed", next="prep"),
    "prep": _Phase(every="steady_block", shortest="prep_time", longest="prep_max_time",
                   g_soft=_g_prep, decide="_prepared", next="steady"),
    "steady": _Phase(every="steady_block", shortest="steady_min_time",
                     longest="steady_max_time", g_soft=_g_production, decide="_steady",
                     next="production"),
    "production": _Phase(every="snapshot_interval", shortest=None, longest=None,
                         g_soft=_g_production, decide="_snapshot", next="done",
                         timeseries="ts_prod"),
}  # fmt: skip
#: the run.json record of each wall law of a stage
_WALL_RECORD = {
    WallLaw.PAPER: "dH/dt = (P_w - P0) L_x / g_p",
    WallLaw.PREPARATION: "dH/dt = (Pbar - P0) L_x / g_p + (P_w - Pbar) L_x / g_p(paper), Pbar "
    "= running mean of P_w over prep_filter_time",
}
#: the arrays of a checkpoint besides the simulation's
_TS_ARRAYS = ("ts_prep", "ts_prod")


def _stack(rows) -> np.ndarray:
    if not rows:
        return np.zeros((0, len(TS_COLUMNS)))
    return np.concatenate(rows, axis=0)


class _Runner:
    """The protocol of :func:`run` as a resumable state machine (stages: :data:`PHASES`).

    Its state: the simulation ``sim``, the stage ``phase`` and its first step ``phase_start``,
    the timeseries rows ``ts_prep`` / ``ts_prod``, the snapshots taken ``snap_done`` (those
    since the last checkpoint in ``pending``, the earlier ones in the checkpoint's ``chunks``)
    and ``info``, the record run.json is made of."""

    def __init__(self, cfg: dict, out_dir: Path):
        self.cfg = cfg
        self.out = out_dir
        self.ckdir = out_dir / CHECKPOINT_DIR
        self.dt = cfg["dt"]
        self.ts_every = _steps(cfg["timeseries_interval"], self.dt)
        self.snap_steps = _steps(cfg["snapshot_interval"], self.dt)
        self.nsnap = max(1, int(round(cfg["t_production"] / cfg["snapshot_interval"])))

    # ---------------------------------------------------------------- fresh / resume
    def fresh(self):
        self.sim = Simulation(self.cfg)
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
            "init_state": self.sim.init_source,
        }
        # a saved state is a prepared one: straight to the steady-state test, whose window
        # also lets seeds branched from one state part ways
        self._enter("steady" if self.cfg["init_state"] else "compress")

    def _protocol_state(self) -> dict:
        """What a checkpoint holds of the protocol besides the arrays (JSON)."""
        return {"phase": self.phase, "phase_start": self.phase_start,
                "snap_done": self.snap_done, "info": self.info}  # fmt: skip

    def checkpoint(self):
        """Save the complete state (:func:`granflow.dem.checkpoint.save`)."""
        ts_prep, ts_prod = _stack(self.ts_prep), _stack(self.ts_prod)
        self.ts_prep = [ts_prep] if len(ts_prep) else []
        self.ts_prod = [ts_prod] if len(ts_prod) else []
        arrays = {**self.sim.checkpoint_arrays(), "ts_prep": ts_prep, "ts_prod": ts_prod}
        self.chunks = checkpoint.save(
            self.ckdir, _result_config(self.cfg), arrays, self._protocol_state(),
            step=self.sim.step, chunks=self.chunks, snapshots=self.pending,
        )  # fmt: skip
        self.pending = []

    def resume(self) -> bool:
        """Continue from the checkpoint in the run directory, if there is one."""
        ck = checkpoint.load(self.ckdir, _result_config(self.cfg), arrays=_TS_ARRAYS)
        if ck is None:
            return False
        arrays = dict(ck.arrays)
        ts = [arrays.pop(name) for name in _TS_ARRAYS]
        try:
            self.sim = Simulation.from_checkpoint(self.cfg, arrays)
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            what = f"not a state this granflow can continue ({exc})"
            raise checkpoint.damaged(self.ckdir, ck.state_path, what) from None
        p = ck.protocol
        try:
            self.phase, self.phase_start = p["phase"], int(p["phase_start"])
            self.snap_done, self.info = int(p["snap_done"]), p["info"]
            PHASES[self.phase]
        except (KeyError, TypeError, ValueError) as exc:
            what = f"protocol state not one of this granflow ({exc!r})"
            raise checkpoint.damaged(self.ckdir, self.ckdir / checkpoint.META, what) from None
        self.ts_prep, self.ts_prod = ([a] if len(a) else [] for a in ts)
        self.chunks = ck.chunks
        self.pending = []
        return True

    # ---------------------------------------------------------------- stages
    def _enter(self, phase):
        """Start stage ``phase``: its wall law on the simulation, its run.json record."""
        cfg = self.cfg
        sys_ = self.sim.system
        self.phase = phase
        self.phase_start = sys_.step
        rec = self.info["phases"][phase] = {"t_start": sys_.t, "H_start": sys_.H}
        g_soft = PHASES[phase].g_soft(cfg)
        if g_soft is None:
            sys_.set_wall_law(WallLaw.PAPER, g_p=cfg["g_p"])
            rec.update(g_p=cfg["g_p"], wall_law=_WALL_RECORD[WallLaw.PAPER])
        else:
            sys_.set_wall_law(WallLaw.PREPARATION, g_p=g_soft, g_fast=cfg["g_p"],
                              tau=cfg["prep_filter_time"])  # fmt: skip
            rec.update(g_p=g_soft, filter_time=cfg["prep_filter_time"],
                       wall_law=_WALL_RECORD[WallLaw.PREPARATION])  # fmt: skip

    def _continues_prep(self) -> bool:
        """Whether the current stage is a steady stage under the preparation's wall law."""
        phases = self.info["phases"]
        if self.phase != "steady" or "prep" not in phases:
            return False
        keys = ("g_p", "filter_time", "wall_law")
        return all(phases["prep"].get(k) == phases["steady"].get(k) for k in keys)

    def _leave(self, phase, **extra):
        sys_ = self.sim.system
        self.info["phases"][phase].update({"t_end": sys_.t, "H_end": sys_.H, **extra})

    def _every(self) -> int:
        """Steps between the decision points of the current stage."""
        return _steps(self.cfg[PHASES[self.phase].every], self.dt)

    def _max_steps(self) -> int:
        """Longest duration of the current stage, in steps."""
        longest = PHASES[self.phase].longest
        if longest is None:
            return self.nsnap * self.snap_steps
        return _steps(self.cfg[longest], self.dt)

    def _next_stop(self):
        """Step of the next decision point of the current stage."""
        rel = self.sim.step - self.phase_start
        every = self._every()
        nxt = (rel // every + 1) * every
        return self.phase_start + min(nxt, max(self._max_steps(), every))

    def _decide(self):
        """Called at a decision point: the stage's decision (:data:`PHASES`), and on leaving it
        the next stage."""
        rel = self.sim.step - self.phase_start
        ts = _stack(self.ts_prep)
        self.ts_prep = [ts] if len(ts) else []
        spec = PHASES[self.phase]
        extra = getattr(self, spec.decide)(ts, rel)
        if extra is None:
            return
        self._leave(self.phase, **extra)
        if spec.next == "done":
            self.phase = "done"
        else:
            self._enter(spec.next)

    def _compressed(self, ts, rel):
        """``compress``: H has stopped decreasing (or the stage's longest duration)."""
        cfg = self.cfg
        stat = compression_test(ts, self.sim.t, cfg["steady_block"])
        ok = stat is not None and stat["H_drop"] <= cfg["steady_tol_H"]
        if ok or rel >= self._max_steps():
            return {"criterion_met": bool(ok), "test": stat}
        return None

    def _window_test(self, ts, rel, g):
        """The stationarity test of the current stage's last window, the H drift judged by the
        pressure offset it implies under ``g``, its verdict in ``stationary``; None before the
        stage's shortest duration and one window (or without enough rows)."""
        cfg = self.cfg
        window = cfg["steady_block"] * cfg["steady_nblocks"]
        # the window lies inside the stage, except where the steady stage moves the wall
        # by the preparation's own law (production_wall = 'filtered' with the
        # preparation's g): then the two are one dynamics and the window reaches back
        if self._continues_prep():
            window = 0.0
        if rel * self.dt < max(cfg[PHASES[self.phase].shortest], window) - 1e-9:
            return None
        stat = stationarity_test(ts, self.sim.t, cfg["steady_block"], cfg["steady_nblocks"],
                                 L_over_g=wall_extent(cfg) / g, P0=cfg["P0"],
                                 V_top=cfg["V_top"], L_x=wall_extent(cfg))  # fmt: skip
        if stat is not None:
            stat["stationary"] = is_stationary(stat, cfg)
        return stat

    def _prepared(self, ts, rel):
        """``prep``: stationary under the stage's own wall, and ``<P_w>`` = P0 within
        ``prep_tol_P`` or twice the error of the window's mean."""
        cfg = self.cfg
        stat = self._window_test(ts, rel, self.info["phases"]["prep"]["g_p"])
        ok = False
        if stat is not None:
            off = abs(stat["P_w"] - 1.0)
            ok = stat["stationary"] and off <= max(cfg["prep_tol_P"], 2.0 * stat["P_w_se"])
        if not (ok or rel >= self._max_steps()):
            return None
        if not ok:
            print("granflow simulate: warning: preparation did not meet its criterion within "
                  f"prep_max_time = {cfg['prep_max_time']:g}", file=sys.stderr)  # fmt: skip
        return {"criterion_met": bool(ok), "test": stat}

    def _steady(self, ts, rel):
        """``steady``: stationary, the H drift judged under the paper's wall also when
        production_wall = 'filtered' (the soft law would accept a compaction that changes the
        solid fraction by percents over a long production); the steady-state record."""
        cfg = self.cfg
        sys_ = self.sim.system
        stat = self._window_test(ts, rel, cfg["g_p"])
        ok = stat is not None and stat["stationary"]
        if not (ok or rel >= self._max_steps()):
            return None
        self.info["steady_state"] = {"reached": bool(ok), "t": sys_.t, "step": sys_.step,
                                     "H": sys_.H, "test": stat}  # fmt: skip
        if not ok:
            print(f"granflow simulate: warning: steady-state test not passed after "
                  f"steady_max_time = {cfg['steady_max_time']:g}; production starts",
                  file=sys.stderr)  # fmt: skip
        return {"criterion_met": bool(ok), "test": stat}

    def _snapshot(self, ts, rel):
        """``production``: a snapshot every ``snapshot_interval``, until all are taken."""
        if rel > 0 and rel % self.snap_steps == 0:
            k = self.snap_done
            self.pending.append((self.sim.particles_frame(k), self.sim.contacts_frame(k)))
            self.info["snapshot_times"].append(self.sim.t)
            self.snap_done += 1
        return {} if self.snap_done >= self.nsnap else None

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
                        getattr(self, PHASES[self.phase].timeseries).append(rows)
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

    def _energy_ledger(self, ts_prod: np.ndarray) -> dict:
        """The ledger's closure over the preparation's rows, the production's and the whole
        run (:func:`granflow.dem.ledger.closure`); a warning on stderr where it does not
        close (the outputs are kept, run.json says ``closes: false``)."""
        ts_prep = _stack(self.ts_prep)
        parts = {"preparation": ts_prep, "production": ts_prod,
                 "run": np.concatenate([ts_prep, ts_prod])}  # fmt: skip
        out = {name: closure(ts, self.dt) for name, ts in parts.items()}
        for name, c in out.items():
            if c is not None and not c["closes"]:
                print(f"granflow simulate: warning: {self.out}: the energy ledger of the {name} "
                      f"does not close: work in - dissipated - change of stored energy = "
                      f"{c['closure']:.4g}, {100 * c['closure_rel_turnover']:.3g} % of the "
                      f"turnover (tolerance {100 * c['tolerance_rel_turnover']:.3g} %; "
                      "run.json energy_ledger)", file=sys.stderr)  # fmt: skip
        return out

    def finish(self) -> Path:
        out = self.out
        parts = [self.ckdir / p for p, _ in self.chunks] + [p for p, _ in self.pending]
        conts = [self.ckdir / c for _, c in self.chunks] + [c for _, c in self.pending]
        ts_prod = _stack(self.ts_prod)
        drift = production_drift(ts_prod, self.cfg)
        self.info["production_drift"] = drift
        if drift is not None and not drift["stationary"]:
            if math.isfinite(drift["ke_power_ratio"]):
                how = (f"dE/dt = {100 * drift['ke_power_ratio']:+.1f} +- "
                       f"{100 * drift['ke_power_ratio_se']:.1f} % of the wall power")  # fmt: skip
            else:  # no power flows in (V_top = 0, or no wall contact): the relative rule
                how = f"E changes by {100 * drift['ke_drift']:+.1f} % over the production"
            print(f"granflow simulate: warning: the production is not steady: {how} "
                  "(run.json production.drift)", file=sys.stderr)  # fmt: skip
        # without the ledger (energy_ledger = false) run.json and the timeseries have none, as
        # for the LAMMPS engine: its channels stayed 0, they are not a ledger
        ledger_on = self.cfg["energy_ledger"]
        self.info["energy_ledger"] = self._energy_ledger(ts_prod) if ledger_on else None
        cols = TS_COLUMNS if ledger_on else TS_STATE_COLUMNS
        ts_prep = _stack(self.ts_prep)[:, : len(cols)]
        ts_prod = ts_prod[:, : len(cols)]
        names = (schema.PARTICLES, schema.CONTACTS, schema.TIMESERIES, PREP_TIMESERIES,
                 schema.RUN_JSON)  # fmt: skip
        # every file under a temporary name, renamed together, run.json last: a failure (a full
        # disk) leaves no output without run.json, and the checkpoint to continue from
        with staged_files([out / n for n in names]) as tmp:
            _concat_parquet(parts, tmp[out / schema.PARTICLES])
            _concat_parquet(conts, tmp[out / schema.CONTACTS])
            write_parquet_atomic(timeseries_frame(ts_prod, cols), tmp[out / schema.TIMESERIES])
            write_parquet_atomic(timeseries_frame(ts_prep, cols), tmp[out / PREP_TIMESERIES])
            meta = run_metadata(self.cfg, self.sim.system, self.info, self.snap_done,
                                self.ts_every * self.dt)  # fmt: skip
            write_json_atomic(tmp[out / schema.RUN_JSON], meta)
        shutil.rmtree(self.ckdir, ignore_errors=True)
        return out
