"""Coarse graining of run directories (Artoni & Richard, PRE 91, 032202, 2015).

Depends only on the run-directory contract of :mod:`granflow.schema`, never on the simulator.

Public API
----------
:func:`average`
    profiles of every field, per window, kernel and method, with blocking errors;
:func:`layering`
    solid fraction on lines, slices and windows (paper Fig. 7);
:func:`read_run`, :class:`RunDirError`
    reading and validating a run directory;
:func:`block_se`
    Flyvbjerg-Petersen blocking standard error.

See docs/cg.md for fields, units and sign conventions.
"""

from granflow.cg.blocking import block_se
from granflow.cg.fields import FIELDS, average
from granflow.cg.layering import LAYERING_FIELDS, layering
from granflow.cg.rundir import RunDirError, read_run

__all__ = [
    "FIELDS",
    "LAYERING_FIELDS",
    "RunDirError",
    "average",
    "block_se",
    "layering",
    "read_run",
]
