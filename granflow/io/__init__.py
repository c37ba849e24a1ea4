"""Other codes' runs in, pictures out: LAMMPS dumps to run directories, run directories to files
for OVITO and ParaView.

This package depends only on the run-directory contract (:mod:`granflow.schema`) and the atomic
writers of :mod:`granflow._io`, never on the simulator or the averaging.

* :mod:`granflow.io.dump` reads LAMMPS text dumps (``dump custom`` and ``dump local``, plain or
  ``.gz``) one snapshot at a time;
* :mod:`granflow.io.lammps` turns a per-atom dump and a per-contact dump into a run directory
  (``granflow import lammps``), see :func:`import_lammps`;
* :mod:`granflow.io.export` writes snapshots of a run directory as extended XYZ, LAMMPS dumps or
  VTK XML PolyData with ``.pvd`` series (``granflow export``), see :func:`export`.

Every bad input raises a subclass of :class:`~granflow.io.dump.InteropError` (a ``ValueError``):
:class:`DumpError`, :class:`LammpsImportError` or :class:`ExportError`, whose message names the
file, the line or snapshot and what was expected; the CLI prints it and exits with code 2.
"""

from granflow.io.dump import DumpError
from granflow.io.export import ExportError, export
from granflow.io.lammps import LammpsImportError, import_lammps

__all__ = ["DumpError", "ExportError", "LammpsImportError", "export", "import_lammps"]
