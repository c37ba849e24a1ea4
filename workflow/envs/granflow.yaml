# Optional software environment of every rule (`snakemake --sdm conda`). Without --sdm conda the
# rules use the Python environment that runs snakemake (the project's .venv), which is the
# documented way. The pip line installs granflow from this checkout (path relative to this file).
channels:
  - conda-forge
dependencies:
  - python>=3.11
  - pip
  - pip:
      - -e ../..
