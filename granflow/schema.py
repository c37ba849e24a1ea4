"""The run-directory contract shared by every DEM writer and the coarse-graining reader.

A run directory holds

``run.json``
    Parameters of the run. The averaging needs at least ``L_x``; granflow's simulator also writes
    every parameter, ``N``, ``seed``, package version, git commit, steady-state time and
    snapshot times.
``particles.parquet``
    One row per disk per snapshot, columns :data:`PARTICLE_COLUMNS`.
``contacts.parquet``
    One row per contact per snapshot, each contact once, columns :data:`CONTACT_COLUMNS`
    (``fx, fy`` is the force ON ``p`` BY ``q``; ``lx, ly = x_q - x_p``, minimum image in x),
    and optionally the energy terms :data:`CONTACT_ENERGY_COLUMNS` (granflow's simulator
    writes them; older runs and imported LAMMPS runs lack them, and every reader accepts
    their absence).
``timeseries.parquet``
    Scalar diagnostics every K steps, columns :data:`TIMESERIES_COLUMNS` (simulator output only).

``particles.parquet``'s ``omega`` of a 2D run is the spin about the z axis, omega_z (the disks
lie in the x-y plane).

**3D runs** (spheres; :data:`DIMENSION_KEY` = 3 in ``run.json``): ``run.json`` holds ``L_x``
and ``L_z``, the periodic lengths in x and z (y is the direction across the walls, as in 2D;
walls are particles of the wall kinds, as in 2D). ``particles.parquet`` has the columns
:data:`PARTICLE_COLUMNS_3D` (``omega_x, omega_y, omega_z`` the angular velocity; x wrapped into
``[0, L_x)``, z into ``[0, L_z)``); ``contacts.parquet`` the columns :data:`CONTACT_COLUMNS_3D`,
each contact once: ``fx, fy, fz`` the total force ON ``p`` BY ``q``; ``lx, ly, lz = x_q - x_p``,
minimum image in x and z; with the unit normal ``n = l / |l|`` (from p to q), ``fn = -f . n``
the normal force, positive in compression (a repulsive contact); ``ftx, fty, ftz = f + fn n``
the tangential force vector on p (perpendicular to n) and ``ft = |(ftx, fty, ftz)|`` >= 0 its
magnitude (in 2D ``ft`` is signed, the component along ``t = (-n_y, n_x)``); ``overlap =
r_p + r_q - |l|``. The averaging requires :data:`CONTACT_REQUIRED_3D` (the others, and the
energy terms :data:`CONTACT_ENERGY_COLUMNS`, are optional). The 2D contract is unchanged: a
``run.json`` without :data:`DIMENSION_KEY` is a 2D run; :data:`PARTICLE_COLUMNS_BY_DIMENSION`
etc. give each dimension's tables.

This module is pure data: the simulator imports it to write, :mod:`granflow.rundir` (the one
reader) to read and validate.
"""

KIND_FLOWING = 0
KIND_BOTTOM_WALL = 1
KIND_TOP_WALL = 2

#: column -> numpy dtype string; units in the README (d = 1, m = 1, P0 = 1).
PARTICLE_COLUMNS = {
    "snapshot": "int32",
    "t": "float64",
    "id": "int32",
    "kind": "int8",
    "x": "float64",
    "y": "float64",
    "vx": "float64",
    "vy": "float64",
    "omega": "float64",
    "radius": "float64",
    "mass": "float64",
}

CONTACT_COLUMNS = {
    "snapshot": "int32",
    "p": "int32",
    "q": "int32",
    "fx": "float64",
    "fy": "float64",
    "lx": "float64",
    "ly": "float64",
    "fn": "float64",
    "ft": "float64",
    "overlap": "float64",
}

#: optional columns of contacts.parquet after :data:`CONTACT_COLUMNS`: each contact's energy
#: terms at the snapshot (granflow.dem.contact, module docstring; powers in P0 sqrt(P0/m) d,
#: energies in P0 d^2), written by granflow's simulator since 2026-12-20, absent from older
#: runs and from imported LAMMPS runs:
#: ``power_n`` gamma_n v_n^2 (normal dashpot), ``power_t`` gamma_t v_t^2 (tangential dashpot,
#: 0 for gamma_t = 0), ``power_slip`` k_t xi (v_t - dxi/dt) where |F_t| = mu |F_n| (the power
#: the Coulomb limit discards, with the limit's own motion; mu |F_n| |v_t| in steady sliding),
#: else 0; ``energy_n``
#: k_n delta^2 / 2 and ``energy_t`` k_t xi^2 / 2 (the normal and tangential springs)
CONTACT_ENERGY_COLUMNS = {
    "power_n": "float64",
    "power_t": "float64",
    "power_slip": "float64",
    "energy_n": "float64",
    "energy_t": "float64",
}

#: columns the averaging requires in contacts.parquet (others are optional)
CONTACT_REQUIRED = ("snapshot", "p", "q", "fx", "fy", "lx", "ly")

#: run.json key of the dimension of the run: 2 (disks; the default when the key is absent) or 3
#: (spheres)
DIMENSION_KEY = "dimension"
DIMENSION_DEFAULT = 2
DIMENSIONS = (2, 3)
#: run.json keys of the periodic lengths of a 3D run (x, z); a 2D run needs only ``L_x``
PERIODIC_LENGTHS_3D = ("L_x", "L_z")

#: the particles of a 3D run (see the module doc): the 2D columns with z, vz and the three
#: components of the angular velocity (a 2D run's ``omega`` is ``omega_z``)
PARTICLE_COLUMNS_3D = {
    **{k: PARTICLE_COLUMNS[k] for k in ("snapshot", "t", "id", "kind")},
    **dict.fromkeys(
        ("x", "y", "z", "vx", "vy", "vz", "omega_x", "omega_y", "omega_z", "radius", "mass"),
        "float64",
    ),
}

#: the contacts of a 3D run (see the module doc): force on p by q and branch x_q - x_p in three
#: components, fn (compression positive), ft = |F_t|, overlap, and the tangential force vector
CONTACT_COLUMNS_3D = {
    **{k: CONTACT_COLUMNS[k] for k in ("snapshot", "p", "q")},
    **dict.fromkeys(
        ("fx", "fy", "fz", "lx", "ly", "lz", "fn", "ft", "overlap", "ftx", "fty", "ftz"),
        "float64",
    ),
}

#: columns the averaging requires in contacts.parquet of a 3D run (others are optional)
CONTACT_REQUIRED_3D = ("snapshot", "p", "q", "fx", "fy", "fz", "lx", "ly", "lz")

#: dimension -> the tables' columns
PARTICLE_COLUMNS_BY_DIMENSION = {2: PARTICLE_COLUMNS, 3: PARTICLE_COLUMNS_3D}
CONTACT_COLUMNS_BY_DIMENSION = {2: CONTACT_COLUMNS, 3: CONTACT_COLUMNS_3D}
CONTACT_REQUIRED_BY_DIMENSION = {2: CONTACT_REQUIRED, 3: CONTACT_REQUIRED_3D}

TIMESERIES_COLUMNS = {
    "step": "int64",
    "t": "float64",
    "H": "float64",
    "P_w": "float64",
    "ke_trans": "float64",
    "ke_rot": "float64",
    "n_contacts": "int64",
    "F_shear_top": "float64",
    "F_shear_bottom": "float64",
    # the energy ledger (docs/dem.md, "The energy ledger"), in P0 d^2 (energy per unit depth):
    # cumulative since the start of the run, summed every step with the integrator's own
    # forces and velocities; absent from runs written before 2026-12-20, from runs with
    # energy_ledger = false and from the LAMMPS engine's
    "work_top_shear": "float64",  # work of the top wall on the grains, x (shear) part
    "work_top_normal": "float64",  # y part: the load's work P0 L_x (-dH) less the wall damping
    "work_bottom": "float64",  # the bottom wall's (0: it does not move)
    "diss_normal": "float64",  # normal dashpot, sum of gamma_n v_n^2 dt
    "diss_tangential": "float64",  # tangential dashpot, sum of gamma_t v_t^2 dt
    "diss_slip": "float64",  # Coulomb truncation, sum of k_t (xi' - xi)(xi + xi_old) / 2
    "diss_open": "float64",  # spring energy k_t xi^2 / 2 discarded when a contact opens
    "elastic_normal": "float64",  # stored now: sum of k_n delta^2 / 2
    "elastic_tangential": "float64",  # stored now: sum of k_t xi^2 / 2
}

#: the energy ledger's columns of the timeseries, and its closure (granflow.dem.ledger)
LEDGER_WORK = ("work_top_shear", "work_top_normal", "work_bottom")
LEDGER_DISSIPATION = ("diss_normal", "diss_tangential", "diss_slip", "diss_open")
LEDGER_STORED = ("ke_trans", "ke_rot", "elastic_normal", "elastic_tangential")

RUN_JSON = "run.json"
PARTICLES = "particles.parquet"
CONTACTS = "contacts.parquet"
TIMESERIES = "timeseries.parquet"
