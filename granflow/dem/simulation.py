"""A plane-shear system built from a config.

Public API
----------
:class:`Simulation`
    ``Simulation(config)`` builds the initial state of :mod:`granflow.dem.setup`;
    ``Simulation.from_checkpoint(config, arrays)`` continues a saved one;
    ``.advance(nsteps)`` steps with the current wall law (the paper's ``g_p`` unless a stage
    changed it: :meth:`granflow.dem.system.System.set_wall_law`) and writes nothing;
    ``.n_particles`` (all disks, walls included), ``.step``, ``.t``, ``.system`` (the
    :class:`granflow.dem.system.System`); ``.particles_frame`` and ``.contacts_frame``, the
    current state as rows of the run directory's tables.

The whole protocol of a run, into a run directory, is :func:`granflow.dem.runner.run`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from granflow import schema
from granflow._numba import set_threads
from granflow.config import make_config
from granflow.dem.setup import initial_state, state_from_file
from granflow.dem.system import System


class Simulation:
    """One plane-shear system built from a config (see module docstring).

    Parameters
    ----------
    config : dict
        Parameters; validated with :func:`granflow.config.make_config` (missing ones default).
    """

    def __init__(self, config: dict | None = None, *, system: System | None = None,
                 kind: np.ndarray | None = None):  # fmt: skip
        self.config = make_config(config)
        cfg = self.config
        set_threads(cfg["threads"])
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
            energy_ledger=cfg["energy_ledger"],
        )  # fmt: skip

    @classmethod
    def from_checkpoint(cls, config: dict, arrays: dict) -> Simulation:
        """The simulation saved by :meth:`checkpoint_arrays`, continuing bit-identically.

        ``config`` is validated as in the constructor; ``arrays`` are the saved arrays (the
        :meth:`granflow.dem.system.System.state_dict` entries, the wall law among its
        parameters, and ``kind``). Raises KeyError / ValueError when the arrays are not a state
        this granflow can continue."""
        arrays = dict(arrays)
        kind = np.asarray(arrays.pop("kind"))
        system = System.from_state_dict(arrays)
        if kind.shape != (system.n,):
            raise ValueError(f"kind has shape {kind.shape}, expected ({system.n},)")
        return cls(config, system=system, kind=kind)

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
        return self.system.advance(nsteps, ts_every=ts_every)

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
        """The current contacts as rows of ``contacts.parquet`` (schema.CONTACT_COLUMNS, then
        the energy terms schema.CONTACT_ENERGY_COLUMNS)."""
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
            "power_n": f[:, 7],
            "power_t": f[:, 8],
            "power_slip": f[:, 9],
            "energy_n": f[:, 10],
            "energy_t": f[:, 11],
        }
        cols = {**schema.CONTACT_COLUMNS, **schema.CONTACT_ENERGY_COLUMNS}
        return pd.DataFrame({c: np.asarray(data[c], dt) for c, dt in cols.items()})
