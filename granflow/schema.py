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
#: 0 for gamma_t = 0), ``power_slip`` k_t xi v_t where |F_t| = mu |F_n| (the spring input the
#: Coulomb limit discards; mu |F_n| |v_t| for gamma_t = 0), else 0; ``energy_n``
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
    # forces and velocities; absent from runs written before 2026-12-20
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
