# The rheology study on a small cell (L_x = 20 d, 300 disks), short preparation and production:
# the whole workflow in a few minutes on 2 cores. CI runs it (tests/test_workflow.py) and checks
# the table's columns and the fits' signs, not the values (too short a production for them).

results: results

V_top: [1, 3, 10]          # V_top = 100 must dilate to 2.5 H: not within a quick preparation
seeds: [1, 2]

simulate:
  progress: false
  L_x: 20
  N: 300
  init_fill: 1.0
  init_spacing: 1.2
  prep_compress_speed: 5
  prep_g_p: 30                # L_x / g = 0.67: the wall relaxes in a few time units
  production_wall: filtered
  production_g_p: 30
  prep_time: 10
  prep_max_time: 120
  steady_min_time: 2
  steady_max_time: 10
  steady_block: 2
  steady_nblocks: 4
  steady_tol_power: 0.25        # 300 disks over 8 time units cannot resolve a kinetic-energy
                              # drift of 1 % of the wall power (the paper config's rule)
  t_production: 24
  snapshot_interval: 0.09375  # 256 snapshots

average:
  windows: [1]
  methods: [artoni]
  kernel: heaviside
  extra_args: ""

analysis:
  bulk_margin: 5           # the cell is ~16-50 d high
  wall_zone: 5
  edge: 1
  reference: {method: artoni, window: 1}
  figure_window: 1
  layering_zone: 5

rheology:
  window: 1
  method: artoni
  linear_I_max: 0.2
  local_spacing: 1

resources:
  simulate: {threads: 1, mem_mb: 2000, runtime: 60}
  average: {threads: 2, mem_mb: 4000, runtime: 30}
  layering: {threads: 1, mem_mb: 2000, runtime: 30}
  tables: {threads: 1, mem_mb: 2000, runtime: 30}
  figures: {threads: 1, mem_mb: 2000, runtime: 30}
