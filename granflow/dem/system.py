"""The DEM state and the Python side of its kernels.

:class:`System` owns every array the kernels work on (the structures of
:mod:`granflow.dem.state`), validates and allocates, and calls the step sequence
(:func:`granflow.dem.step._advance`) on one thread or, with several, through the
one-region driver (:func:`granflow.dem.step._advance_par`). A :class:`System` can be built
directly from arrays (tests do this, e.g. a periodic box without walls, a binary collision);
:class:`granflow.dem.simulation.Simulation` builds one from a config.

The kernels keep disks in *slots* (flowing disks re-sorted by cell at every list build,
``ids[slot]`` their ids); every public accessor (``x``, ``vx``, ``fx``, ``mass``, ...,
:meth:`System.contacts`, :meth:`System.neighbour_pairs`) speaks disk ids and returns copies.

The complete state is :meth:`System.state_dict` (plain NumPy arrays, records and scalars):
restoring it with :meth:`System.from_state_dict` continues bit-identically.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numba
import numpy as np

from granflow.config import min_L_x
from granflow.dem import state as S
from granflow.dem.contact import damping_coefficient_factor
from granflow.dem.diagnostics import CONTACT_FLOAT_COLUMNS, TS_COLUMNS, _contacts
from granflow.dem.neighbours import BuildSpace
from granflow.dem.parallel.ranges import _set_ranges
from granflow.dem.parallel.sync import RED_STRIDE, SYNC_SIZE
from granflow.dem.step import PHASES, _advance, _advance_par, _init_forces
from granflow.dem.wall import WallLaw

#: most neighbours j > i of one disk within r_i + r_j + skin (more: list overflow error)
ROW_WIDTH = 16
#: capacity of the neighbour list, entries per disk (dense packings need about 3-4)
LIST_CAPACITY = 8
#: failed check-ins of the one-region driver in a row after which a System stops trying it
#: (the threading layer cannot run its threads at once; every call then runs on 1 thread)
CHECKIN_FAILURES_MAX = 3


class BlowUpError(RuntimeError):
    """The integration became unphysical (NaN, overlap above the limit, list overflow)."""

    def __init__(self, message, step):
        super().__init__(message)
        self.step = step


#: the arrays of a System, by the names its state (and a checkpoint) holds them under: ``smass``
#: the masses by slot (:class:`granflow.dem.state.Disks` ``mass``), ``EH`` and ``PF`` the list
#: entries' springs and gamma_n and their pair forces (:mod:`granflow.dem.state`)
_ARRAYS = (
    "P", "F", "smass", "ids", "x0top", "wall", "par", "ctr", "rstart", "nbr", "nbi", "EH", "PF",
    "tstart", "tidx", "frng", "bnd", "bstart", "xref", "yref",
)  # fmt: skip
_RECORDS = {"par": S.PARAMS, "wall": S.WALL, "ctr": S.COUNTERS}


class System:
    """Disks between two bumpy walls, periodic in x (walls optional).

    Parameters
    ----------
    x, y, vx, vy, omega, radius, mass : array_like, shape (n,)
        Disks ordered flowing, bottom wall, top wall. Wall disks keep their prescribed motion:
        bottom at rest, top at ``(V_top, dH/dt)`` with centres at ``y = H``.
    n_flow, n_bottom : int
        Number of flowing and of bottom-wall disks (the rest are top-wall disks).
    L_x, k_n, k_t, e_n, mu, gamma_t, P0, g_p, V_top, dt, skin : float
        Model parameters (see :mod:`granflow.config`). ``g_p = inf`` keeps H fixed.
    H : float, optional
        Initial top-wall height (default: y of the top-wall disks, 0 without top wall).
    overlap_limit : float
        Blow-up when an overlap exceeds this fraction of the smaller radius.
    energy_ledger : bool
        Keep the energy ledger's contact channels every step (default; docs/dem.md, "The
        energy ledger"). False: the same trajectory, bit for bit, without their per-step sums
        (the channels stay 0).
    """

    def __init__(self, state: dict):
        """A system from its arrays, as :meth:`state_dict` returns them (copied, not
        recomputed; :meth:`from_disks` builds them from disks). Also reads the parameter, wall
        and counter records of earlier granflow versions (plain vectors with the same fields in
        order, or records with fewer fields: the others 0, e.g. the paper's wall law)."""
        missing = [name for name in (*_ARRAYS, "meta") if name not in state]
        if missing:
            raise ValueError(
                f"state lacks {', '.join(missing)}: it was written by a granflow with another "
                "DEM array layout; rerun from the configuration"
            )
        for name in _ARRAYS:
            arr = np.ascontiguousarray(state[name]).copy()
            if name in _RECORDS and arr.dtype != _RECORDS[name]:
                arr = S.as_record(_RECORDS[name], arr)
            if name == "EH" and arr.shape[0] < 3:  # saved before the ledger: no DASH row
                arr = np.concatenate([arr, np.zeros((3 - arr.shape[0], arr.shape[1]))])
            setattr(self, name, arr)
        nf, nb, W = (int(v) for v in state["meta"])
        self.nf, self.nb, self.it0, self.n, self.W = nf, nb, nf + nb, self.P.shape[0], W
        self.L_x = self.param("L_x")
        self.checkin_failures = 0
        self._build_space = None

    @classmethod
    def from_disks(
        cls, *, x, y, vx, vy, omega, radius, mass, n_flow, n_bottom, L_x, k_n, k_t, e_n, mu,
        gamma_t, P0, g_p, V_top, dt, skin, H=None, overlap_limit=0.1, width=ROW_WIDTH,
        energy_ledger=True,
    ) -> System:  # fmt: skip
        """A system of the given disks at rest in their springs: list built, forces F_0
        (parameters in the class docstring)."""
        a = SimpleNamespace()  # the arrays of state_dict(), built here
        cols = {}
        for name, v in (("x", x), ("y", y), ("vx", vx), ("vy", vy), ("omega", omega),
                        ("radius", radius), ("mass", mass)):  # fmt: skip
            cols[name] = np.array(v, np.float64, ndmin=1)
        n = cols["x"].shape[0]
        for name, v in cols.items():
            if v.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {v.shape}")
        if np.any(cols["radius"] <= 0) or np.any(cols["mass"] <= 0):
            raise ValueError("radius and mass must be positive")
        nf, nb = int(n_flow), int(n_bottom)
        if not (0 <= nf <= n and 0 <= nb <= n - nf):
            raise ValueError(f"n_flow = {nf} and n_bottom = {nb} do not fit {n} disks")
        it0 = nf + nb
        a.L_x = float(L_x)
        a.P = np.zeros((n, 8))
        a.F = np.zeros((n, 4))
        a.smass = cols["mass"].copy()
        a.ids = np.arange(n, dtype=np.int64)
        xw = np.mod(cols["x"], a.L_x)
        xw[xw >= a.L_x] = 0.0
        P = a.P
        P[:, S.X] = xw
        P[:, S.Y] = cols["y"]
        P[:nf, S.VX] = cols["vx"][:nf]
        P[:nf, S.VY] = cols["vy"][:nf]
        P[:nf, S.OM] = cols["omega"][:nf]
        P[:, S.R] = cols["radius"]
        P[:nf, S.IM] = 1.0 / a.smass[:nf]
        P[:nf, S.II] = 2.0 / (a.smass[:nf] * cols["radius"][:nf] ** 2)
        P[it0:, S.VX] = V_top
        a.x0top = P[it0:, S.X].copy()
        if H is None:
            H = float(P[it0, S.Y]) if n > it0 else 0.0
        a.wall = S.record(S.WALL, {"H": H})
        P[it0:, S.Y] = H
        d_max = 2.0 * float(cols["radius"].max())
        cell = d_max + skin
        a.par = S.record(S.PARAMS, dict(
            dt=dt, L_x=a.L_x, k_n=k_n, k_t=k_t, gamma_t=gamma_t, mu=mu, P0=P0, V_top=V_top,
            skin=skin, damping=damping_coefficient_factor(e_n), overlap_limit=overlap_limit,
            cell=cell, ledger_off=0 if energy_ledger else 1,
        ))  # fmt: skip
        if a.L_x < min_L_x(d_max, skin):
            raise ValueError(f"L_x = {a.L_x:g} must be >= 3 (2 r_max + skin) = {3 * cell:g}")
        a.ctr = S.record(S.COUNTERS)
        a.W = int(width)
        cap = max(64, LIST_CAPACITY * n)
        a.rstart = np.zeros(n + 1, np.int64)
        a.nbr = np.zeros(cap, np.int32)
        a.nbi = np.zeros(cap, np.int32)
        a.EH = np.zeros((3, cap))
        a.PF = np.zeros((3, cap))
        a.tstart = np.zeros(n + 1, np.int64)
        a.tidx = np.zeros(cap, np.int64)
        # one force range per thread, resized by advance() to the thread count in use
        a.frng = np.zeros(2, np.int64)
        a.bnd = np.zeros(n, np.int64)
        a.bstart = np.zeros(2, np.int64)
        a.xref = np.zeros(n)
        a.yref = np.zeros(n)
        a.meta = np.array([nf, nb, a.W], np.int64)
        system = cls(vars(a))
        system.set_g_p(g_p)
        system.set_prep_law(g_p, 1.0)
        system._check(_init_forces(system.state(), system._work(1)))
        return system

    # ------------------------------------------------------------------ kernel structures
    def state(self) -> S.State:
        """The arrays as the named structures the kernels take (views, not copies)."""
        disks = S.Disks(self.nf, self.it0, self.P, self.F, self.smass, self.ids, self.x0top)
        nl = S.NeighbourList(self.W, self.rstart, self.nbr, self.nbi, self.EH, self.PF,
                             self.tstart, self.tidx, self.xref, self.yref)  # fmt: skip
        rg = S.Ranges(self.frng, self.bnd, self.bstart)
        return S.State(disks, self.par, self.wall, self.ctr, nl, rg)

    def _work(self, nth: int, prof=None) -> S.Work:
        """Buffers of one call: the list-build workspace (kept) and fresh synchronisation."""
        n, cap = self.n, self.nbr.shape[0]
        bs = self._build_space
        if bs is None or bs.perm.shape[0] != n or bs.old_nbr.shape[0] != cap:
            i64 = np.int64
            bs = BuildSpace(
                citems=np.empty(n, i64), perm=np.empty(n, i64), row_len=np.empty(n, i64),
                tmp=np.empty(n * self.W, np.int32), old_start=np.empty(n + 1, i64),
                old_nbr=np.empty(cap, np.int32), old_hist=np.empty((2, cap)),
            )  # fmt: skip
            self._build_space = bs
        return S.Work(
            bs,
            np.zeros(SYNC_SIZE if nth > 1 else 1, np.int64),
            np.zeros(nth * RED_STRIDE if nth > 1 else 1, np.int64),
            np.array([S.NOT_RUN, 0, 0], np.int64),
            np.zeros((0, len(PHASES)), np.int64) if prof is None else prof,
            np.zeros((2, nth, S.LEDGER_ROWS), np.int64),
        )

    # ------------------------------------------------------------------ disk data by id
    # The kernels keep the flowing disks sorted by cell (slots, re-sorted at every list build);
    # these accessors return copies in disk-id order. ``ids[slot]`` is the id in a slot.
    def slots(self) -> np.ndarray:
        """Slot of every disk id, shape (n,)."""
        slot = np.empty(self.n, np.int64)
        slot[self.ids] = np.arange(self.n)
        return slot

    def _by_id(self, a, col):
        return a[self.slots(), col]

    x = property(lambda self: self._by_id(self.P, S.X), doc="x in [0, L_x), by id (copy)")
    y = property(lambda self: self._by_id(self.P, S.Y), doc="y, by id (copy)")
    vx = property(lambda self: self._by_id(self.P, S.VX), doc="x velocity, by id (copy)")
    vy = property(lambda self: self._by_id(self.P, S.VY), doc="y velocity, by id (copy)")
    omega = property(lambda self: self._by_id(self.P, S.OM), doc="angular velocity, by id")
    radius = property(lambda self: self._by_id(self.P, S.R), doc="radius, by id (copy)")
    inv_m = property(lambda self: self._by_id(self.P, S.IM), doc="1/m, 0 for wall disks, by id")
    inv_I = property(lambda self: self._by_id(self.P, S.II), doc="1/I, 0 for wall disks, by id")
    fx = property(lambda self: self._by_id(self.F, S.FX), doc="x force, by id (copy)")
    fy = property(lambda self: self._by_id(self.F, S.FY), doc="y force, by id (copy)")
    torque = property(lambda self: self._by_id(self.F, S.TQ), doc="torque, by id (copy)")
    mass = property(lambda self: self.smass[self.slots()], doc="mass, by id (copy)")

    def build_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (x, y) by id at the last list build."""
        slot = self.slots()
        return self.xref[slot], self.yref[slot]

    def set_velocity(self, disk_id: int, vx: float, vy: float) -> None:
        """Set the velocity of one flowing disk (tests and scripted perturbations)."""
        slot = int(self.slots()[disk_id])
        if slot >= self.nf:
            raise ValueError(f"disk {disk_id} is a wall disk; its motion is prescribed")
        self.P[slot, S.VX] = vx
        self.P[slot, S.VY] = vy

    # ------------------------------------------------------------------ list entries (slots)
    hist = property(lambda self: self.EH[S.HIST], doc="tangential springs of the list")

    # ------------------------------------------------------------------ parameters
    def param(self, name: str) -> float:
        """A field of the parameter record (:data:`granflow.dem.state.PARAMS`)."""
        return float(self.par[name][0])

    @property
    def wall_law(self) -> WallLaw:
        """How the top wall moves (the parameter record's ``wall_law``)."""
        return WallLaw(int(self.par["wall_law"][0]))

    def set_wall_law(self, law: WallLaw | int, *, g_p: float | None = None,
                     g_fast: float | None = None, tau: float | None = None) -> None:  # fmt: skip
        """How the top wall moves from the next step on (:class:`granflow.dem.wall.WallLaw`),
        with, where given, its g_p (:meth:`set_g_p`) and, for :attr:`WallLaw.PREPARATION`, the
        g_p of the fluctuations and the averaging time of P_w (:meth:`set_prep_law`). The law
        and its parameters are held in the parameter record, saved with the state."""
        self.par["wall_law"] = int(WallLaw(int(law)))
        if g_p is not None:
            self.set_g_p(g_p)
        if (g_fast is None) != (tau is None):
            raise ValueError("g_fast and tau are set together")
        if g_fast is not None:
            self.set_prep_law(g_fast, tau)

    def set_g_p(self, g_p: float) -> None:
        """Set the wall damping g_p (``inf``: wall height fixed)."""
        self.par["L_over_g_p"] = 0.0 if math.isinf(g_p) else self.L_x / float(g_p)
        self.par["g_p"] = float(g_p)

    def set_prep_law(self, g_fast: float, tau: float) -> None:
        """:attr:`WallLaw.PREPARATION`: g_p seen by the P_w fluctuations (the paper's) and
        the averaging time of P_w."""
        self.par["L_over_g_fast"] = 0.0 if math.isinf(g_fast) else self.L_x / float(g_fast)
        self.par["filter"] = min(1.0, self.param("dt") / float(tau))

    def set_compression_speed(self, v: float) -> None:
        """Prescribed dH/dt of :attr:`WallLaw.PRESCRIBED`."""
        self.par["compress_speed"] = v

    def set_shear_speed(self, v_top: float) -> None:
        """V_top of the top wall from the next step on."""
        self.par["V_top"] = v_top

    # ------------------------------------------------------------------ stepping
    step = property(lambda self: int(self.ctr["step"][0]), doc="steps done")
    dt = property(lambda self: self.param("dt"), doc="time step")
    t = property(lambda self: self.step * self.dt, doc="simulation time")
    H = property(lambda self: float(self.wall["H"][0]), doc="height of the top wall")
    n_builds = property(lambda self: int(self.ctr["builds"][0]), doc="list builds so far")

    def _check(self, status):
        if status != S.OK:
            step = int(self.ctr["error_step"][0])
            raise BlowUpError(
                f"DEM blow-up at step {step}: {S.error_message(status, self.par[0])}", step
            )

    def advance(self, nsteps: int, *, ts_every: int = 0, threads: int | None = None,
                profile: np.ndarray | None = None):  # fmt: skip
        """Advance ``nsteps`` steps (:func:`granflow.dem.step._advance`) with the wall law set
        (:meth:`set_wall_law`; the paper's unless set).

        Parameters
        ----------
        nsteps : int
            Steps to take.
        ts_every : int
            Record a timeseries row at every step that is a multiple of it (0: never).
        threads : int, optional
            1: the serial driver; more: the one-region driver on that many numba threads
            (default: ``numba.get_num_threads()``). If its threads cannot all run at once
            the call runs on 1 thread (after ``CHECKIN_FAILURES_MAX`` such calls in a row,
            every later one). The result is the same bit for bit.
        profile : ndarray (threads, len(PHASES)) int64, optional
            Cycles spent per thread and phase of :data:`granflow.dem.step.PHASES` are
            added to it.

        Returns
        -------
        ts : ndarray, shape (rows, len(TS_COLUMNS))
            Timeseries rows (columns :data:`granflow.dem.diagnostics.TS_COLUMNS`).

        Raises
        ------
        BlowUpError
            NaN, overlap above the limit or list overflow; names the step.
        """
        nsteps = int(nsteps)
        ts_every = int(ts_every)
        nts = nsteps // ts_every + 1 if ts_every > 0 else 0
        ts = np.zeros((max(nts, 1), len(TS_COLUMNS)))
        nth = numba.get_num_threads() if threads is None else int(threads)
        if not 1 <= nth <= numba.config.NUMBA_NUM_THREADS:
            raise ValueError(
                f"threads must be between 1 and NUMBA_NUM_THREADS = "
                f"{numba.config.NUMBA_NUM_THREADS}, got {threads}"
            )
        if profile is not None and profile.shape != (nth, len(PHASES)):
            raise ValueError(f"profile must have shape ({nth}, {len(PHASES)})")
        status = S.NOT_RUN
        if nth > 1 and self.checkin_failures < CHECKIN_FAILURES_MAX:
            if numba.get_num_threads() != nth:
                numba.set_num_threads(nth)
            self._set_force_ranges(nth)
            w = self._work(nth, profile)
            _advance_par(nth, nsteps, ts_every, self.state(), w, ts)
            status, rows = int(w.out[0]), int(w.out[2])
            # NOT_RUN: the threads did not all start in time (nothing changed): 1 thread now
            self.checkin_failures = self.checkin_failures + 1 if status == S.NOT_RUN else 0
        if status == S.NOT_RUN:
            self._set_force_ranges(1)
            status, _done, rows = _advance(0, 1, nsteps, ts_every, self.state(),
                                           self._work(1, profile), ts)  # fmt: skip
        self._check(status)
        return ts[:rows]

    def _set_force_ranges(self, nth: int) -> None:
        """One force range per thread (:func:`granflow.dem.parallel.ranges._set_ranges`); the
        split does not change the result, only which thread sums what."""
        if self.frng.shape[0] != nth + 1:
            self.frng = np.zeros(nth + 1, np.int64)
            self.bstart = np.zeros(nth + 1, np.int64)
            _set_ranges(self.nf, self.rstart, self.nbi, self.tstart, self.tidx, self.frng,
                        self.bnd, self.bstart)  # fmt: skip

    # ------------------------------------------------------------------ diagnostics
    def kinetic_energy(self) -> tuple[float, float]:
        """Translational and rotational kinetic energy of the flowing disks."""
        nf = self.nf
        m = self.mass[:nf]
        ket = float(np.sum(0.5 * m * (self.vx[:nf] ** 2 + self.vy[:nf] ** 2)))
        ker = float(np.sum(0.25 * m * self.radius[:nf] ** 2 * self.omega[:nf] ** 2))
        return ket, ker

    def elastic_energy(self) -> float:
        """Energy stored in the normal and tangential springs of the current contacts."""
        _pq, f = self.contacts()
        return float(np.sum(f[:, 10]) + np.sum(f[:, 11]))

    def contacts(self):
        """Current contacts (:func:`granflow.dem.diagnostics._contacts`).

        Returns
        -------
        pq : ndarray (nc, 2) int32
            Disk ids p < q.
        f : ndarray (nc, 12) float64
            fx, fy (force ON p BY q), lx, ly (x_q - x_p, minimum image), fn, ft, overlap, and
            the energy terms power_n, power_t, power_slip, energy_n, energy_t
            (:func:`granflow.dem.contact._energy_terms`; columns
            :data:`granflow.dem.diagnostics.CONTACT_FLOAT_COLUMNS`).
        """
        m = int(self.rstart[-1])
        out_i = np.empty((max(m, 1), 2), np.int32)
        out_f = np.empty((max(m, 1), len(CONTACT_FLOAT_COLUMNS)))
        c = _contacts(self.P, self.F, self.par, self.state().nl, out_i, out_f)
        pq, f = self.ids[out_i[:c]].astype(np.int32), out_f[:c]
        # slots to ids: p < q again, the force on (and branch from) the other disk
        swap = pq[:, 0] > pq[:, 1]
        pq[swap] = pq[swap][:, ::-1]
        f[swap, 0:4] *= -1.0
        return pq, f

    def neighbour_pairs(self) -> np.ndarray:
        """All pairs of disk ids (p, q), p < q, in the Verlet list, shape (m, 2)."""
        rows = np.repeat(np.arange(self.n), np.diff(self.rstart))
        pairs = self.ids[np.column_stack([rows, self.nbr[: self.rstart[-1]]])]
        return np.sort(pairs, axis=1).astype(np.int64)

    # ------------------------------------------------------------------ checkpoint state
    def state_dict(self) -> dict:
        """Every array and scalar needed to continue bit-identically."""
        d = {name: getattr(self, name).copy() for name in _ARRAYS}
        d["meta"] = np.array([self.nf, self.nb, self.W], np.int64)
        return d

    @classmethod
    def from_state_dict(cls, d) -> System:
        """The system of :meth:`state_dict` output (the same as ``System(d)``)."""
        return cls(d)
