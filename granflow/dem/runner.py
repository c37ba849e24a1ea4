"""The protocol of a run: preparation, steady state, production, the run directory.

:func:`run` is ``granflow.dem.simulation.run``; :class:`_Runner` is the protocol as a
resumable state machine (its checkpoints: :mod:`granflow.dem.checkpoint`).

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
state goes to ``OUT/checkpoint/`` (state + timeseries in ``state.npz``, snapshots since the last
checkpoint in numbered Parquet chunks, then ``meta.json`` last, all atomic). Running the same
command again resumes from it; since the kernels are split-invariant and deterministic, the
result is bit-identical to an uninterrupted run. The checkpoint is removed once the run
directory is complete (``run.json`` is written last). SIGINT (Ctrl-C) or SIGTERM stops the run
at the end of the current chunk of steps after writing a checkpoint of that moment
(:class:`Interrupted`); a second signal stops at once, leaving the previous checkpoint.

Before any work :func:`run` refuses an ``out_dir`` that is empty, a file or not writable
(:class:`granflow._io.OutputPathError`), a damaged ``run.json`` or checkpoint
"""

from __future__ import annotations

import math
import shutil
import signal
import sys
import time
from pathlib import Path

import numba

from granflow import schema
from granflow._io import staged_files, write_json_atomic, write_parquet_atomic
from granflow._numba import set_threads
from granflow.dem.checkpoint import CHECKPOINT_DIR, Checkpointing
from granflow.dem.parallel.governor import ThreadGovernor
from granflow.dem.protocol import (
    PREP_TIMESERIES,
    _concat_parquet,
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


class _Runner(Checkpointing):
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
            "init_state": self.sim.init_source,
        }
        # a saved state is a prepared one: straight to the steady-state test, whose window
        # also lets seeds branched from one state part ways
        self._enter("steady" if self.cfg["init_state"] else "compress")

    def _enter(self, phase):
        cfg = self.cfg
        sys_ = self.sim.system
        self.phase = phase
        self.phase_start = sys_.step
        self.info["phases"][phase] = {"t_start": sys_.t, "H_start": sys_.H}
        # the g_p of the running mean under the preparation (split) law; None: the paper's law
        if phase == "compress":
            g_soft = cfg["P0"] * cfg["L_x"] / cfg["prep_compress_speed"]
        elif phase == "prep":
            g_soft = cfg["prep_g_p"]
        elif cfg["production_wall"] == "filtered":
            g_soft = cfg["production_g_p"]
        else:
            g_soft = None
        if g_soft is None:
            self.sim.law = WallLaw.PAPER
            sys_.set_g_p(cfg["g_p"])
            self.info["phases"][phase].update(
                g_p=cfg["g_p"], wall_law="dH/dt = (P_w - P0) L_x / g_p"
            )
        else:
            self.sim.law = WallLaw.PREPARATION
            sys_.set_g_p(g_soft)
            sys_.set_prep_law(cfg["g_p"], cfg["prep_filter_time"])
            law = (
                "dH/dt = (Pbar - P0) L_x / g_p + (P_w - Pbar) L_x / g_p(paper), Pbar = running "
                "mean of P_w over prep_filter_time"
            )
            self.info["phases"][phase].update(
                g_p=g_soft, filter_time=cfg["prep_filter_time"], wall_law=law
            )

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
            stat = compression_test(ts, sys_.t, cfg["steady_block"])
            ok = stat is not None and stat["H_drop"] <= cfg["steady_tol_H"]
            if ok or rel >= self._max_steps():
                self._leave("compress", criterion_met=bool(ok), test=stat)
                self._enter("prep")
        elif self.phase in ("prep", "steady"):
            min_t = cfg["prep_time"] if self.phase == "prep" else cfg["steady_min_time"]
            window = cfg["steady_block"] * cfg["steady_nblocks"]
            stat = None
            ok = False
            # the steady stage judges an H drift by the offset it implies under the paper's
            # wall also when production_wall = 'filtered': the soft law would accept a
            # compaction that changes the solid fraction by percents over a long production
            g = self.info["phases"][self.phase]["g_p"] if self.phase == "prep" else cfg["g_p"]
            L_over_g = cfg["L_x"] / g
            # the window lies inside the stage, except where the steady stage moves the wall
            # by the preparation's own law (production_wall = 'filtered' with the
            # preparation's g): then the two are one dynamics and the window reaches back
            if self._continues_prep():
                window = 0.0
            if rel * self.dt >= max(min_t, window) - 1e-9:
                stat = stationarity_test(ts, sys_.t, cfg["steady_block"], cfg["steady_nblocks"],
                                         L_over_g=L_over_g, P0=cfg["P0"], V_top=cfg["V_top"],
                                         L_x=cfg["L_x"])  # fmt: skip
            if stat is not None:
                ok = is_stationary(stat, cfg)
                stat["stationary"] = ok
                if self.phase == "prep":
                    off = abs(stat["P_w"] - 1.0)
                    ok = ok and off <= max(cfg["prep_tol_P"], 2.0 * stat["P_w_se"])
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
        ts_prod = self._stack(self.ts_prod)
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
        names = (schema.PARTICLES, schema.CONTACTS, schema.TIMESERIES, PREP_TIMESERIES,
                 schema.RUN_JSON)  # fmt: skip
        # every file under a temporary name, renamed together, run.json last: a failure (a full
        # disk) leaves no output without run.json, and the checkpoint to continue from
        with staged_files([out / n for n in names]) as tmp:
            _concat_parquet(parts, tmp[out / schema.PARTICLES])
            _concat_parquet(conts, tmp[out / schema.CONTACTS])
            write_parquet_atomic(timeseries_frame(ts_prod), tmp[out / schema.TIMESERIES])
            write_parquet_atomic(timeseries_frame(self._stack(self.ts_prep)),
                                 tmp[out / PREP_TIMESERIES])  # fmt: skip
            meta = run_metadata(self.cfg, self.sim.system, self.info, self.snap_done,
                                self.ts_every * self.dt)  # fmt: skip
            write_json_atomic(tmp[out / schema.RUN_JSON], meta)
        shutil.rmtree(self.ckdir, ignore_errors=True)
        return out
