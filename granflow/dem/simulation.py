"""A plane-shear system built from a config, and the public entry point of a run.

Public API
----------
:class:`Simulation`
    ``Simulation(config)`` builds the initial state of :mod:`granflow.dem.setup`;
    ``Simulation.from_checkpoint(config, arrays, law)`` continues a saved one;
    ``.advance(nsteps)`` steps with the current wall law (the paper's ``g_p`` unless a phase
    changed it) and writes nothing; ``.n_particles`` (all disks, walls included), ``.step``,
    ``.t``, ``.system`` (the :class:`granflow.dem.system.System`).
:func:`run`
    ``run(config, out_dir) -> Path``: the whole protocol (:mod:`granflow.dem.runner`: the
    preparation, the steady-state test, production, checkpoints, SIGINT/SIGTERM), resumable
    from checkpoints (:mod:`granflow.dem.checkpoint`).

Before any work :func:`run` refuses an ``out_dir`` that is empty, a file or not writable, or a
directory of files that are not a run of granflow (:class:`granflow._io.OutputPathError`), a
damaged ``run.json`` or checkpoint (:class:`granflow.dem.checkpoint.CheckpointError`, naming
the file) and a run whose memory estimate (:func:`granflow.config.run_memory_estimate`)
exceeds the available memory (:class:`granflow._memory.MemoryEstimateError`). While it runs,
``out_dir`` is locked (:class:`granflow._io.DirectoryLock`): a second ``run`` into it fails at
once (:class:`granflow._io.OutputInUseError`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from granflow import schema
from granflow._io import DirectoryLock, check_output_dir
from granflow._memory import check_memory
from granflow._numba import set_threads
from granflow.config import ConfigError, make_config, run_memory_estimate
from granflow.dem.outdir import existing_run
from granflow.dem.protocol import (
    PREP_TIMESERIES,
    RESULT_INDEPENDENT,
    timeseries_frame,
)
from granflow.dem.setup import initial_state, state_from_file
from granflow.dem.system import BlowUpError, System
from granflow.dem.wall import WallLaw

__all__ = [
    "Simulation", "run", "BlowUpError", "timeseries_frame",
    "RESULT_INDEPENDENT", "PREP_TIMESERIES", "ConfigError",
]  # fmt: skip

#: names of the run's modules, importable from here (loaded on first use: they import this one)
_LAZY = {"CheckpointError": "checkpoint", "CHECKPOINT_DIR": "checkpoint", "_Runner": "runner",
         "Interrupted": "runner"}  # fmt: skip


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"granflow.dem.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class Simulation:
    """One plane-shear system built from a config (see module docstring).

    Parameters
    ----------
    config : dict
        Parameters; validated with :func:`granflow.config.make_config` (missing ones default).
    """

    def __init__(self, config: dict | None = None, *, system: System | None = None,
                 kind: np.ndarray | None = None, law: int | WallLaw = WallLaw.PAPER):  # fmt: skip
        self.config = make_config(config)
        cfg = self.config
        set_threads(cfg["threads"])
        self.law = WallLaw(int(law))
        self.init_source = None
        if system is not None:  # a saved state (from_checkpoint)
            self.system, self.kind = system, np.asarray(kind)
            return
        init = state_from_file(cfg) if cfg["init_state"] else initial_state(cfg)
        self.init_source = init.get("source")  # where it came from (None: the lattice)
        self.kind = init["kind"]
        self.system = System.from_disks(
            x=init["x"], y=init["y"], vx=init["vx"], vy=init["vy"], omega=init["omega"],
            radius=init["radius"], mass=init["mass"], n_flow=init["n_flow"],
            n_bottom=init["n_bottom"], L_x=cfg["L_x"], k_n=cfg["k_n"], k_t=cfg["k_t"],
            e_n=cfg["e_n"], mu=cfg["mu"], gamma_t=cfg["gamma_t"], P0=cfg["P0"], g_p=cfg["g_p"],
            V_top=cfg["V_top"], dt=cfg["dt"], skin=cfg["skin"], H=init["H"],
        )  # fmt: skip

    @classmethod
    def from_checkpoint(cls, config: dict, arrays: dict, law: int | WallLaw) -> Simulation:
        """The simulation saved by :meth:`checkpoint_arrays`, continuing bit-identically.

        ``config`` is validated as in the constructor; ``arrays`` are the saved arrays (the
        :meth:`granflow.dem.system.System.state_dict` entries and ``kind``); ``law`` the wall
        law in use. Raises KeyError / ValueError when the arrays are not a state this granflow
        can continue."""
        arrays = dict(arrays)
        kind = np.asarray(arrays.pop("kind"))
        system = System.from_state_dict(arrays)
        if kind.shape != (system.n,):
            raise ValueError(f"kind has shape {kind.shape}, expected ({system.n},)")
        return cls(config, system=system, kind=kind, law=law)

    def checkpoint_arrays(self) -> dict:
        """Every array needed to continue (:meth:`from_checkpoint`): the system's state and
        the disks' kinds."""
        d = self.system.state_dict()
        d["kind"] = self.kind.copy()
        return d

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


def run(config: dict | None, out_dir, *, progress: bool | None = None) -> Path:
    """Run the whole protocol (:mod:`granflow.dem.runner`) and write the run directory.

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
        ``out_dir`` empty, a file or not writable, a directory of other files, or locked by
        another run (:class:`granflow._io.OutputInUseError`); the run would not fit in memory.
    granflow.dem.system.BlowUpError
        The integration blew up; the message names the step. A checkpoint written before it
        is kept.
    Interrupted
        SIGINT or SIGTERM; a checkpoint of that moment was written.
    """
    cfg = make_config(config)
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
            from granflow.dem.runner import _Runner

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
