"""Simulation parameters: names, defaults, units, allowed ranges, validation.

Units: mean diameter d = 1, mass of a disk of diameter d m = 1, imposed pressure P0 = 1
(2D: force per length); time unit sqrt(m/P0), velocity unit d sqrt(P0/m). With ``dimension: 3``
(spheres, ``--engine lammps`` only): the mass of a sphere of diameter d is m = 1 (m = d^3,
density 6/pi), P0 is a force per area and the wall's extent is its area L_x L_z
(:func:`wall_extent`) wherever 2D has its length L_x.

:data:`PARAMETERS` maps every parameter name to ``(default, unit, description, check)`` where
``check`` is a :class:`Range` (numeric bounds, optional integer) or :class:`Choice`.
:data:`DEFAULTS` maps name -> default. :func:`make_config` merges a YAML file and overrides onto
the defaults, resolves the parameters whose default follows another one (``k_t = 2 k_n / 7`` and
``g_p = 100 sqrt(k_n m)`` unless given explicitly) and validates everything, including
cross-parameter consistency (time step against the contact duration, disks that fit the initial
lattice, production length against the snapshot interval). Every problem raises
:class:`ConfigError` naming the parameter and its allowed range, before any work is done.

The preparation and steady-state parameters (``prep_*``, ``steady_*``) are described in
``docs/dem.md`` and :mod:`granflow.dem.runner`: a compression stage (wall speed
``prep_compress_speed``) until H stops decreasing, a relaxation stage with the softened
``prep_g_p`` until kinetic energy and H are time-invariant and <P_w> = P0 within ``prep_tol_P``,
then the paper's ``g_p`` until the time-invariance test passes again, then production.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "DEFAULTS",
    "PARAMETERS",
    "ConfigError",
    "Choice",
    "Range",
    "make_config",
    "parse_value",
    "contact_time",
    "load_yaml",
    "max_cell_height",
    "run_memory_estimate",
    "TIME_STEP_BOUNDS",
    "check_time_step",
    "time_step_arg",
]


class ConfigError(ValueError):
    """A parameter is unknown, has a bad value, or is inconsistent with the others."""


@dataclass(frozen=True)
class Range:
    """Numeric bounds ``lo <(=) value <(=) hi``; ``integer``: int only; ``none_ok``: null ok."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    none_ok: bool = False

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        text = kind + (" " + " and ".join(parts) if parts else "")
        if self.lo is not None and self.hi is not None:
            lb = "(" if self.lo_open else "["
            rb = ")" if self.hi_open else "]"
            text = f"{kind} in {lb}{self.lo:g}, {self.hi:g}{rb}"
        if self.none_ok:
            text += " (or null)"
        return text

    def check(self, name, value):
        if value is None:
            if self.none_ok:
                return None
            raise ConfigError(f"parameter {name!r} must be {self.describe()}, got null")
        if isinstance(value, bool):
            raise ConfigError(f"parameter {name!r} must be {self.describe()}, got {value!r}")
        if self.integer:
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if not isinstance(value, int):
                raise ConfigError(f"parameter {name!r} must be {self.describe()}, got {value!r}")
        else:
            if not isinstance(value, int | float):
                raise ConfigError(f"parameter {name!r} must be {self.describe()}, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise ConfigError(f"parameter {name!r} must be {self.describe()}, got {value!r}")
        bad = (
            self.lo is not None
            and (value <= self.lo if self.lo_open else value < self.lo)
            or self.hi is not None
            and (value >= self.hi if self.hi_open else value > self.hi)
        )
        if bad:
            raise ConfigError(f"parameter {name!r} must be {self.describe()}, got {value!r}")
        return value


@dataclass(frozen=True)
class Choice:
    """One of a fixed set of values."""

    options: tuple

    def describe(self) -> str:
        return "one of " + ", ".join(repr(o) for o in self.options)

    def check(self, name, value):
        if value not in self.options:
            raise ConfigError(f"parameter {name!r} must be {self.describe()}, got {value!r}")
        return value


@dataclass(frozen=True)
class StateFile:
    """Null, or the path of an existing file (read when the run starts)."""

    def describe(self) -> str:
        return "null or the path of a Parquet file of particle states"

    def check(self, name, value):
        if value is None:
            return None
        if not isinstance(value, str) or not value.strip():
            raise ConfigError(f"parameter {name!r} must be {self.describe()}, got {value!r}")
        if not Path(value).is_file():
            raise ConfigError(f"parameter {name!r}: no file {value!r}; expected {self.describe()}")
        return value


_POS = Range(0.0, None, lo_open=True)
_NONNEG = Range(0.0, None)

#: name -> (default, unit, description, check)
PARAMETERS: dict[str, tuple] = {
    "N": (
        2930,
        "-",
        "number of flowing disks, walls excluded (2930: H ~ 84 at V_top = 100)",
        Range(2, 10_000_000, integer=True),
    ),
    "dimension": (
        2,
        "-",
        "2: disks (granflow's DEM or --engine lammps); 3: spheres, --engine lammps only "
        "(docs/interop.md, 'LAMMPS as the engine', '3D')",
        Range(2, 3, integer=True),
    ),
    "L_x": (60.0, "d", "periodic length of the cell along x", Range(10.0, 1e6)),
    "L_z": (
        None,
        "d",
        "dimension 3: periodic depth of the cell along z (null: L_x, a square wall); "
        "dimension 2: must be null",
        Range(10.0, 1e6, none_ok=True),
    ),
    "V_top": (10.0, "d sqrt(P0/m)", "top-wall velocity along x", Range(-1e4, 1e4)),
    "seed": (
        1,
        "-",
        "random seed (initial lattice, sizes, velocities)",
        Range(0, 2**63 - 1, integer=True),
    ),
    "dt": (1e-4, "sqrt(m/P0)", "time step", _POS),
    "k_n": (1e5, "P0", "normal spring stiffness (1e3 to 1e10 P0)", _POS),
    "k_t": (
        2e5 / 7,
        "P0",
        "tangential spring stiffness (default 2 k_n/7, follows k_n)",
        Range(0.0, 1e12),
    ),
    "e_n": (
        0.5,
        "-",
        "normal restitution coefficient of a binary collision",
        Range(0.0, 1.0, lo_open=True),
    ),
    "mu": (0.5, "-", "Coulomb friction coefficient", Range(0.0, 1e6)),
    "gamma_t": (0.0, "sqrt(m P0)", "tangential viscous damping", Range(0.0, 1e12)),
    "P0": (
        1.0,
        "P0",
        "imposed normal pressure on the top wall (2D: force per length; 3D: force per area)",
        _POS,
    ),
    "g_p": (
        100.0 * math.sqrt(1e5),
        "sqrt(m P0)",
        "wall damping of dH/dt = (P_w - P0) L_x / g_p (3D: L_x L_z in place of L_x; default "
        "100 sqrt(k_n m), follows k_n)",
        _POS,
    ),
    "polydispersity": (0.2, "-", "diameters uniform in [1-p, 1+p]", Range(0.0, 0.5, hi_open=True)),
    "t_production": (128.0, "sqrt(m/P0)", "production length", _POS),
    "snapshot_interval": (0.5, "sqrt(m/P0)", "time between snapshots in production", _POS),
    "timeseries_interval": (0.01, "sqrt(m/P0)", "time between timeseries rows", _POS),
    "checkpoint_interval_s": (300.0, "s (wall clock)", "time between checkpoints", _POS),
    "threads": (
        1,
        "-",
        "numba threads (results do not depend on it)",
        Range(1, 4096, integer=True),
    ),
    "skin": (
        0.3,
        "d",
        "Verlet-list skin (rebuild when a disk moved more than skin/2)",
        Range(0.01, 2.0),
    ),
    "init_fill": (
        0.9,
        "-",
        "fraction of hexagonal lattice sites occupied initially",
        Range(0.05, 1.0, lo_open=True),
    ),
    "init_spacing": (
        1.25,
        "d",
        "hexagonal lattice spacing of the initial state (>= 1+p)",
        Range(0.0, 100.0, lo_open=True),
    ),
    "init_velocity": (
        1.0,
        "d sqrt(P0/m)",
        "std. dev. of each initial velocity component (6 of them cross at most 0.1 d per step)",
        _NONNEG,
    ),
    "init_jitter": (
        0.5,
        "-",
        "position disorder, as a fraction of the free gap between lattice disks",
        Range(0.0, 1.0),
    ),
    "init_state": (
        None,
        "-",
        "start from a saved state instead of the lattice: a Parquet file with the columns of "
        "particles.parquet (e.g. workflow/states/V100.parquet); the seed picks its snapshot "
        "(seed - 1) mod (number of snapshots) and adds Gaussian noise of std init_velocity "
        "to the flowing disks' velocities; compression and preparation are skipped, the run "
        "starts with the steady-state test (docs/dem.md)",
        StateFile(),
    ),
    "H_init": (
        None,
        "d",
        "initial top-wall height (null: just above the lattice)",
        Range(0.0, 5e5, lo_open=True, none_ok=True),
    ),
    "prep_compress_speed": (
        2.0,
        "d sqrt(P0/m)",
        "unloaded wall speed of the compression stage (its g_p is P0 L_x / speed; 3D: "
        "P0 L_x L_z / speed)",
        _POS,
    ),
    "prep_g_p": (
        300.0,
        "sqrt(m P0)",
        "softened g_p of the preparation (acts on the running mean of P_w, docs/dem.md)",
        _POS,
    ),
    "prep_filter_time": (
        1.0,
        "sqrt(m/P0)",
        "averaging time of the P_w mean that the softened g_p acts on",
        _POS,
    ),
    "prep_tol_P": (
        0.05,
        "-",
        "preparation needs |<P_w>/P0 - 1| <= this over the test blocks",
        _POS,
    ),
    "prep_time": (
        150.0,
        "sqrt(m/P0)",
        "minimum relaxation time (softened g_p): the packing compacts for ~100 time units "
        "at small V_top, the wall relaxes over ~110 at V_top = 100 (docs/dem.md)",
        _NONNEG,
    ),
    "production_wall": (
        "paper",
        "-",
        "wall law of the steady stage and production: 'paper' (dH/dt = (P_w - P0) L_x / g_p, "
        "nearly fixed height with the paper's g_p) or 'filtered' (the preparation law with "
        "production_g_p: <P_w> = P0 over the production up to a boundary term, docs/dem.md)",
        Choice(("paper", "filtered")),
    ),
    "production_g_p": (
        300.0,
        "sqrt(m P0)",
        "softened g_p of production_wall = 'filtered' (acts on the running mean of P_w over "
        "prep_filter_time; the fluctuations meet the paper's g_p)",
        _POS,
    ),
    "prep_max_time": (400.0, "sqrt(m/P0)", "maximum time of each preparation stage", _NONNEG),
    "steady_min_time": (
        16.0,
        "sqrt(m/P0)",
        "minimum time with the paper's g_p before production",
        _NONNEG,
    ),
    "steady_max_time": (
        200.0,
        "sqrt(m/P0)",
        "maximum time with the paper's g_p before production",
        _NONNEG,
    ),
    "steady_block": (2.0, "sqrt(m/P0)", "block length of the steady-state test", _POS),
    "steady_nblocks": (
        12,
        "-",
        "number of consecutive blocks of the drift tests (at least 3: a line through them)",
        Range(3, 1000, integer=True),
    ),
    "steady_tol_power": (
        0.01,
        "-",
        "the kinetic-energy drift dE/dt must be at most this fraction of the wall power "
        "(-<F_shear_top> V_top), its 95 % interval inside twice that",
        _POS,
    ),
    "steady_tol_ke": (
        0.02,
        "-",
        "without shear (V_top = 0): a significant drift of the kinetic energy is accepted "
        "below this relative change over the test window",
        _POS,
    ),
    "steady_tol_P": (
        0.03,
        "-",
        "a significant drift of H is accepted while the pressure offset it implies under the "
        "stage's wall law is below this (relative to P0)",
        _POS,
    ),
    "steady_tol_H": (
        0.002,
        "-",
        "compression ends when the block-mean H drops by less than this (relative)",
        _POS,
    ),
    "energy_ledger": (
        True,
        "-",
        "keep the energy ledger every step (run.json energy_ledger, docs/dem.md 'The energy "
        "ledger'; it costs 7-9 % of a step); false: the same trajectory without it, the "
        "timeseries without its columns",
        Choice((True, False)),
    ),
    "progress": (True, "-", "show a progress bar", Choice((True, False))),
}

DEFAULTS: dict = {name: spec[0] for name, spec in PARAMETERS.items()}

#: parameters whose default follows k_n unless set explicitly
_FOLLOWS_KN = {"k_t": lambda c: 2.0 * c["k_n"] / 7.0, "g_p": lambda c: 100.0 * math.sqrt(c["k_n"])}


#: the time steps a user may give to a converter (``export --dt``, ``import lammps --dt`` and
#: ``--log``, dt of a run.json), in any unit system: 1 fs in SI units is 1e-15, and the granular
#: time steps of LAMMPS' units lie far inside (lj ~1e-3, si ~1e-6 s, real ~1 fs); outside, the
#: timestep numbers t / dt stop being meaningful integers (LAMMPS stores them in 64 bits)
TIME_STEP_BOUNDS = (1e-15, 1e6)


def check_time_step(value, name: str = "--dt", text_ok: bool = True) -> float:
    """``value`` as a time step in :data:`TIME_STEP_BOUNDS`; ConfigError naming ``name``.
    ``text_ok``: a string is parsed (an option), else refused (a value of a JSON file)."""
    lo, hi = TIME_STEP_BOUNDS
    try:
        dt = float(value)
    except (TypeError, ValueError):
        dt = math.nan
    if isinstance(value, bool) or (isinstance(value, str) and not text_ok) or not lo <= dt <= hi:
        raise ConfigError(
            f"{name} = {value!r}: expected a time step in [{lo:g}, {hi:g}] (a positive finite "
            "number in the run's time unit)"
        )
    return dt


def time_step_arg(text: str) -> float:
    """argparse ``type=`` of a ``--dt`` option (:func:`check_time_step`)."""
    import argparse

    try:
        return check_time_step(text)
    except ConfigError:
        lo, hi = TIME_STEP_BOUNDS
        raise argparse.ArgumentTypeError(
            f"expected a time step in [{lo:g}, {hi:g}], got {text!r}"
        ) from None


def contact_time(k_n: float, m_eff: float) -> float:
    """Half period pi sqrt(m_eff / k_n) of an undamped linear contact (time units)."""
    return math.pi * math.sqrt(m_eff / k_n)


def parse_value(text: str):
    """Parse a ``--set key=value`` value with YAML rules (``1e5`` -> float, ``null``, ...)."""
    import yaml

    value = yaml.safe_load(text)
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    return value


def load_yaml(path):
    """A YAML file read with the safe loader, refusing a key given twice in one mapping.

    Raises :class:`ConfigError` naming the file and the line for an unreadable file, a YAML
    syntax error or a duplicate key (PyYAML alone keeps the last value silently).
    """
    import yaml

    class StrictLoader(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = {}
        for key_node, _value in node.value:
            key = loader.construct_object(key_node, deep=deep)
            if key in seen:
                raise ConfigError(
                    f"config file {str(path)!r}, line {key_node.start_mark.line + 1}: key "
                    f"{key!r} given twice (first on line {seen[key]}); expected each key once"
                )
            seen[key] = key_node.start_mark.line + 1
        return loader.construct_mapping(node, deep=deep)

    StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config file {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"config file {str(path)!r}, line {line}: not UTF-8 text (byte "
            f"0x{exc.object[exc.start]:02x} at offset {exc.start}); expected a YAML text file"
        ) from None
    try:
        return yaml.load(text, Loader=StrictLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"config file {str(path)!r}{where}: not valid YAML ({problem})") from None


def _load_yaml(path) -> dict:
    data = load_yaml(path)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {str(path)!r} must hold a mapping of parameters")
    return data


def min_L_x(d_max: float, skin: float) -> float:
    """Shortest periodic length: 3 (d_max + skin), three cells of the neighbour grid (cell size
    d_max + skin) along x, so that the cells around a disk are distinct and each pair is found
    once, at its minimum image. Checked by the config and by :class:`granflow.dem.system.System`
    (with the largest diameter of its disks)."""
    return 3.0 * (d_max + skin)


#: spacing of the wall disks, d: each wall has round(L_x / 1.2) of them (:func:`n_wall_disks`)
WALL_SPACING = 1.2


def n_wall_disks(L_x: float) -> int:
    """Disks in each wall row: round(L_x / WALL_SPACING), at least 1."""
    return max(1, int(round(L_x / WALL_SPACING)))


@dataclass(frozen=True)
class Lattice:
    """The initial hexagonal lattice (:func:`granflow.dem.setup.initial_state`): ``ncol``
    columns at spacing ``ax = L_x / ncol`` (>= init_spacing), rows ``ay = ax sqrt(3)/2`` apart
    from ``y0 = init_spacing``; ``nrows`` rows (enough for N disks at init_fill, or as many as
    fit below H_init - init_spacing) and the top wall at ``height``."""

    ncol: int
    ax: float
    ay: float
    nrows: int
    y0: float
    height: float

    @property
    def sites(self) -> int:
        return self.ncol * self.nrows


def initial_lattice(cfg: dict) -> Lattice:
    """The one definition of the initial lattice's geometry (used by the validation and by
    the state it builds)."""
    spacing = cfg["init_spacing"]
    ncol = max(1, int(math.floor(cfg["L_x"] / spacing)))
    ax = cfg["L_x"] / ncol
    ay = ax * math.sqrt(3.0) / 2.0
    if cfg["H_init"] is not None:
        nrows = int(math.floor((cfg["H_init"] - 2.0 * spacing) / ay)) + 1
        height = cfg["H_init"]
    else:
        nrows = int(math.ceil(cfg["N"] / (ncol * cfg["init_fill"])))
        height = spacing + (nrows - 1) * ay + spacing
    return Lattice(ncol, ax, ay, nrows, spacing, height)


#: 3D: the spacing of the wall spheres' square grid is at most this times the smallest
#: diameter 1 - polydispersity, so that no flowing sphere fits through a hole of the grid (the
#: hole between four wall spheres of the smallest size, of radius (1.2/sqrt 2 - 1/2) d_min =
#: 0.35 d_min, is narrower than the smallest sphere, radius d_min/2)
WALL_SPACING_3D = 1.2


def n_wall_spheres(length: float, polydispersity: float) -> int:
    """3D: wall spheres along a period ``length`` (L_x or L_z) of the square grid of each
    wall: ceil(length / (WALL_SPACING_3D (1 - polydispersity))), at least 1."""
    return max(1, int(math.ceil(length / (WALL_SPACING_3D * (1.0 - polydispersity)) - 1e-9)))


@dataclass(frozen=True)
class Lattice3D:
    """The initial simple cubic lattice of a 3D cell (:func:`granflow.dem.setup
    .initial_state_3d`): ``nx`` x ``nz`` sites a layer at spacings ``ax = L_x / nx``, ``az =
    L_z / nz`` (>= init_spacing), layers ``ay = init_spacing`` apart from ``y0 =
    init_spacing``; ``nrows`` layers (enough for N spheres at init_fill, or as many as fit
    below H_init - init_spacing) and the top wall at ``height``."""

    nx: int
    nz: int
    ax: float
    az: float
    ay: float
    nrows: int
    y0: float
    height: float

    @property
    def sites(self) -> int:
        return self.nx * self.nz * self.nrows


def initial_lattice_3d(cfg: dict) -> Lattice3D:
    """The one definition of the 3D initial lattice's geometry (the validation and the state
    it builds)."""
    spacing = cfg["init_spacing"]
    nx = max(1, int(math.floor(cfg["L_x"] / spacing)))
    nz = max(1, int(math.floor(cfg["L_z"] / spacing)))
    if cfg["H_init"] is not None:
        nrows = int(math.floor((cfg["H_init"] - 2.0 * spacing) / spacing)) + 1
        height = cfg["H_init"]
    else:
        nrows = int(math.ceil(cfg["N"] / (nx * nz * cfg["init_fill"])))
        height = spacing + (nrows - 1) * spacing + spacing
    return Lattice3D(nx, nz, cfg["L_x"] / nx, cfg["L_z"] / nz, spacing, nrows, spacing, height)


def make_config(overrides: dict | None = None, path=None) -> dict:
    """Defaults, then the YAML file at ``path``, then ``overrides``; validated.

    Parameters
    ----------
    overrides : dict, optional
        Parameter values that take precedence over the file and the defaults.
    path : str or Path, optional
        YAML file holding a mapping ``name: value``.

    Returns
    -------
    dict
        Every parameter of :data:`PARAMETERS`, validated, in the canonical order.

    Raises
    ------
    ConfigError
        Unknown key, bad value or inconsistent combination; the message names the parameter and
        the allowed range.
    """
    given: dict = {}
    if path is not None:
        given.update(_load_yaml(path))
    if overrides:
        given.update(overrides)
    unknown = sorted(set(given) - set(PARAMETERS))
    if unknown:
        raise ConfigError(
            f"unknown parameter {unknown[0]!r}"
            + (f" (and {unknown[1:]})" if unknown[1:] else "")
            + "; known parameters: "
            + ", ".join(PARAMETERS)
        )
    cfg = {}
    for name, (default, _unit, _desc, check) in PARAMETERS.items():
        value = given.get(name, default)
        if name in _FOLLOWS_KN and name not in given:
            continue
        cfg[name] = check.check(name, value)
    for name, rule in _FOLLOWS_KN.items():
        if name not in cfg:
            cfg[name] = rule(cfg)
    cfg = {name: cfg[name] for name in PARAMETERS}
    _resolve_depth(cfg)
    _check_consistency(cfg)
    return cfg


#: the parameters of a 3D cell only; a 2D config holds them at their defaults, which the
#: records of a 2D run leave out (:func:`parameters_record`)
THREE_D_PARAMETERS = ("dimension", "L_z")


def _resolve_depth(cfg: dict) -> None:
    """``L_z``: null in 2D (a value is refused, naming it), L_x in 3D unless given."""
    if cfg["dimension"] == 2:
        if cfg["L_z"] is not None:
            raise ConfigError(
                f"parameter 'L_z' = {cfg['L_z']!r} is the depth of a 3D cell; with "
                "'dimension' = 2 it must be null (or set dimension: 3, with --engine lammps)"
            )
    elif cfg["L_z"] is None:
        cfg["L_z"] = cfg["L_x"]


def with_added_defaults(saved: dict, keys) -> dict:
    """``saved`` (the configuration a record of an earlier granflow holds: a checkpoint's,
    run.json's ``parameters``) with those of ``keys`` it lacks at their defaults: parameters
    added to granflow since it was written (e.g. ``energy_ledger``), which that run ran with."""
    return {**{k: DEFAULTS[k] for k in keys if k not in saved and k in DEFAULTS}, **saved}


def parameters_record(cfg: dict) -> dict:
    """``cfg`` as the records of a run hold it (run.json ``parameters``, the checkpoints'
    configuration): a 2D config without :data:`THREE_D_PARAMETERS` (so that the records of
    2D runs are those of before these parameters existed, and their run directories still
    match their configuration), a 3D config whole."""
    if cfg.get("dimension", 2) == 2:
        return {k: v for k, v in cfg.items() if k not in THREE_D_PARAMETERS}
    return dict(cfg)


def wall_extent(cfg: dict) -> float:
    """The extent of each wall: its length L_x in 2D, its area L_x L_z in 3D. The wall law
    (P_w = F_y / extent, dH/dt = (P_w - P0) extent / g_p), the compression's g_p = P0 extent
    / prep_compress_speed and the steady-state tests use it wherever the 2D papers write L_x."""
    if cfg.get("dimension", 2) == 3:
        return cfg["L_x"] * cfg["L_z"]
    return cfg["L_x"]


def _check_consistency(cfg: dict) -> None:
    p = cfg["polydispersity"]
    d_min, d_max = 1.0 - p, 1.0 + p
    m_eff_min = 0.5 * d_min ** cfg["dimension"]  # the mass d^2 of a disk, d^3 of a sphere
    t_c = contact_time(cfg["k_n"], m_eff_min)
    dt_max = t_c / 20.0
    if cfg["dt"] > dt_max:
        raise ConfigError(
            f"parameter 'dt' must be in (0, {dt_max:.4g}] (1/20 of the shortest contact duration "
            f"pi sqrt(m_eff/k_n) = {t_c:.4g} for these k_n and polydispersity), got {cfg['dt']!r}"
        )
    if cfg["init_spacing"] < d_max:
        raise ConfigError(
            f"parameter 'init_spacing' must be >= the largest diameter 1+polydispersity = {d_max:g}"
            f", got {cfg['init_spacing']!r}"
        )
    # (name, lower bound, how the bound is written, why): one message shape for every pair
    lower_bounds = (
        ("L_x", min_L_x(d_max, cfg["skin"]), "3 (d_max + skin)", ""),
        *(
            (("L_z", min_L_x(d_max, cfg["skin"]), "3 (d_max + skin)", ""),)
            if cfg["dimension"] == 3
            else ()
        ),
        ("snapshot_interval", cfg["dt"], "dt", ""),
        ("timeseries_interval", cfg["dt"], "dt", ""),
        (
            "steady_block",
            2 * cfg["timeseries_interval"],
            "2 timeseries_interval",
            " (each block needs samples)",
        ),
        ("t_production", cfg["snapshot_interval"], "snapshot_interval", ""),
        ("prep_max_time", cfg["prep_time"], "prep_time", ""),
        ("prep_filter_time", cfg["dt"], "dt", ""),
        ("steady_max_time", cfg["steady_min_time"], "steady_min_time", ""),
    )
    for name, bound, bound_text, why in lower_bounds:
        if cfg[name] < bound:
            raise ConfigError(
                f"parameter {name!r} must be >= {bound_text} = {bound:g}{why}, got {cfg[name]!r}"
            )
    _check_scales(cfg)
    if cfg["dimension"] == 3:
        _check_lattice_3d(cfg)
        return
    lat = initial_lattice(cfg)
    ncol = lat.ncol
    if cfg["H_init"] is not None and (lat.nrows < 1 or cfg["N"] > lat.sites):
        # rows fit between y = init_spacing and H_init - init_spacing
        rows = math.ceil(cfg["N"] / ncol)
        h_min = 2.0 * cfg["init_spacing"] + (rows - 1) * lat.ay
        nmax = max(0, lat.nrows) * ncol
        raise ConfigError(
            f"parameter 'H_init' must be >= {h_min:.6g} for N = {cfg['N']} disks (a lattice "
            f"of spacing init_spacing = {cfg['init_spacing']:g} on {ncol} columns of L_x = "
            f"{cfg['L_x']:g}: 2 init_spacing + the rows between; below H_init = "
            f"{cfg['H_init']:g} at most {nmax} disks fit), got {cfg['H_init']!r}; or a "
            "smaller N or init_spacing, or H_init = null"
        )
    height = lat.height
    if height > MAX_INITIAL_HEIGHT:
        raise ConfigError(
            f"parameters 'N', 'L_x', 'init_spacing', 'H_init': the initial cell would be "
            f"{height:.4g} d high (N = {cfg['N']} disks on {ncol} columns, L_x = "
            f"{cfg['L_x']:g}, init_spacing = {cfg['init_spacing']:g}, init_fill = "
            f"{cfg['init_fill']:g}, H_init = {cfg['H_init']}); expected at most "
            f"{MAX_INITIAL_HEIGHT:g} d: a larger L_x, a smaller N or H_init"
        )


def _check_lattice_3d(cfg: dict) -> None:
    """The 3D lattice of :func:`initial_lattice_3d` holds the N spheres below H_init, and the
    initial cell is at most MAX_INITIAL_HEIGHT high (ConfigError naming the parameters)."""
    lat = initial_lattice_3d(cfg)
    if cfg["H_init"] is not None and (lat.nrows < 1 or cfg["N"] > lat.sites):
        per_layer = lat.nx * lat.nz
        rows = math.ceil(cfg["N"] / per_layer)
        h_min = 2.0 * cfg["init_spacing"] + (rows - 1) * lat.ay
        raise ConfigError(
            f"parameter 'H_init' must be >= {h_min:.6g} for N = {cfg['N']} spheres (layers of "
            f"{lat.nx} x {lat.nz} sites of spacing init_spacing = {cfg['init_spacing']:g} in "
            f"L_x = {cfg['L_x']:g}, L_z = {cfg['L_z']:g}: 2 init_spacing + the layers between; "
            f"below H_init = {cfg['H_init']:g} at most {max(0, lat.nrows) * per_layer} fit), "
            f"got {cfg['H_init']!r}; or a smaller N or init_spacing, or H_init = null"
        )
    if lat.height > MAX_INITIAL_HEIGHT:
        raise ConfigError(
            f"parameters 'N', 'L_x', 'L_z', 'init_spacing', 'H_init': the initial cell would be "
            f"{lat.height:.4g} d high (N = {cfg['N']} spheres on {lat.nx} x {lat.nz} sites a "
            f"layer); expected at most {MAX_INITIAL_HEIGHT:g} d: a larger L_x or L_z, a "
            "smaller N or H_init"
        )


#: the most steps one stage may take (each of prep_max_time, steady_max_time, t_production and
#: steady_block, the least a stage runs, over dt): 1e10 steps take days even for a few disks
#: (~1e7 particle-steps per second on two cores); the paper's stages take 1.3e6 to 4e6
MAX_STAGE_STEPS = 1e10
#: the highest initial cell (H_init, or the lattice of N disks); the kernels refuse disks spread
#: over more than 1e6 d (half of that: room for the cell to dilate)
MAX_INITIAL_HEIGHT = 5e5
#: the stiffness relative to the pressure, k_n / P0: at least 300 (the overlaps under the
#: pressure, ~ P0/k_n d, approach the kernels' limit of 0.1 of a radius: k_n / P0 = 100 blows up
#: in a small run; 400 is the cell of benchmarks/vs_lammps.py, LAMMPS' shear2d.in), at most 1e10
#: (the paper: 1e5)
KN_OVER_P0 = (300.0, 1e10)
#: the furthest a disk or the wall may move in one step (d): 0.1 (the Verlet skin is 0.3)
MAX_STEP_MOVE = 0.1


def _check_scales(cfg: dict) -> None:
    """Consistency of the scales: stages of a bounded number of steps, stiffness against the
    pressure, and nothing (a disk, the wall, the damping) that moves too far in one step.
    Each rule raises ConfigError naming the parameter(s)."""
    dt = cfg["dt"]
    # a stage runs at least one steady_block
    for name in ("prep_max_time", "steady_max_time", "t_production", "steady_block"):
        steps = cfg[name] / dt
        if steps > MAX_STAGE_STEPS:
            raise ConfigError(
                f"parameters 'dt' = {dt!r} and {name!r} = {cfg[name]!r} make a stage of "
                f"{name} / dt = {steps:.3g} steps; expected at most {MAX_STAGE_STEPS:.0e} "
                f"steps (days of computing): a larger dt or a smaller {name}"
            )
    ratio = cfg["k_n"] / cfg["P0"]
    if not KN_OVER_P0[0] <= ratio <= KN_OVER_P0[1]:
        raise ConfigError(
            f"parameters 'k_n' = {cfg['k_n']!r} and 'P0' = {cfg['P0']!r}: k_n / P0 = "
            f"{ratio:.3g}, expected in [{KN_OVER_P0[0]:g}, {KN_OVER_P0[1]:g}] (the stiffness "
            "against the pressure: below, the overlaps approach the kernels' limit of 0.1 of a "
            "radius; the paper has 1e5)"
        )
    # (name, value, bound, how the bound is written, upper bound?): a disk or the wall would
    # move more than MAX_STEP_MOVE in one step
    move = MAX_STEP_MOVE
    g_min = wall_extent(cfg) * cfg["P0"] * dt / move
    extent = "L_x L_z" if cfg["dimension"] == 3 else "L_x"
    rules = [
        ("V_top", abs(cfg["V_top"]), move / dt, f"{move:g} d / dt (in absolute value)", True),
        ("init_velocity", 6 * cfg["init_velocity"], move / dt, f"{move:g} d / (6 dt)", True),
        ("prep_compress_speed", cfg["prep_compress_speed"], move / dt, f"{move:g} d / dt", True),
    ]
    rules += [(g, cfg[g], g_min, f"{extent} P0 dt / {move:g} d", False)
              for g in ("g_p", "prep_g_p", "production_g_p")]  # fmt: skip
    for name, value, bound, text, upper in rules:
        if (value > bound) if upper else (value < bound):
            shown = bound / 6 if name == "init_velocity" else bound
            what = "a disk" if name == "init_velocity" else "the wall"
            raise ConfigError(
                f"parameter {name!r} must be {'<=' if upper else '>='} {text} = {shown:.4g} "
                f"(beyond, {what} would move more than {move:g} d in one step of dt = {dt:g})"
                f", got {cfg[name]!r}"
            )


#: :func:`run_memory_estimate` (bytes): the interpreter with numba, pandas and pyarrow loaded,
#: and the state of a System per disk, each above its peak resident memory (calibration in
#: docs/errors.md#memory-estimates; ``benchmarks/vs_lammps.py --memory-only`` measures a run)
MEMORY_BASE = 300 * 2**20
MEMORY_PER_DISK = 600
#: a snapshot held until the next checkpoint (its particle rows and ~2 contact rows per disk),
#: plus half again for pandas' concatenation there
MEMORY_PER_DISK_SNAPSHOT = 320
#: a timeseries row (18 float64 columns, TS_COLUMNS), twice: the rows and their stacked copy
MEMORY_PER_TIMESERIES_ROW = 288
#: an upper bound of the simulator's speed (particle-steps per second; twice its 2-thread speed
#: in docs/performance.md): how many snapshots at most accumulate between two checkpoints
MAX_PARTICLE_STEPS_PER_S = 1e8


def run_memory_estimate(cfg: dict) -> dict:
    """Memory (bytes) of ``granflow simulate`` with the validated ``cfg``, by part.

    The state of the disks (wall disks included, 2 :func:`n_wall_disks`) and, in production,
    the snapshots taken between two checkpoints (at most all of them, at most as many as the
    fastest conceivable run takes within ``checkpoint_interval_s``), which stay in memory until
    the checkpoint writes them.
    """
    n = cfg["N"] + 2 * n_wall_disks(cfg["L_x"])
    nsnap = max(1, round(cfg["t_production"] / cfg["snapshot_interval"]))
    snap_steps = max(1, round(cfg["snapshot_interval"] / cfg["dt"]))
    per_interval = cfg["checkpoint_interval_s"] * MAX_PARTICLE_STEPS_PER_S / (n * snap_steps)
    pending = min(nsnap, math.ceil(per_interval) + 1)
    # every timeseries row of the run is held (the preparation's for run.json's record), and
    # stacked once more at a checkpoint
    t_all = 2 * cfg["prep_max_time"] + cfg["steady_max_time"] + cfg["t_production"]
    rows = t_all / cfg["timeseries_interval"]
    return {
        "interpreter and libraries": MEMORY_BASE,
        f"the state of {n} disks": n * MEMORY_PER_DISK,
        f"{pending} snapshots held until a checkpoint": pending * n * MEMORY_PER_DISK_SNAPSHOT,
        f"{rows:.3g} timeseries rows (timeseries_interval = {cfg['timeseries_interval']:g} over "
        f"up to {t_all:g} time units)": rows * MEMORY_PER_TIMESERIES_ROW,
    }


#: the most dilute sheared cell :func:`max_cell_height` allows for (solid fraction); the
#: collisional runs of the study have 0.25 (quick cell, V_top = 100) to 0.46 (paper cell)
NU_MIN_PLAUSIBLE = 0.05


def max_cell_height(cfg: dict, nu_min: float = NU_MIN_PLAUSIBLE) -> float:
    """Height (d) the cell of ``cfg`` would have at solid fraction ``nu_min``: an upper bound of
    the cell height of any run of these parameters, for checks before the run (a window wider
    than this cannot fit)."""
    p = cfg["polydispersity"]
    area = cfg["N"] * math.pi / 4.0 * (1.0 + p * p / 3.0)  # <d^2> of diameters in [1-p, 1+p]
    return area / (cfg["L_x"] * nu_min) + 2.0 * (1.0 + p)
