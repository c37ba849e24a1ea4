# The same study on a small cell (L_x = 20 d, 300 disks, H ~ 20 d), short preparation and
# production: the whole workflow in under 5 minutes on 2 cores. CI runs it
# (tests/test_workflow.py); tolerances of its checks: granflow.study.dissipation.TOLERANCES.

results: results

V_top: [1, 10, 100]
seeds: [1, 2, 3]

simulate:
  progress: false
  L_x: 20
  N: 300
  dt: 2.5e-4                  # 22 steps per shortest contact (the simulator allows >= 20)
  init_fill: 1.0              # a denser start: less compression
  init_spacing: 1.2
  prep_compress_speed: 5
  prep_time: 4
  prep_max_time: 40
  steady_min_time: 2
  steady_max_time: 10
  steady_block: 1             # steady-state test on 4 blocks of 1 time unit
  steady_nblocks: 4
  t_production: 12
  snapshot_interval: 0.046875 # 256 snapshots

average:
  windows: [1, 2, 5]
  methods: [babic, artoni]
  kernel: heaviside
  extra_args: ""

analysis:
  bulk_margin: 5           # the cell is ~20 d high: the paper's 15 d would leave no bulk
  wall_zone: 6
  edge: 1
  reference: {method: artoni, window: 1}
  figure_window: 2
  layering_zone: 6

resources:
  simulate: {threads: 1, mem_mb: 2000, runtime: 30}
  average: {threads: 1, mem_mb: 2000, runtime: 30}
  layering: {threads: 1, mem_mb: 2000, runtime: 30}
  tables: {threads: 1, mem_mb: 2000, runtime: 30}
  figures: {threads: 1, mem_mb: 2000, runtime: 30}
