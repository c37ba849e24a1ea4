"""The energy ledger of a run: its closure between two timeseries rows, and the verdict.

Contract: :func:`closure` reads timeseries rows (kernel layout, columns
:data:`granflow.dem.diagnostics.TS_COLUMNS`) and returns, between the first and the last row,
the work the walls put in, the energy dissipated by channel, the changes of the kinetic and
elastic energies, and the closure ``work in - dissipated - change of stored energy`` (absolute,
relative to the work in and relative to the turnover ``max(|work in|, dissipated)``), with
``closes`` = the relative closure within :func:`tolerance`. The columns and the derivation of
every term are in docs/dem.md ("The energy ledger") and :mod:`granflow.dem.contact`.
"""

import numpy as np

from granflow import schema
from granflow.dem.diagnostics import TS_COLUMNS

#: the ledger closes to first order in dt (docs/dem.md, "The energy ledger": 8e-4 of the
#: turnover at dt = 1e-4 on a collapsing and sheared cell); the tolerance at dt = 1e-4, ten
#: times that, scaled with dt
TOLERANCE_AT_1E_4 = 1e-2


def tolerance(dt: float) -> float:
    """Largest relative closure (of the turnover) a run with time step ``dt`` may show."""
    return TOLERANCE_AT_1E_4 * dt / 1e-4


def closure(ts: np.ndarray, dt: float) -> dict | None:
    """The ledger between the first and the last row of ``ts`` (module docstring); None for
    fewer than two rows."""
    ts = np.asarray(ts, np.float64).reshape(-1, len(TS_COLUMNS))
    if ts.shape[0] < 2:
        return None
    col = {c: i for i, c in enumerate(TS_COLUMNS)}

    def delta(name):
        return float(ts[-1, col[name]] - ts[0, col[name]])

    work = {c: delta(c) for c in schema.LEDGER_WORK}
    diss = {c: delta(c) for c in schema.LEDGER_DISSIPATION}
    stored = {c: delta(c) for c in schema.LEDGER_STORED}
    w, d, e = sum(work.values()), sum(diss.values()), sum(stored.values())
    res = w - d - e
    turnover = max(abs(w), d)
    rel = abs(res) / turnover if turnover > 0 else 0.0
    tol = tolerance(dt)
    return {
        "t_start": float(ts[0, col["t"]]),
        "t_end": float(ts[-1, col["t"]]),
        "work_in": w,
        **work,
        "dissipated": d,
        **diss,
        **{f"delta_{c}": v for c, v in stored.items()},
        "delta_stored": e,
        "closure": res,
        "closure_rel_work_in": abs(res) / abs(w) if w != 0 else None,
        "closure_rel_turnover": rel,
        "tolerance_rel_turnover": tol,
        "closes": bool(rel <= tol),
    }
