"""Column names of the profile tables and the regions of the cell used by every study table.

Distances are measured from the wall-disk centres: the bottom wall at ``y = 0`` and the top
wall at ``y_top`` (the mean height of the top-wall disk centres over the run's snapshots,
column ``y_top`` of the study tables).

``bulk``
    farther than ``bulk_margin`` from both walls (default 15 d: this project's choice, not the
    paper's, which only says that the wall zones are about 10 d wide).
``bottom`` / ``top``
    within ``wall_zone`` of that wall (default 10 d, the paper's size of the wall zones) and at
    least ``edge`` away from it.
``interior``
    at least ``edge`` away from both walls (``edge`` defaults to 1 d: the layer of the wall
    disks themselves, where the window is partly empty, is left out).
"""

from dataclasses import dataclass

import numpy as np
import pandas as pd

from granflow.cg.fields import ENERGY_FIELDS
from granflow.cg.fields import FIELDS as CG_FIELDS

#: the profile fields of ``granflow average`` (each has a ``<name>_se`` column; the energy
#: fields only for runs with the contacts' energy terms)
FIELDS = list(CG_FIELDS) + list(ENERGY_FIELDS)
SE_FIELDS = [f"{f}_se" for f in FIELDS]
#: identify one profile (one averaging of one run)
PROFILE_KEYS = ["V_top", "seed", "window", "kernel", "method"]

#: solid density: a disk of diameter d has mass d^2, so rho_s = m / (pi d^2 / 4) = 4 / pi
RHO_SOLID = 4.0 / np.pi


@dataclass(frozen=True)
class Regions:
    """Region widths, in units of d (see the module docstring)."""

    bulk_margin: float = 15.0
    wall_zone: float = 10.0
    edge: float = 1.0

    @classmethod
    def from_config(cls, cfg: dict | None) -> "Regions":
        cfg = cfg or {}
        return cls(**{k: float(cfg[k]) for k in ("bulk_margin", "wall_zone", "edge") if k in cfg})

    @staticmethod
    def distance(y, y_top):
        """Distance from the nearer wall, and from the bottom and top walls."""
        y = np.asarray(y, dtype=float)
        y_top = np.asarray(y_top, dtype=float)
        return np.minimum(y, y_top - y), y, y_top - y

    def mask(self, region: str, y, y_top, extra: float = 0.0) -> np.ndarray:
        """Boolean mask of ``y`` in ``region``; ``extra`` widens the excluded edge (e.g. W/2)."""
        dmin, dbot, dtop = self.distance(y, y_top)
        edge = self.edge + extra
        if region == "bulk":
            return dmin > self.bulk_margin
        if region == "interior":
            return dmin >= edge
        if region == "bottom":
            return (dbot >= edge) & (dbot <= self.wall_zone) & (dtop > dbot)
        if region == "top":
            return (dtop >= edge) & (dtop <= self.wall_zone) & (dbot >= dtop)
        raise ValueError(f"unknown region {region!r}: use bulk, interior, bottom or top")

    def check_has_bulk(self, y_top: float) -> None:
        """Refuse a margin that leaves no bulk in a cell of height ``y_top``."""
        if y_top <= 2 * self.bulk_margin:
            raise ValueError(
                f"analysis.bulk_margin = {self.bulk_margin} d leaves no bulk in a cell of height "
                f"y_top = {y_top:.2f} d: choose bulk_margin < {y_top / 2:.2f}"
            )


def require_columns(df: pd.DataFrame, columns, what: str) -> None:
    """Raise ``KeyError`` naming the missing columns of ``df``."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise KeyError(f"{what}: missing column(s) {missing}")
