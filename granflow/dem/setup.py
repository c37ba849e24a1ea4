"""Initial state from a config: a randomly diluted hexagonal lattice between two bumpy walls.

* Lattice (:func:`granflow.config.initial_lattice`): ``ncol = floor(L_x / init_spacing)``
  columns (spacing ``a = L_x / ncol``), rows at ``y = init_spacing + k a sqrt(3)/2``, odd rows
  shifted by ``a/2``; enough rows that a fraction ``init_fill`` of the sites holds the N disks
  (or every row below ``H_init``); N sites chosen at random. Each disk is displaced uniformly
  by up to ``init_jitter`` times half the free gap ``a - d_max`` in x and y (no initial
  overlap).
* Velocities: Gaussian with standard deviation ``init_velocity`` per component, plus the linear
  profile ``V_top y / H``; angular velocities zero.
* Walls: ``n_w = round(L_x / 1.2)`` disks each (:func:`granflow.config.n_wall_disks`; spacing
  ``L_x / n_w``, 1.2 for L_x = 60), with the flowing disks' size distribution; the bottom row
  at ``y = 0`` is fixed, the top row at ``y = H`` (one lattice spacing above the top row, or
  ``H_init``) moves at ``V_top``.
* Diameters uniform in ``[1 - p, 1 + p]``, masses ``d^2`` (m = 1 for d = 1), all from ``seed``.

3D (``dimension: 3``, spheres for ``--engine lammps``; :func:`initial_state_3d`): a randomly
diluted simple cubic lattice (:func:`granflow.config.initial_lattice_3d`: ``nx = floor(L_x /
init_spacing)`` by ``nz = floor(L_z / init_spacing)`` sites a layer, layers ``init_spacing``
apart from ``y = init_spacing``), the same jitter (in x, y and z), velocities (three
components), diameters and fill rule; masses ``d^3`` (density 6/pi, m = 1 for d = 1; LAMMPS'
inertia of a solid sphere 2/5 m r^2); the walls square grids of
:func:`granflow.config.n_wall_spheres` spheres along x and along z (spacing at most 1.2
(1 - polydispersity), so no flowing sphere fits through), diameters from the same rule, the
bottom grid at y = 0, the top one at y = H, shifted by half a spacing in x and z against the
bottom one.

Or, with ``init_state`` (:func:`state_from_file`), a saved state: one snapshot of a Parquet
file with the columns of ``particles.parquet`` (a run's own particles table serves, or the
relaxed states the workflow ships, :func:`write_states`), snapshot ``(seed - 1) mod n`` of its
``n``; the flowing disks keep their positions, spins and velocities plus Gaussian noise of
std ``init_velocity`` per component (so that seeds sharing a snapshot part ways: the flow is
chaotic), the walls their disks; H is the top-wall disks' height.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from granflow.config import (
    ConfigError,
    initial_lattice,
    initial_lattice_3d,
    n_wall_disks,
    n_wall_spheres,
)
from granflow.schema import KIND_BOTTOM_WALL, KIND_FLOWING, KIND_TOP_WALL

#: columns a state file must hold (those of particles.parquet the state is made of)
STATE_COLUMNS = ("snapshot", "t", "kind", "x", "y", "vx", "vy", "omega", "radius")
#: Parquet key-value metadata of a state file written by :func:`write_states`
STATE_META_KEY = b"granflow.state"


def initial_state(cfg: dict) -> dict:
    """Arrays of the initial state (ids = index; flowing, bottom wall, top wall)."""
    rng = np.random.default_rng(cfg["seed"])
    L = cfg["L_x"]
    p = cfg["polydispersity"]
    N = cfg["N"]
    lat = initial_lattice(cfg)
    ncol, ax, ay, nrows, y0 = lat.ncol, lat.ax, lat.ay, lat.nrows, lat.y0
    nsites = ncol * nrows
    sites = np.sort(rng.choice(nsites, size=N, replace=False))
    row, col = np.divmod(sites, ncol)
    d = rng.uniform(1.0 - p, 1.0 + p, N)
    gap = max(ax - (1.0 + p), 0.0)
    amp = 0.5 * cfg["init_jitter"] * gap
    x = (col + 0.5 * (row % 2) + 0.25) * ax + rng.uniform(-amp, amp, N)
    y = y0 + row * ay + rng.uniform(-amp, amp, N)
    H = lat.height
    nw = n_wall_disks(L)
    sw = L / nw
    d_bot = rng.uniform(1.0 - p, 1.0 + p, nw)
    d_top = rng.uniform(1.0 - p, 1.0 + p, nw)
    vx = rng.normal(0.0, cfg["init_velocity"], N) + cfg["V_top"] * y / H
    vy = rng.normal(0.0, cfg["init_velocity"], N)
    xw = (np.arange(nw) + 0.5) * sw
    diam = np.concatenate([d, d_bot, d_top])
    kind = np.concatenate(
        [
            np.full(N, KIND_FLOWING, np.int8),
            np.full(nw, KIND_BOTTOM_WALL, np.int8),
            np.full(nw, KIND_TOP_WALL, np.int8),
        ]
    )
    return {
        "x": np.mod(np.concatenate([x, xw, xw]), L),
        "y": np.concatenate([y, np.zeros(nw), np.full(nw, H)]),
        "vx": np.concatenate([vx, np.zeros(nw), np.full(nw, cfg["V_top"])]),
        "vy": np.concatenate([vy, np.zeros(2 * nw)]),
        "omega": np.zeros(N + 2 * nw),
        "radius": 0.5 * diam,
        "mass": diam**2,
        "kind": kind,
        "n_flow": N,
        "n_bottom": nw,
        "n_top": nw,
        "H": float(H),
    }


def initial_state_3d(cfg: dict) -> dict:
    """Arrays of the 3D initial state of ``cfg`` (``dimension: 3``; module docstring): ``x y z
    vx vy vz omega_x omega_y omega_z radius mass kind`` (flowing, bottom wall, top wall; ids =
    index) and ``n_flow n_bottom n_top H``. Deterministic in ``seed``."""
    if cfg["dimension"] != 3:
        raise ConfigError(
            f"parameter 'dimension' = {cfg['dimension']!r}: initial_state_3d builds a 3D cell "
            "(dimension 3); granflow.dem.setup.initial_state builds the 2D one"
        )
    rng = np.random.default_rng(cfg["seed"])
    Lx, Lz = cfg["L_x"], cfg["L_z"]
    p = cfg["polydispersity"]
    N = cfg["N"]
    lat = initial_lattice_3d(cfg)
    per_layer = lat.nx * lat.nz
    sites = np.sort(rng.choice(lat.sites, size=N, replace=False))
    layer, rest = np.divmod(sites, per_layer)
    ix, iz = np.divmod(rest, lat.nz)
    d = rng.uniform(1.0 - p, 1.0 + p, N)
    gap = max(min(lat.ax, lat.ay, lat.az) - (1.0 + p), 0.0)
    amp = 0.5 * cfg["init_jitter"] * gap
    x = (ix + 0.25) * lat.ax + rng.uniform(-amp, amp, N)
    y = lat.y0 + layer * lat.ay + rng.uniform(-amp, amp, N)
    z = (iz + 0.25) * lat.az + rng.uniform(-amp, amp, N)
    H = lat.height
    nwx, nwz = n_wall_spheres(Lx, p), n_wall_spheres(Lz, p)
    nw = nwx * nwz
    d_bot = rng.uniform(1.0 - p, 1.0 + p, nw)
    d_top = rng.uniform(1.0 - p, 1.0 + p, nw)
    sig = cfg["init_velocity"]
    vx = rng.normal(0.0, sig, N) + cfg["V_top"] * y / H
    vy = rng.normal(0.0, sig, N)
    vz = rng.normal(0.0, sig, N)
    gx, gz = np.meshgrid(np.arange(nwx), np.arange(nwz), indexing="ij")
    xw, zw = (gx.ravel() * Lx / nwx), (gz.ravel() * Lz / nwz)
    xw_top, zw_top = xw + 0.5 * Lx / nwx, zw + 0.5 * Lz / nwz
    diam = np.concatenate([d, d_bot, d_top])
    kind = np.concatenate([np.full(N, KIND_FLOWING, np.int8),
                           np.full(nw, KIND_BOTTOM_WALL, np.int8),
                           np.full(nw, KIND_TOP_WALL, np.int8)])  # fmt: skip
    zeros = np.zeros(N + 2 * nw)
    return {
        "x": np.mod(np.concatenate([x, xw, xw_top]), Lx),
        "y": np.concatenate([y, np.zeros(nw), np.full(nw, H)]),
        "z": np.mod(np.concatenate([z, zw, zw_top]), Lz),
        "vx": np.concatenate([vx, np.zeros(nw), np.full(nw, cfg["V_top"])]),
        "vy": np.concatenate([vy, np.zeros(2 * nw)]),
        "vz": np.concatenate([vz, np.zeros(2 * nw)]),
        "omega_x": zeros.copy(),
        "omega_y": zeros.copy(),
        "omega_z": zeros.copy(),
        "radius": 0.5 * diam,
        "mass": diam**3,
        "kind": kind,
        "n_flow": N,
        "n_bottom": nw,
        "n_top": nw,
        "H": float(H),
    }


def _state_error(path, what) -> ConfigError:
    return ConfigError(f"parameter 'init_state': {path!r} {what}")


def state_from_file(cfg: dict) -> dict:
    """The arrays of :func:`initial_state` from snapshot ``(seed - 1) mod n`` of the state
    file ``cfg["init_state"]`` (module docstring); ``source`` says which (path, sha256,
    snapshot, its time). ConfigError if the file is not a state of this cell (columns, L_x,
    the number of flowing disks N, both walls present)."""
    import pyarrow.parquet as pq

    path = cfg["init_state"]
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise _state_error(path, f"is not a readable Parquet file ({exc})") from None
    missing = [c for c in STATE_COLUMNS if c not in table.column_names]
    if missing:
        raise _state_error(path, f"has no column {missing[0]!r}; expected {list(STATE_COLUMNS)}")
    meta = json.loads((table.schema.metadata or {}).get(STATE_META_KEY, b"{}"))
    if "L_x" in meta and abs(float(meta["L_x"]) - cfg["L_x"]) > 1e-9 * cfg["L_x"]:
        raise _state_error(path, f"is a state of a cell with L_x = {meta['L_x']:g}, "
                                 f"expected parameter 'L_x' = {cfg['L_x']:g}")  # fmt: skip
    df = table.select(list(STATE_COLUMNS)).to_pandas()
    snaps = np.unique(df["snapshot"].to_numpy())
    if len(snaps) == 0:
        raise _state_error(path, "has no rows; expected at least one snapshot")
    snap = int(snaps[(cfg["seed"] - 1) % len(snaps)])
    sub = df[df["snapshot"] == snap]
    kind = sub["kind"].to_numpy()
    parts = [sub[kind == k] for k in (KIND_FLOWING, KIND_BOTTOM_WALL, KIND_TOP_WALL)]
    flow, bottom, top = parts
    if len(flow) != cfg["N"]:
        raise _state_error(path, f"snapshot {snap} holds {len(flow)} flowing disks, "
                                 f"expected parameter 'N' = {cfg['N']}")  # fmt: skip
    if len(bottom) == 0 or len(top) == 0:
        raise _state_error(path, f"snapshot {snap} has no bottom or no top wall disks; "
                                 "expected both walls (kinds 1 and 2)")  # fmt: skip
    x = sub["x"].to_numpy()
    if np.any(x < 0) or np.any(x >= cfg["L_x"]) or not np.all(np.isfinite(sub[
            ["x", "y", "vx", "vy", "omega", "radius"]].to_numpy())):  # fmt: skip
        raise _state_error(path, f"snapshot {snap} holds x outside [0, L_x = {cfg['L_x']:g}) "
                                 "or non-finite values; expected a state of this cell")  # fmt: skip
    rng = np.random.default_rng(cfg["seed"])
    noise = cfg["init_velocity"]
    n_f = len(flow)
    vx = flow["vx"].to_numpy() + rng.normal(0.0, noise, n_f)
    vy = flow["vy"].to_numpy() + rng.normal(0.0, noise, n_f)

    def cat(col):
        return np.concatenate([p[col].to_numpy(np.float64) for p in parts])

    radius = cat("radius")
    H = float(top["y"].mean())
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return {
        "x": cat("x"),
        "y": cat("y"),
        "vx": np.concatenate([vx, np.zeros(len(bottom)), np.full(len(top), cfg["V_top"])]),
        "vy": np.concatenate([vy, np.zeros(len(bottom) + len(top))]),
        "omega": np.concatenate(
            [flow["omega"].to_numpy(np.float64), np.zeros(len(bottom) + len(top))]
        ),  # fmt: skip
        "radius": radius,
        "mass": (2.0 * radius) ** 2,
        "kind": np.concatenate(
            [
                np.full(len(p), k, np.int8)
                for p, k in zip(parts, (KIND_FLOWING, KIND_BOTTOM_WALL, KIND_TOP_WALL), strict=True)
            ]
        ),
        "n_flow": n_f,
        "n_bottom": len(bottom),
        "n_top": len(top),
        "H": H,
        "source": {
            "path": str(path),
            "sha256": digest,
            "snapshot": snap,
            "t": float(sub["t"].iloc[0]),
            "provenance": meta.get("provenance"),
        },
    }


def write_states(particles, snapshots, out, *, L_x: float, provenance: dict) -> None:
    """Write the given snapshots of a particles table (a DataFrame with :data:`STATE_COLUMNS`)
    as a state file for ``init_state``, renumbered 0, 1, ..., with ``L_x`` and ``provenance``
    (where the states come from: run, commit, times, test results) in its metadata."""
    import pyarrow as pa

    from granflow._io import atomic_path

    sub = particles[particles["snapshot"].isin(list(snapshots))]
    sub = sub[list(STATE_COLUMNS) + (["id"] if "id" in sub else [])].copy()
    order = {s: i for i, s in enumerate(sorted(snapshots))}
    sub["snapshot"] = sub["snapshot"].map(order).astype("int32")
    table = pa.Table.from_pandas(sub, preserve_index=False)
    meta = json.dumps({"L_x": float(L_x), "provenance": provenance}, default=str).encode()
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           STATE_META_KEY: meta})  # fmt: skip
    import pyarrow.parquet as pq

    with atomic_path(out) as tmp:
        pq.write_table(table, tmp, compression="zstd")
