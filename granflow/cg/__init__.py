"""Coarse graining of run directories (Artoni & Richard, PRE 91, 032202, 2015).

Averages the arrays of a run directory that :func:`granflow.rundir.read_run` (the one reader of
the contract of :mod:`granflow.schema`) returns: :func:`average` and :func:`layering` take that
:class:`~granflow.rundir.Run`, never a path; never imports the simulator.

Public API
----------
:func:`average`
    profiles of every field, per window, kernel and method, with blocking errors;
:func:`layering`
    solid fraction on lines, slices and windows (paper Fig. 7);
:func:`block_se`
    Flyvbjerg-Petersen blocking standard error;
:class:`~granflow.cg.stream.SnapshotChunks`, :func:`~granflow.cg.stream.open_run`
    a large run averaged by snapshot chunks in bounded memory.

2D and 3D runs (``read_run(path, dimensions=(2, 3))``): :data:`FIELDS`, :data:`FIELDS_3D`.

See docs/cg.md for fields, units and sign conventions.
"""

from granflow.cg.blocking import block_se
from granflow.cg.fields import FIELDS, FIELDS_3D, average
from granflow.cg.layering import LAYERING_FIELDS, layering

__all__ = [
    "FIELDS",
    "FIELDS_3D",
    "LAYERING_FIELDS",
    "average",
    "block_se",
    "layering",
]
