# The paper's study (Artoni & Richard 2015, section IV): granflow's defaults are the paper's
# system (L_x = 60 d, N chosen for H ~ 84 d at V_top = 100, k_n = 1e5, e_n = 0.5, mu = 0.5, ...).
# Validated against workflow/schemas/config.schema.yaml (see there for every key).

results: results           # root of every output, relative to the working directory
# the simulate rule's engine: granflow's DEM, or lammps (pip install -e '.[lammps]': the same
# protocol and cell with LAMMPS under `mpirun -np threads`; docs/workflow.md#engines)
engine: granflow

V_top: [1, 10, 100]        # top-wall velocities, d sqrt(P0/m)
seeds: [1, 2, 3]

# extra `granflow simulate --set key=value` parameters for every run (V_top, seed and threads
# are set by the workflow); empty: the simulator's (paper) defaults
simulate:
  progress: false          # no progress bar in the log files
  # every run at its imposed pressure (docs/dem.md#production-wall): production and the steady
  # stage move the wall with the preparation's filtered law, the running mean of P_w with
  # production_g_p (L_x / g = 0.2: relaxation ~1 time unit at V_top = 1, ~150 at V_top = 100),
  # its fluctuations with the paper's g_p as before; <P_w> = P0 up to (g / L_x) dH / T
  production_wall: filtered
  production_g_p: 300
  # with the wall following the slow compaction in production the preparation only has to be
  # stationary by the drift tests: at least 20 time units instead of 150
  prep_time: 20
  # a denser initial lattice: a shorter compression (the loose lattice's gas holds the wall)
  init_fill: 1.0
  init_spacing: 1.2
  # the stationarity test on 12 blocks of 4: a 48-unit window resolves dE/dt to ~1 % of the
  # wall power (24 units: +-3.4 % at V_top = 100; docs/dem.md, "Stationarity test"); the steady
  # stage continues the preparation's window (same wall law)
  steady_block: 4
  prep_max_time: 200

# more `--set` parameters for the runs of one V_top (keys: V_top values of the sweep)
simulate_by_V_top:
  # V_top = 100 relaxes over ~10^3 time units (slip layers grow at both walls): its runs start
  # from the shipped relaxed states (docs/workflow.md#relaxed-starting-states), seed s from
  # snapshot s - 1, with velocity noise of std 0.5 so that the seeds part ways; production
  # twice as long as at V_top = 1, 10 for the rapid flow's noisier fields (512 snapshots)
  100:
    init_state: workflow/states/V100.parquet
    init_velocity: 0.5
    steady_max_time: 96
    t_production: 256

# `snakemake -j2 relaxed_states` regenerates the relaxed states under results/states/ (one
# ~2400-unit run per V_top, about an hour at V_top = 100 on 2 cores): the study's settings
# of that V_top without init_state, then these
relax:
  V_top: [100]
  seed: 1
  simulate: {init_velocity: 1.0, steady_block: 2, prep_max_time: 400, steady_max_time: 200,
             t_production: 1800, snapshot_interval: 10}
  state_times: [1600, 1700, 1800]   # production times of the saved snapshots

average:
  windows: [1, 2, 5]       # full window widths W, d
  methods: [babic, artoni]
  kernel: heaviside
  extra_args: ""           # more `granflow average` options, e.g. "--dy 0.05"

analysis:
  bulk_margin: 15          # bulk: farther than this from both walls, d (this project's choice:
                           # the paper only says that the wall zones are about 10 d wide)
  wall_zone: 10            # near-wall zones: within this of a wall, d
  edge: 1                  # the wall-disk layer left out of the interior, d
  reference: {method: artoni, window: 1}   # k - 1 is taken against this profile
  figure_window: 2         # W of the profile figures (paper: 2 d)
  layering_zone: 10        # y range shown next to each wall in the layering figure, d

# per-rule threads and resources (mem_mb, runtime in minutes); the SLURM profile uses them
resources:
  simulate: {threads: 1, mem_mb: 4000, runtime: 2880}   # two runs at a time on 2 cores
  average: {threads: 2, mem_mb: 16000, runtime: 240}
  layering: {threads: 1, mem_mb: 8000, runtime: 60}
  tables: {threads: 1, mem_mb: 8000, runtime: 60}
  figures: {threads: 1, mem_mb: 4000, runtime: 30}
