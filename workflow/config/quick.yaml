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
  dt: 1.0e-4                  # the paper's time step
  g_p: 1000                   # softer than the paper's 31623: with 17 wall disks and 24 time
                              # units of production the paper's wall would stay frozen at the
                              # height the preparation left it, off P0 by the preparation's
                              # +-20 % estimate of <P_w>; with g_p = 1000 it relaxes in a few
                              # time units while H moves by ~0.01 d (std) in production
  init_fill: 1.0              # a denser start: less compression
  init_spacing: 1.2
  prep_compress_speed: 5
  prep_g_p: 30                # faster relaxation: V_top = 100 must dilate from H ~ 20 to ~ 50
  prep_time: 10
  prep_max_time: 120
  steady_min_time: 2
  steady_max_time: 10
  steady_block: 2             # steady-state test on 4 blocks of 2 time units
  steady_nblocks: 4
  steady_tol_power: 0.25        # 300 disks over 8 time units cannot resolve a kinetic-energy
                              # drift of 1 % of the wall power (the paper config's rule)
  t_production: 24
  snapshot_interval: 0.09375  # 256 snapshots

# V_top = 100 dilates from H ~ 28 to ~ 51 within ~30 time units; a 4-block test (2 degrees of
# freedom) can pass while H still rises (measured: seed 2 left the preparation at t = 30 with
# H = 62 rising 0.15 d per time unit, seeds 1 and 3 settled at 51 after 54): at least 60
simulate_by_V_top:
  100: {prep_time: 60}

average:
  windows: [1, 2, 5]
  methods: [babic, artoni]
  kernel: heaviside
  extra_args: ""

analysis:
  bulk_margin: 5           # the cell is ~20 d high: the paper config's 15 d would leave no bulk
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
