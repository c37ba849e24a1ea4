# The paper's study with LAMMPS as the engine (issue 26; docs/interop.md, "LAMMPS as the
# engine"): the same sweep, cell, protocol and analysis as workflow/config/config.yaml, over
# which snakemake merges this file when run from the repository root:
#   pip install -e '.[lammps]'
#   snakemake -j2 --configfile workflow/config/paper_lammps.yaml
# Its outputs go to results_lammps/, next to granflow's own study in results/, for the
# side-by-side comparison. Each simulation runs on `resources.simulate.threads` MPI ranks (1:
# two runs at a time on 2 cores, as granflow's).
results: results_lammps
engine: lammps
