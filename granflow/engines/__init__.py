"""The simulation engines of ``granflow simulate --engine``: granflow's own DEM
(:mod:`granflow.dem.runner`) and LAMMPS (:mod:`granflow.engines.lammps`). Both write the same
run directory (docs/workflow.md, docs/interop.md)."""

#: the engines ``granflow simulate --engine`` and the workflow's ``engine`` key accept
ENGINES = ("granflow", "lammps")
