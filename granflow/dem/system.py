"""The DEM state (disk arrays, wall, neighbour list) and the Python side of the kernels.

:class:`System` owns every array the kernels of :mod:`granflow.dem.kernels` work on,
validates and allocates, and calls them; :class:`granflow.dem.simulation.Simulation` builds one
from a config. A :class:`System` can also be built directly from arrays (tests do this, e.g.
a periodic box without walls, a binary collision).

The kernels keep disks in *slots* (flowing disks re-sorted by cell at every list build,
``ids[slot]`` their ids); every public accessor (``x``, ``vx``, ``fx``, ``mass``, ...,
:meth:`System.contacts`, :meth:`System.neighbour_pairs`) speaks disk ids and returns copies.

The complete state is :meth:`System.state_dict` (plain NumPy arrays and scalars): restoring it
with :meth:`System.from_state_dict` continues bit-identically.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from granflow.dem import kernels as K
from granflow.dem._sync import SYNC_SIZE

#: most neighbours j > i of one disk within r_i + r_j + skin (more: list overflow error)
ROW_WIDTH = 16
#: capacity of the neighbour list, entries per disk (dense packings need about 3-4)
LIST_CAPACITY = 8
# [0]: use the one-region driver (K._advance_par) with threads; [1]: its check-ins that failed
# in a row (the threading layer did not run the threads at once: that call took one region per
# phase, K._advance, instead). After 3 failures in a row every later call takes K._advance.
_ONE_REGION = [True, 0]
#: failed check-ins in a row after which the one-region driver is no longer tried
CHECKIN_FAILURES_MAX = 3


class BlowUpError(RuntimeError):
    """The integration became unphysical (NaN, overlap above the limit, list overflow)."""

    def __init__(self, message, step):
        super().__init__(message)
        self.step = step


_MESSAGES = {
    K.ERR_NAN: "non-finite position or velocity",
    K.ERR_OVERLAP: "overlap above 10 % of a radius",
    K.ERR_ROW_OVERFLOW: "neighbour list overflow (too many neighbours of one disk)",
    K.ERR_EXTENT: "disks spread over more than 1e6 d in y",
}

_ARRAYS = (
    "P", "F", "smass", "ids", "x0top", "wall", "par", "ctr", "rstart", "nbr", "nbi", "EH", "PF",
    "tstart", "tidx", "frng", "bnd", "bstart", "xref", "yref",
)  # fmt: skip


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
    """

    def __init__(
        self, *, x, y, vx, vy, omega, radius, mass, n_flow, n_bottom, L_x, k_n, k_t, e_n, mu,
        gamma_t, P0, g_p, V_top, dt, skin, H=None, overlap_limit=0.1, width=ROW_WIDTH,
    ):  # fmt: skip
        f64 = np.float64
        cols = {}
        for name, a in (("x", x), ("y", y), ("vx", vx), ("vy", vy), ("omega", omega),
                        ("radius", radius), ("mass", mass)):  # fmt: skip
            cols[name] = np.array(a, f64, ndmin=1)
        n = cols["x"].shape[0]
        for name, a in cols.items():
            if a.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},)")
        if np.any(cols["radius"] <= 0) or np.any(cols["mass"] <= 0):
            raise ValueError("radius and mass must be positive")
        nf, nb = int(n_flow), int(n_bottom)
        if not (0 <= nf <= n and 0 <= nb <= n - nf):
            raise ValueError("n_flow and n_bottom do not fit the arrays")
        self.nf, self.nb, self.it0, self.n = nf, nb, nf + nb, n
        self.L_x = float(L_x)
        self.P = np.zeros((n, 8))
        self.F = np.zeros((n, 4))
        self.smass = cols["mass"].copy()
        self.ids = np.arange(n, dtype=np.int64)
        xw = np.mod(cols["x"], self.L_x)
        xw[xw >= self.L_x] = 0.0
        self.P[:, K.X] = xw
        self.P[:, K.Y] = cols["y"]
        self.P[:nf, K.VX] = cols["vx"][:nf]
        self.P[:nf, K.VY] = cols["vy"][:nf]
        self.P[:nf, K.OM] = cols["omega"][:nf]
        self.P[:, K.R] = cols["radius"]
        self.P[:nf, K.IM] = 1.0 / self.smass[:nf]
        self.P[:nf, K.II] = 2.0 / (self.smass[:nf] * cols["radius"][:nf] ** 2)
        self.P[self.it0 :, K.VX] = V_top
        self.x0top = self.P[self.it0 :, K.X].copy()
        self.wall = np.zeros(K.NWALL)
        if H is None:
            H = float(self.P[self.it0, K.Y]) if n > self.it0 else 0.0
        self.wall[K.W_H] = H
        self.P[self.it0 :, K.Y] = H
        self.par = np.zeros(K.NPAR)
        p = self.par
        p[K.P_DT] = dt
        p[K.P_LX] = self.L_x
        p[K.P_KN] = k_n
        p[K.P_KT] = k_t
        p[K.P_GT] = gamma_t
        p[K.P_MU] = mu
        p[K.P_P0] = P0
        p[K.P_VTOP] = V_top
        p[K.P_SKIN] = skin
        p[K.P_GNC] = K.damping_coefficient_factor(e_n)
        p[K.P_OVLIM] = overlap_limit
        p[K.P_CELL] = 2.0 * float(self.radius.max()) + skin
        self.set_g_p(g_p)
        self.set_prep_law(g_p, 1.0)
        if self.L_x < 3 * p[K.P_CELL]:
            raise ValueError(f"L_x must be >= 3 (2 r_max + skin) = {3 * p[K.P_CELL]:g}")
        self.ctr = np.zeros(K.NCTR, np.int64)
        self.W = int(width)
        cap = max(64, LIST_CAPACITY * n)
        self.rstart = np.zeros(n + 1, np.int64)
        self.nbr = np.zeros(cap, np.int32)
        self.nbi = np.zeros(cap, np.int32)
        self.EH = np.zeros((2, cap))
        self.PF = np.zeros((3, cap))
        self.tstart = np.zeros(n + 1, np.int64)
        self.tidx = np.zeros(cap, np.int64)
        # one force range per thread, resized by advance() to the thread count in use
        self.frng = np.zeros(2, np.int64)
        self.bnd = np.zeros(n, np.int64)
        self.bstart = np.zeros(2, np.int64)
        self.xref = np.zeros(n)
        self.yref = np.zeros(n)
        status = K._init_forces(
            nf, self.it0, self.P, self.F, self.smass, self.ids, self.x0top, self.wall, self.par,
            self.W,
            self.rstart, self.nbr, self.nbi, self.EH, self.PF, self.tstart, self.tidx, self.frng,
            self.bnd, self.bstart, self.xref, self.yref,
        )  # fmt: skip
        self._check(status)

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

    x = property(lambda self: self._by_id(self.P, K.X), doc="x in [0, L_x), by id (copy)")
    y = property(lambda self: self._by_id(self.P, K.Y), doc="y, by id (copy)")
    vx = property(lambda self: self._by_id(self.P, K.VX), doc="x velocity, by id (copy)")
    vy = property(lambda self: self._by_id(self.P, K.VY), doc="y velocity, by id (copy)")
    omega = property(lambda self: self._by_id(self.P, K.OM), doc="angular velocity, by id")
    radius = property(lambda self: self._by_id(self.P, K.R), doc="radius, by id (copy)")
    inv_m = property(lambda self: self._by_id(self.P, K.IM), doc="1/m, 0 for wall disks, by id")
    inv_I = property(lambda self: self._by_id(self.P, K.II), doc="1/I, 0 for wall disks, by id")
    fx = property(lambda self: self._by_id(self.F, K.FX), doc="x force, by id (copy)")
    fy = property(lambda self: self._by_id(self.F, K.FY), doc="y force, by id (copy)")
    torque = property(lambda self: self._by_id(self.F, K.TQ), doc="torque, by id (copy)")
    mass = property(lambda self: self.smass[self.slots()], doc="mass, by id (copy)")

    def build_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (x, y) by id at the last list build."""
        slot = self.slots()
        return self.xref[slot], self.yref[slot]

    # ------------------------------------------------------------------ list entries (slots)
    hist = property(lambda self: self.EH[K.EHIST], doc="tangential springs of the list")
    gn = property(lambda self: self.EH[K.EGN], doc="gamma_n of the list entries")
    pfx = property(lambda self: self.PF[0], doc="x force of each list entry")
    pfy = property(lambda self: self.PF[1], doc="y force of each list entry")
    pft = property(lambda self: self.PF[2], doc="tangential force of each list entry")

    # ------------------------------------------------------------------ parameters
    def set_g_p(self, g_p: float) -> None:
        """Set the wall damping g_p (``inf``: wall height fixed)."""
        self.par[K.P_KH] = 0.0 if math.isinf(g_p) else self.L_x / float(g_p)
        self.par[K.P_GP] = float(g_p)

    def set_prep_law(self, g_fast: float, tau: float) -> None:
        """Mode 2: g_p seen by P_w fluctuations (the paper's) and the averaging time of P_w."""
        self.par[K.P_KHF] = 0.0 if math.isinf(g_fast) else self.L_x / float(g_fast)
        self.par[K.P_FILT] = min(1.0, self.par[K.P_DT] / float(tau))

    def set_compression_speed(self, v: float) -> None:
        """Prescribed dH/dt in ``mode=1``."""
        self.par[K.P_VCOMP] = v

    # ------------------------------------------------------------------ stepping
    @property
    def step(self) -> int:
        return int(self.ctr[K.C_STEP])

    @property
    def t(self) -> float:
        return self.step * float(self.par[K.P_DT])

    @property
    def dt(self) -> float:
        return float(self.par[K.P_DT])

    @property
    def H(self) -> float:
        return float(self.wall[K.W_H])

    @property
    def n_builds(self) -> int:
        return int(self.ctr[K.C_BUILDS])

    def _check(self, status):
        if status in _MESSAGES:
            step = int(self.ctr[K.C_ERRSTEP])
            raise BlowUpError(f"DEM blow-up at step {step}: {_MESSAGES[status]}", step)

    def advance(self, nsteps: int, *, mode: int = 0, ts_every: int = 0):
        """Advance ``nsteps`` steps: :func:`granflow.dem.kernels._advance_par` (one parallel
        region) with several numba threads, :func:`granflow.dem.kernels._advance` with one, or
        when the threads could not all start at once (after 3 such calls in a row, always).
        Both give the same result bit for bit.

        Parameters
        ----------
        nsteps : int
            Steps to take.
        mode : int
            Wall law (:func:`granflow.dem.kernels._wall_update`): 0 the paper's explicit
            pressure control, 1 prescribed dH/dt, 2 the preparation law: the mean of P_w moves the
            wall with the current g_p, its fluctuations with the one of :meth:`set_prep_law`.
        ts_every : int
            Record a timeseries row at every step that is a multiple of it (0: never).

        Returns
        -------
        ts : ndarray, shape (rows, 8)
            Timeseries rows (columns :data:`granflow.dem.kernels.TS_COLUMNS`).

        Raises
        ------
        BlowUpError
            NaN, overlap above the limit or list overflow; names the step.
        """
        nsteps = int(nsteps)
        nts = nsteps // ts_every + 1 if ts_every > 0 else 0
        ts = np.zeros((max(nts, 1), len(K.TS_COLUMNS)))
        nth = numba.get_num_threads()
        self._set_force_ranges(nth)
        args = (
            nsteps, int(mode), nth, self.nf, self.it0, self.P, self.F, self.smass, self.ids,
            self.x0top, self.wall, self.par, self.ctr, self.W, self.rstart, self.nbr, self.nbi,
            self.EH, self.PF, self.tstart, self.tidx, self.frng, self.bnd, self.bstart, self.xref,
            self.yref, int(ts_every), ts, nts,
        )  # fmt: skip
        status = K.NOT_RUN
        if nth > 1 and _ONE_REGION[0] and _ONE_REGION[1] < CHECKIN_FAILURES_MAX:
            bufs = self._one_region_buffers(nth)
            out = bufs[3]
            K._advance_par(*args, *bufs)
            status, rows = int(out[0]), int(out[2])
            # NOT_RUN: the threads did not all start in time (nothing changed): per-phase now
            _ONE_REGION[1] = _ONE_REGION[1] + 1 if status == K.NOT_RUN else 0
        if status == K.NOT_RUN:
            status, _done, rows = K._advance(*args)
        self._check(status)
        return ts[:rows]

    def _one_region_buffers(self, nth: int) -> tuple:
        """Fresh synchronisation arrays and the list-build workspace of
        :func:`granflow.dem.kernels._advance_par` (its last arguments, in order)."""
        n, cap = self.n, self.nbr.shape[0]
        ws = getattr(self, "_workspace", None)
        if ws is None or ws[1].shape[0] != n or ws[6].shape[0] != cap:
            i64 = np.int64
            ws = (
                np.empty(max(1024, 4 * n), i64),  # cell starts (more cells: serial build)
                np.empty(n, i64),  # cell items
                np.empty(n, i64),  # permutation
                np.empty(n, i64),  # row lengths
                np.empty(n * self.W, np.int32),  # rows
                np.empty(n + 1, i64),  # old row starts
                np.empty(cap, np.int32),  # old partners
                np.empty(cap),  # old springs
                np.zeros(8, i64),  # cell-grid info
            )
            self._workspace = ws
        blocks = cap // K.PAIR_BLOCK + 2  # per force range
        return (
            np.zeros(SYNC_SIZE, np.int64),
            np.zeros(nth * K.RED_STRIDE, np.int64),
            np.zeros(nth * blocks, np.int64),
            np.array([K.NOT_RUN, 0, 0], np.int64),
            *ws,
        )

    def _set_force_ranges(self, nth: int) -> None:
        """One force range per thread (:func:`granflow.dem.kernels._set_ranges`); the split
        does not change the result, only which thread sums what."""
        if self.frng.shape[0] != nth + 1:
            self.frng = np.zeros(nth + 1, np.int64)
            self.bstart = np.zeros(nth + 1, np.int64)
            K._set_ranges(self.nf, self.rstart, self.nbi, self.tstart, self.tidx, self.frng,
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
        ci, cf = self.contacts()
        kn, kt = self.par[K.P_KN], self.par[K.P_KT]
        e = 0.5 * kn * np.sum(cf[:, 6] ** 2)
        if kt > 0:
            e += 0.5 * np.sum(cf[:, 5] ** 2) / kt
        return float(e)

    def pressure_on_wall(self) -> float:
        """P_w: normal force per length the grains push the top wall up with (current step)."""
        return float(np.sum(self.fy[self.it0 :]) / self.L_x)

    def contacts(self):
        """Current contacts with :func:`granflow.dem.kernels._contacts`.

        Returns
        -------
        pq : ndarray (nc, 2) int32
            Disk ids p < q.
        f : ndarray (nc, 7) float64
            fx, fy (force ON p BY q), lx, ly (x_q - x_p, minimum image), fn, ft, overlap.
        """
        m = int(self.rstart[-1])
        out_i = np.empty((max(m, 1), 2), np.int32)
        out_f = np.empty((max(m, 1), 7))
        c = K._contacts(self.P, self.par, self.rstart, self.nbr, self.PF, out_i, out_f)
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
        """Rebuild a :class:`System` from :meth:`state_dict` output (no recomputation)."""
        missing = [name for name in _ARRAYS if name not in d]
        if missing:
            raise ValueError(
                f"state lacks {', '.join(missing)}: it was written by a granflow with another "
                "DEM array layout; rerun from the configuration"
            )
        self = cls.__new__(cls)
        for name in _ARRAYS:
            setattr(self, name, np.ascontiguousarray(d[name]).copy())
        nf, nb, W = (int(v) for v in d["meta"])
        self.nf, self.nb, self.it0, self.n, self.W = nf, nb, nf + nb, self.P.shape[0], W
        self.L_x = float(self.par[K.P_LX])
        return self
