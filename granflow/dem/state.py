"""The named structures the DEM kernels work on, and what their fields mean.

Contract: every kernel of :mod:`granflow.dem` takes its state as the structures below (numba
accepts namedtuples of arrays and NumPy structured records) and writes into them in place;
:class:`granflow.dem.system.System` allocates them. Nothing here computes.

Disks (:class:`Disks`): flowing first (``0 <= i < nf``), then the bottom wall
(``nf <= i < it0``), then the top wall (``it0 <= i < n``; ``it0`` is its first slot). The
index is a *slot*: the flowing disks are re-sorted by cell at every list build, ``ids[slot]``
is the disk id. Per-disk data are rows (one cache line each, for the random accesses of the
pair loop):
``P[i] = (x, y, vx, vy, omega, r, 1/m, 1/I)`` (``1/m = 1/I = 0`` for wall disks) and
``F[i] = (fx, fy, torque, sum of the tangential forces)``; ``mass`` separately; ``x0top`` the
x of the top-wall disks at shift 0.

Neighbour list (:class:`NeighbourList`): a Verlet half list in CSR form. The entries ``k`` of
row ``i`` are ``rstart[i] <= k < rstart[i+1]``, ``nbi[k] = i``, ``nbr[k] = j > i``, a disk
whose centre is closer than ``r_i + r_j + skin`` (wall-wall pairs left out; at most ``W`` per
row). Per-entry data are columns (contiguous in ``k``, so the contact law vectorises):
``EH`` (the entry's history and damping) ``[HIST, k]`` the tangential spring,
``[GAMMA_N, k]`` the pair's gamma_n (:func:`granflow.dem.contact._gamma_n`, set at the list
build), ``[DASH, k]`` the normal dashpot force gamma_n v_n of the last force evaluation (for
the energy ledger's trapezoid, carried over at a build like the spring); after each force
evaluation ``PF`` (the pair forces) ``[:, k] = (fx, fy, ft)``, the force on ``i`` by ``j`` and
its tangential component. The transpose ``tidx[a]``,
``tstart[j] <= a < tstart[j+1]``, lists the entries whose second disk is ``j``, in increasing
``k``. ``xref, yref``: positions at the last build.

The whole state of a run (:class:`State`): the disks, the three records, the list and the
force ranges; the buffers of one call of the step sequence (:class:`Work`): the list build's
workspace (:class:`granflow.dem.neighbours.BuildSpace`), the synchronisation arrays of
:mod:`granflow.dem.parallel.sync` and the step profile.

Force ranges (:class:`Ranges`): the disks split into one range per thread,
``frng[r] <= i < frng[r+1]``; ``bnd[bstart[r]:bstart[r+1]]`` are the range's *boundary disks*,
those with an entry in a row of an earlier range (:mod:`granflow.dem.parallel.ranges`).

Records (one-element structured arrays, fields by name): :data:`PARAMS` (model parameters,
and the top wall's law with its parameters: the one place it is held), :data:`WALL` (the top
wall's state and the ledger's wall work), :data:`COUNTERS` (steps, list builds, the step of
an error, the ledger's contact channels).
"""

from collections import namedtuple

import numpy as np

Disks = namedtuple("Disks", "nf it0 P F mass ids x0top")
NeighbourList = namedtuple("NeighbourList", "W rstart nbr nbi EH PF tstart tidx xref yref")
Ranges = namedtuple("Ranges", "frng bnd bstart")
#: the whole state of a run: disks, parameter / wall / counter records, list, force ranges
State = namedtuple("State", "disks par wall ctr nl rg")
#: buffers of a call: list-build workspace, synchronisation (``sync``, reductions and
#: force-done flags ``red``, ``out`` = (status, steps, rows) of a parallel call) and the step
#: profile ``prof`` (cycles per thread and phase; empty: no profile); ``esum``, int64 (2,
#: threads, LEDGER_ROWS): each thread's energy-ledger sums of its last force evaluation, one
#: slot per step parity (:func:`granflow.dem.contact._range_forces`)
Work = namedtuple("Work", "bs sync red out prof esum")

# columns of P and F, rows of EH and PF
X, Y, VX, VY, OM, R, IM, II = range(8)
FX, FY, TQ, FT = range(4)
HIST, GAMMA_N, DASH = 0, 1, 2
#: a range's ledger sums of a force evaluation (``Work.esum``): the normal and tangential
#: dashpot powers, the Coulomb truncation's and the opening's discarded spring energy
E_DN, E_DT, E_SLIP, E_OPEN = range(4)
LEDGER_ROWS = 4

f8 = np.float64
PARAMS = np.dtype([
    ("dt", f8), ("L_x", f8), ("k_n", f8), ("k_t", f8), ("gamma_t", f8), ("mu", f8), ("P0", f8),
    ("L_over_g_p", f8),  # L_x / g_p (0 for g_p = inf: H fixed)
    ("V_top", f8), ("skin", f8),
    ("compress_speed", f8),  # prescribed dH/dt (WallLaw.PRESCRIBED)
    ("cell", f8),  # cell size >= 2 r_max + skin
    ("damping", f8),  # c in gamma_n = c sqrt(k_n m_eff)
    ("overlap_limit", f8),  # blow-up: overlap > overlap_limit * min(r_i, r_j)
    ("g_p", f8),
    ("L_over_g_fast", f8),  # WallLaw.PREPARATION: L_x / g_p of the fluctuations (the paper's)
    ("filter", f8),  # WallLaw.PREPARATION: dt / tau of the running mean of P_w
    ("wall_law", np.int64),  # how the top wall moves: a granflow.dem.wall.WallLaw
    # 1: no energy ledger in the force pass (config energy_ledger = false; its sums stay 0)
    ("ledger_off", np.int64),
])  # fmt: skip
WALL = np.dtype([
    ("H", f8), ("shift", f8),  # height and x shift of the top wall
    ("vH", f8),  # dH/dt of the last step
    ("P_w", f8), ("F_shear", f8),  # force per length on the top wall (y), its x force
    ("P_bar", f8),  # WallLaw.PREPARATION: running mean of P_w
    # sums over the steps since the last timeseries row (the row holds their means):
    ("P_w_sum", f8), ("F_top_sum", f8), ("F_bottom_sum", f8), ("n_sum", f8),
    # the energy ledger's wall work (granflow.dem.wall._wall_update): cumulative work of the
    # top wall on the grains in x and y up to the last moved interval, the grains' force on
    # the top wall at the last counted force evaluation and the V_top of the last move
    ("work_x", f8), ("work_y", f8), ("led_fx", f8), ("led_fy", f8), ("led_vx", f8),
])  # fmt: skip
COUNTERS = np.dtype([
    ("step", np.int64), ("builds", np.int64), ("error_step", np.int64),
    # the energy ledger's contact channels, cumulative (granflow.dem.step._add_ledger): normal
    # and tangential dashpot, Coulomb truncation, spring energy discarded at opening
    ("diss_n", f8), ("diss_t", f8), ("diss_slip", f8), ("diss_open", f8),
])  # fmt: skip

# status codes of the step sequence
OK = 0
ERR_NAN = 1
ERR_OVERLAP = 2
ERR_ROW_OVERFLOW = 3
ERR_EXTENT = 4
#: the threads of a parallel call could not all run at once (nothing was changed)
NOT_RUN = -1


def error_message(status: int, params) -> str:
    """What a status code means, with the parameters it depends on."""
    return {
        ERR_NAN: "non-finite position or velocity",
        ERR_OVERLAP: f"overlap above {float(params['overlap_limit']):g} of the smaller radius "
        "(overlap_limit)",
        ERR_ROW_OVERFLOW: "neighbour list overflow (more neighbours of one disk than the row "
        "width, or than the list capacity)",
        ERR_EXTENT: "disks spread over more than 1e6 d in y",
    }[status]


def record(dtype, values: dict | None = None) -> np.ndarray:
    """A one-element structured array of ``dtype`` (fields not given are 0)."""
    rec = np.zeros(1, dtype)
    for k, v in (values or {}).items():
        rec[k] = v
    return rec


def as_record(dtype, arr) -> np.ndarray:
    """A record of ``dtype`` from a saved one of an older layout: a structured array (the
    fields ``dtype`` shares with it; the others 0) or a plain vector (fields in order)."""
    arr = np.asarray(arr)
    rec = np.zeros(1, dtype)
    if arr.dtype.names is None:
        for k, name in enumerate(dtype.names[: arr.shape[0]]):
            rec[name] = arr[k]
    else:
        for name in dtype.names:
            if name in arr.dtype.names:
                rec[name] = arr[name]
    return rec
