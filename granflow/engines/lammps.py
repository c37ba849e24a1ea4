r"""LAMMPS as the engine of ``granflow simulate --engine lammps`` (issue 26; 2D and 3D).

Contract: :func:`run` takes the validated parameters of :func:`granflow.config.make_config`
(the same as granflow's DEM) and writes the same run directory as :func:`granflow.dem.runner.run`
(``run.json``, ``particles.parquet``, ``contacts.parquet``, ``timeseries.parquet``,
``timeseries_preparation.parquet``), so that ``granflow average`` and the study read it
unchanged. The pieces:

* :func:`find_lammps`: the ``lmp`` executable of the ``lammps[mpi]`` wheel (the ``lammps``
  extra of pyproject.toml) and the ``mpirun`` next to it; :class:`LammpsMissing` names the
  extra when it is not installed.
* :func:`write_data`: a LAMMPS data file of disk arrays (granflow's own initial state,
  :func:`granflow.dem.setup.initial_state`, or a saved state: the same lattice, sizes, rough
  walls and velocities as granflow's run of that seed); also used by
  ``benchmarks/lammps_crosscheck.py``.
* :func:`input_script`: the LAMMPS input of one *segment* of the run, its parameters from the
  config (docs/interop.md lists the mapping): ``pair granular`` hooke with ``damping
  coeff_restitution`` and ``tangential linear_history`` (k_t, gamma_t = 0, mu), disc inertia
  (``nve/sphere disc``), both wall rows in ``fix freeze`` (pair granular then takes a wall disk
  as infinitely massive, m_eff = m_i, as granflow does), the bottom row at rest, the top row
  moved by ``fix move variable`` at V_top in x and by granflow's wall law in y: the force of the
  grains on it (``fix store/force`` before the freeze) gives P_w and dH/dt = (P_w - P0) L_x /
  g_p ('paper'), or the split law of the preparation and of ``production_wall: filtered``,
  dH/dt = (Pbar - P0) L_x / g_soft + (P_w - Pbar) L_x / g_p, with granflow's Pbar, the running
  mean Pbar += (P_w - Pbar) dt / prep_filter_time each step, kept as the x coordinate of one
  non-interacting filter atom (:func:`filter_atom`) so that every restart file carries it. The
  timeseries rows of granflow (``fix ave/time``: P_w and the wall shear forces averaged over
  every step since the last row, H, kinetic energies and contacts at the row) and, in
  production, the dumps of the recipe of docs/interop.md at the snapshot times.
* :class:`_LammpsRunner`: granflow's protocol (:class:`granflow.dem.runner._Runner`: the stages
  compress, prep, steady, production, their wall laws and their tests on the same timeseries
  rows) with LAMMPS doing the steps: one LAMMPS process (``mpirun -np ranks lmp``) per stretch
  between two decision points, each starting from the restart file the previous one wrote;
  the protocol state is saved after each, so a killed run continues from the newest restart.
  The work directory is the run directory's ``checkpoint/``; once the run is complete its
  inputs and logs stay in ``lammps/``, the restarts and dumps are removed.
* the dumps become the run directory with :func:`granflow.io.lammps.import_lammps` (``granflow
  import lammps``); run.json is granflow's (:func:`granflow.dem.protocol.run_metadata`) with
  the importer's record under ``import`` and the engine's under ``engine``.

What LAMMPS cannot do as granflow does is refused by :func:`check_config` (``gamma_t`` != 0:
LAMMPS' tangential damping is a multiple of the normal one, not a constant).

3D (``dimension: 3``, spheres; docs/interop.md "LAMMPS as the engine", "3D"): the initial state
:func:`granflow.dem.setup.initial_state_3d` written by :func:`write_data_3d`, the same input
with ``dimension 3``, ``set density 6/pi`` (m = d^3), ``nve/sphere`` (I = 2/5 m r^2), the wall
law with the wall's area A = L_x L_z in place of L_x (P_w = F_y / A, dH/dt = (P_w - P0) A / g),
3D kinetic energies and the 3D dump recipe (:func:`_dimension_lines`); the protocol's tests use
A (:func:`granflow.config.wall_extent`); the dumps are imported with ``dimension=3`` and
run.json has ``dimension`` 3 and ``L_z`` (:func:`_as_3d`). ``init_state`` is refused in 3D.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from granflow import _io, schema
from granflow._io import DirectoryLock, check_output_dir, write_json_atomic
from granflow.config import ConfigError, make_config
from granflow.dem.diagnostics import TS_STATE_COLUMNS
from granflow.dem.outdir import existing_run
from granflow.dem.protocol import (
    PREP_TIMESERIES,
    _steps,
    production_drift,
    run_metadata,
    timeseries_frame,
)
from granflow.dem.runner import Interrupted, _Runner
from granflow.dem.wall import WallLaw

#: the pyproject extra that installs LAMMPS (the ``lammps[mpi]`` wheel of PyPI)
EXTRA = "lammps"
#: area density of the disks: m = d^2 (granflow's mass), LAMMPS ``set density/disc``
DENSITY_2D = 4.0 / math.pi
#: volume density of the spheres: m = d^3 (a sphere of d = 1 has m = 1), LAMMPS ``set density``
DENSITY_3D = 6.0 / math.pi
#: LAMMPS atom types: flowing disks, bottom-wall disks, top-wall disks
TYPES = {schema.KIND_FLOWING: 1, schema.KIND_BOTTOM_WALL: 2, schema.KIND_TOP_WALL: 3}
#: the name of the LAMMPS input in the work directory, and the directory the input and logs
#: stay in once the run is complete
INPUT = "in.lammps"
KEPT_DIR = "lammps"
#: the first words of the input (how a run directory's lammps/ is known to be the engine's)
HEADER = "# granflow simulate --engine lammps:"
#: the protocol state of the work directory (written after each segment)
STATE = "engine_state.json"
#: how the filtered law's Pbar is kept (:func:`input_script`), written into STATE: restarts of
#: a run without it (a restarted window, before 2026-12-21) cannot be continued
PBAR_FILTER = "atom"
#: the columns of the contact dump, the recipe of docs/interop.md (granflow import lammps' default)
PAIR_COLUMNS = "c_pp[1] c_pp[2] " + " ".join(f"c_pl[{k}]" for k in range(1, 7))
#: the same of a 3D run (the 3D recipe: dx dy dz, the normal force, the tangential p1 p2 p3)
PAIR_COLUMNS_3D = "c_pp[1] c_pp[2] " + " ".join(f"c_pl[{k}]" for k in range(1, 10))
#: digits of the dumped floats (LAMMPS' default %g keeps 6)
DUMP_FORMAT = "%.15g"


class LammpsMissing(ConfigError):
    """``engine: lammps`` without LAMMPS installed."""


class LammpsFailed(RuntimeError):
    """A LAMMPS process ended with an error (the message has its log's tail)."""


#: the environment variable naming a LAMMPS executable to use instead of the wheel's
LMP_ENV = "GRANFLOW_LMP"


def find_lammps(executable: str | os.PathLike | None = None) -> dict:
    """``{"lmp", "mpirun", "env", "source"}``: the LAMMPS executable and the ``mpirun`` to start
    its ranks. ``executable`` (``granflow simulate --lmp``), else the environment variable
    ``GRANFLOW_LMP``, names a LAMMPS of the user's own (a cluster's module: a path, or a name
    on ``PATH``; its ``mpirun`` the one on ``PATH``, its environment unchanged); without either,
    the ``lammps[mpi]`` wheel of this Python (the ``lammps`` extra of pyproject.toml, its
    MPICH's ``mpirun`` next to the interpreter). :class:`LammpsMissing` names what is missing:
    the extra, or the executable that is not one."""
    chosen = executable if executable is not None else os.environ.get(LMP_ENV) or None
    if chosen is not None:
        given = str(chosen)
        path = shutil.which(given) if os.sep not in given else given
        if path is None or not (os.path.isfile(path) and os.access(path, os.X_OK)):
            origin = "--lmp" if executable is not None else f"${LMP_ENV}"
            raise LammpsMissing(
                f"{origin} {given!r}: expected a LAMMPS executable (an executable file, or the "
                "name of one on PATH), found none"
            )
        mpirun = shutil.which("mpirun")
        env = dict(os.environ, OMP_NUM_THREADS="1")
        return {"lmp": os.path.abspath(path), "mpirun": mpirun, "env": env, "source": "user"}
    spec = importlib.util.find_spec("lammps")
    lmp = None
    if spec is not None and spec.submodule_search_locations:
        for where in spec.submodule_search_locations:
            if os.access(os.path.join(where, "lmp"), os.X_OK):
                lmp = os.path.join(where, "lmp")
                break
    if lmp is None:
        raise LammpsMissing(
            "engine 'lammps' needs LAMMPS, which is not installed in this Python environment "
            f"({sys.prefix}): pip install -e '.[{EXTRA}]' (the lammps[mpi] wheel from PyPI, "
            f"README 'Install'), or name your own LAMMPS with --lmp PATH or ${LMP_ENV}"
        )
    bindir = Path(sys.executable).parent
    mpirun = bindir / "mpirun"
    if not mpirun.exists():
        mpirun = Path(lmp).parent / "mpirun"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    lib = str(Path(sys.prefix) / "lib")
    env["LD_LIBRARY_PATH"] = os.pathsep.join(p for p in (lib, env.get("LD_LIBRARY_PATH")) if p)
    return {"lmp": lmp, "mpirun": str(mpirun) if mpirun.exists() else None, "env": env,
            "source": "wheel"}  # fmt: skip


def launcher_command(launcher: str | list | None, ranks: int) -> list | None:
    """The command before ``lmp`` (``granflow simulate --launcher``): a string split as a shell
    would (``shlex``) with ``{ranks}`` replaced by the rank count, e.g. ``"srun -n {ranks}"``
    or ``"mpirun -np {ranks} --bind-to core"``; a list is taken as it is; None: the engine's
    default (``mpirun -launcher fork -np ranks``, or ``lmp`` alone for one rank). ConfigError
    for an empty launcher or an unknown ``{...}`` field."""
    if launcher is None or isinstance(launcher, list):
        return launcher
    try:
        words = [w.format(ranks=ranks) for w in shlex.split(launcher)]
    except (KeyError, IndexError, ValueError) as exc:
        raise ConfigError(
            f"--launcher {launcher!r}: expected a command with at most the field {{ranks}} "
            f"({exc!r})"
        ) from None
    if not words:
        raise ConfigError("--launcher '': expected a command, e.g. 'srun -n {ranks}'")
    return words


def lammps_version(lmp: dict | None = None) -> str | None:
    """The LAMMPS version: the ``lammps`` wheel's (``lmp`` None or the wheel's), or for a user's
    executable the release line of its ``-h`` output (None: not found)."""
    from importlib.metadata import PackageNotFoundError, version

    if lmp is not None and lmp.get("source") == "user":
        try:
            out = subprocess.run([lmp["lmp"], "-h"], capture_output=True, text=True,
                                 env=lmp["env"], timeout=60).stdout  # fmt: skip
        except (OSError, subprocess.SubprocessError):
            return None
        for line in out.splitlines():
            if "Simulator - " in line:
                return line.split("Simulator - ", 1)[1].strip()
        return None
    try:
        return version("lammps")
    except PackageNotFoundError:
        return None


def check_config(cfg: dict) -> None:
    """Refuse the parameters LAMMPS cannot run as granflow does (``gamma_t`` != 0), and what
    the 3D engine does not support (``init_state``: the saved states are 2D)."""
    if cfg["dimension"] == 3 and cfg["init_state"] is not None:
        raise ConfigError(
            f"parameter 'init_state' = {cfg['init_state']!r}: with 'dimension' = 3 the run "
            "starts from the 3D lattice (init_state must be null; the saved states are 2D)"
        )
    if cfg["gamma_t"] != 0.0:
        raise ConfigError(
            f"parameter 'gamma_t' = {cfg['gamma_t']!r}: engine 'lammps' needs gamma_t = 0 (its "
            "tangential damping is a multiple of the pair's normal damping, not granflow's "
            "constant gamma_t; docs/interop.md)"
        )


# ----------------------------------------------------------------------------- the input


def write_data(arrays: dict, L_x: float, path, title: str = "granflow") -> dict:
    """A LAMMPS data file (``atom_style sphere``, 2D) of disk arrays ``x, y, vx, vy, omega,
    radius, kind`` (kinds 0, 1, 2 -> types 1, 2, 3; ids 1, 2, ... in array order; density 1,
    the input sets the mass m = d^2 with ``set density/disc 4/pi``). Returns the box."""
    x, y = np.asarray(arrays["x"], float), np.asarray(arrays["y"], float)
    r = np.asarray(arrays["radius"], float)
    kind = np.asarray(arrays["kind"])
    types = np.array([TYPES[int(k)] for k in kind])
    ylo = float((y - r).min()) - 1.0
    yhi = float((y + r).max()) + 1.0
    lines = [title, "", f"{len(x)} atoms", "3 atom types", "", f"0.0 {float(L_x)!r} xlo xhi",
             f"{ylo!r} {yhi!r} ylo yhi", "-0.5 0.5 zlo zhi", "", "Atoms # sphere", ""]  # fmt: skip
    for k in range(len(x)):
        lines.append(
            f"{k + 1} {types[k]} {2 * float(r[k])!r} 1.0 {float(x[k])!r} {float(y[k])!r} 0.0"
        )
    lines += ["", "Velocities", ""]
    vx, vy, om = (np.asarray(arrays[c], float) for c in ("vx", "vy", "omega"))
    for k in range(len(x)):
        lines.append(f"{k + 1} {float(vx[k])!r} {float(vy[k])!r} 0.0 0.0 0.0 {float(om[k])!r}")
    Path(path).write_text("\n".join(lines) + "\n")
    return {"xlo": 0.0, "xhi": float(L_x), "ylo": ylo, "yhi": yhi, "atoms": len(x)}


def write_data_3d(arrays: dict, L_x: float, L_z: float, path, title: str = "granflow") -> dict:
    """A 3D LAMMPS data file (``atom_style sphere``) of sphere arrays ``x, y, z, vx, vy, vz,
    omega_x, omega_y, omega_z, radius, kind`` (:func:`granflow.dem.setup.initial_state_3d`;
    kinds 0, 1, 2 -> types 1, 2, 3; ids 1, 2, ... in array order; density 1, the input sets
    the mass m = d^3 with ``set density 6/pi``), box [0, L_x) x [y_min - 1, y_max + 1] x
    [0, L_z). Returns the box."""
    col = {c: np.asarray(arrays[c], float) for c in ("x", "y", "z", "vx", "vy", "vz", "omega_x",
                                                      "omega_y", "omega_z", "radius")}  # fmt: skip
    x, y, z, r = col["x"], col["y"], col["z"], col["radius"]
    types = np.array([TYPES[int(k)] for k in np.asarray(arrays["kind"])])
    ylo = float((y - r).min()) - 1.0
    yhi = float((y + r).max()) + 1.0
    lines = [title, "", f"{len(x)} atoms", "3 atom types", "", f"0.0 {float(L_x)!r} xlo xhi",
             f"{ylo!r} {yhi!r} ylo yhi", f"0.0 {float(L_z)!r} zlo zhi", "", "Atoms # sphere",
             ""]  # fmt: skip
    for k in range(len(x)):
        lines.append(f"{k + 1} {types[k]} {2 * float(r[k])!r} 1.0 {float(x[k])!r} "
                     f"{float(y[k])!r} {float(z[k])!r}")  # fmt: skip
    lines += ["", "Velocities", ""]
    for k in range(len(x)):
        v = " ".join(repr(float(col[c][k])) for c in ("vx", "vy", "vz", "omega_x", "omega_y",
                                                     "omega_z"))  # fmt: skip
        lines.append(f"{k + 1} {v}")
    Path(path).write_text("\n".join(lines) + "\n")
    return {"xlo": 0.0, "xhi": float(L_x), "ylo": ylo, "yhi": yhi, "zlo": 0.0,
            "zhi": float(L_z), "atoms": len(x)}  # fmt: skip


def filter_atom(box: dict) -> dict:
    """The input's variables of the filter atom (:func:`input_script`) for the data file of
    ``box`` (:func:`write_data`): the id after the grains', x = L_x / 2 (Pbar = 0 at the start,
    as granflow's), y inside the box."""
    return {"idf": int(box["atoms"]) + 1, "xf": 0.5 * float(box["xhi"]),
            "yf": float(box["ylo"]) + 0.5}  # fmt: skip


def input_parameters(cfg: dict) -> dict:
    """The config's values as the input writes them (``variable NAME equal VALUE``); a 3D
    config also the depth ``Lz``."""
    depth = {"Lz": cfg["L_z"]} if cfg["dimension"] == 3 else {}
    return {
        "Lx": cfg["L_x"],
        **depth,
        "kn": cfg["k_n"],
        "kt": cfg["k_t"],
        "en": cfg["e_n"],
        "mu": cfg["mu"],
        "dt": cfg["dt"],
        "Vtop": cfg["V_top"],
        "P0": cfg["P0"],
        "skin": cfg["skin"],
        "nts": _steps(cfg["timeseries_interval"], cfg["dt"]),
        "nsnap": _steps(cfg["snapshot_interval"], cfg["dt"]),
    }


def input_script(cfg: dict) -> str:
    """The LAMMPS input of every segment of the run of ``cfg`` (module docstring). Per
    segment (``-var``): ``fresh`` (1: ``start`` is the data file, 0: a restart file),
    ``start``, ``prefix`` (of its output files), ``nsteps``, the wall law (``filtered`` 0/1,
    ``gsoft``, ``gfast``, ``frate``: dt / tau of Pbar's running mean, 0 for the paper law),
    ``dump`` 0/1 and the first and last snapshot steps ``d0``, ``d1``; for the data file the
    filter atom's id ``idf`` and place ``xf``, ``yf``.

    Pbar, granflow's running mean of P_w (:func:`granflow.dem.wall._wall_update`: Pbar +=
    (P_w - Pbar) dt / tau each step, from 0 at the start of the run), is the x coordinate of
    one extra atom of type 4 (``filt``: no pair interactions, not integrated, not dumped), x =
    L_x / 2 + Pbar, moved each step by ``fix move`` at the velocity (P_w - Pbar) frate / dt
    before the top wall moves: the same recursion as granflow's, kept in every restart file,
    so it runs on unbroken across the segments of a run as granflow's does."""
    p = input_parameters(cfg)
    var = "\n".join(f"variable        {k} equal {v!r}" for k, v in p.items())
    d = _dimension_lines(cfg["dimension"])
    return f"""\
{HEADER} one segment of the run (granflow.engines.lammps{d["title"]}).
# N = {cfg["N"]}, seed = {cfg["seed"]}; docs/interop.md maps every parameter.
{var}

if "${{fresh}} == 1" then &
  "units lj" "dimension {cfg["dimension"]}" "atom_style sphere" "atom_modify map array" &
  "boundary p m p" "read_data ${{start}} extra/atom/types 1" &
  "set group all {d["density"]}" "create_atoms 4 single ${{xf}} ${{yf}} 0.0 units box" &
else &
  "atom_modify map array" "read_restart ${{start}}"
comm_modify     vel yes
group           free type 1
group           bot type 2
group           top type 3
group           walls type 2 3
group           grains type 1 2 3
group           filt type 4

pair_style      granular
pair_coeff      * * hooke ${{kn}} ${{en}} tangential linear_history ${{kt}} 0.0 ${{mu}} &
                damping coeff_restitution
neighbor        ${{skin}} bin
neigh_modify    delay 0 every 1 check yes exclude type 2 2 exclude type 3 3 exclude type 2 3 &
                exclude group filt all
timestep        ${{dt}}

{d["integrate"]}
fix             sf all store/force
fix             frz walls freeze
compute         ftop top reduce sum f_sf[1] f_sf[2]
compute         fbot bot reduce sum f_sf[1] f_sf[2]
{d["extent"]}variable        Pw equal c_ftop[2]/{d["L"]}
variable        vx equal v_Vtop
# Pbar, the running mean of P_w: the filter atom's x - L_x / 2, moved first (fix order)
variable        pbar equal x[${{idf}}]-0.5*v_Lx
variable        vf equal (v_Pw-v_pbar)*${{frate}}/dt
fix             mvf filt move variable NULL NULL NULL v_vf NULL NULL
# the top wall: x at V_top, y by granflow's wall law (explicit Euler, forces of the last step)
if "${{filtered}} == 1" then &
  "variable vh equal (v_pbar-v_P0)*{d["L"]}/${{gsoft}}+(v_Pw-v_pbar)*{d["L"]}/${{gfast}}" &
else &
  "variable vh equal (v_Pw-v_P0)*{d["L"]}/${{gfast}}"
fix             mv top move variable NULL NULL NULL v_vx v_vh NULL

# granflow's timeseries rows: wall forces averaged over every step, the rest at the row
compute         ytop top reduce ave y
compute         ybot bot reduce ave y
variable        H equal c_ytop-c_ybot
{d["kinetic"]}
compute         ke free reduce sum v_ket v_ker
compute         cn all contact/atom
compute         ncn all reduce sum c_cn
variable        nc equal c_ncn/2
fix             tsw all ave/time 1 ${{nts}} ${{nts}} v_Pw c_ftop[1] c_fbot[1] &
                file ${{prefix}}.wall format " {DUMP_FORMAT}"
fix             tss all ave/time ${{nts}} 1 ${{nts}} v_H c_ke[1] c_ke[2] v_nc &
                file ${{prefix}}.state format " {DUMP_FORMAT}"
thermo_style    custom step ke v_H v_Pw v_pbar cpu
thermo_modify   norm no
thermo          $(10*v_nts)

# production: the dumps of docs/interop.md at the snapshot steps d0, d0 + nsnap, ..., d1
if "${{dump}} == 1" then &
  "variable snap equal stride(${{d0}},${{d1}},${{nsnap}})" &
  "compute pl all pair/local {d["pair_local"]} cutoff radius" &
  "compute pp all property/local patom1 patom2 cutoff radius" &
  "dump da grains custom 1 ${{prefix}}.atoms id type {d["atom_columns"]}" &
  "dump_modify da every v_snap format float {DUMP_FORMAT}" &
  "dump dp all local 1 ${{prefix}}.pairs {d["pair_columns"]}" &
  "dump_modify dp every v_snap format float {DUMP_FORMAT}"

run             ${{nsteps}}
write_restart   ${{prefix}}.restart
print           "SEGMENT END step $(step)"
"""


def _dimension_lines(dim: int) -> dict:
    """The parts of :func:`input_script` that differ between disks (2) and spheres (3): the
    mass (``set density/disc``: m = d^2; ``set density``: m = d^3), the integrator (disc
    inertia m r^2 / 2 with enforce2d; sphere inertia 2/5 m r^2), the wall's extent (L_x; the
    area L_x L_z), the kinetic energies, the dumped columns."""
    if dim == 2:
        return {
            "title": "",
            "density": f"density/disc {DENSITY_2D!r}",
            "integrate": "# flowing disks: velocity Verlet with disc inertia m r^2 / 2; wall "
            "disks: frozen (pair\n# granular: infinite mass), the forces on them stored first "
            "(fix order = definition order)\nfix             nve free nve/sphere disc\n"
            "fix             e2d all enforce2d",
            "extent": "",
            "L": "v_Lx",
            "kinetic": "variable        ket atom 0.5*mass*(vx*vx+vy*vy)\n"
            "compute         rw all property/atom radius omegaz\n"
            "variable        ker atom 0.25*mass*c_rw[1]*c_rw[1]*c_rw[2]*c_rw[2]",
            "pair_local": "dx dy fx fy p1 p2",
            "atom_columns": "x y vx vy omegaz radius mass",
            "pair_columns": PAIR_COLUMNS,
        }
    return {
        "title": ", 3D: spheres",
        "density": f"density {DENSITY_3D!r}",
        "integrate": "# flowing spheres: velocity Verlet with sphere inertia 2/5 m r^2; wall "
        "spheres: frozen (pair\n# granular: infinite mass), the forces on them stored first "
        "(fix order = definition order)\nfix             nve free nve/sphere",
        "extent": "# the wall's area: P_w = F_y / A and dH/dt = (P_w - P0) A / g (2D: L_x)\n"
        "variable        A equal v_Lx*v_Lz\n",
        "L": "v_A",
        "kinetic": "variable        ket atom 0.5*mass*(vx*vx+vy*vy+vz*vz)\n"
        "compute         rw all property/atom radius omegax omegay omegaz\n"
        "variable        ker atom 0.2*mass*c_rw[1]*c_rw[1]*(c_rw[2]*c_rw[2]+c_rw[3]*c_rw[3]"
        "+c_rw[4]*c_rw[4])",
        "pair_local": "dx dy dz fx fy fz p1 p2 p3",
        "atom_columns": "x y z vx vy vz omegax omegay omegaz radius mass",
        "pair_columns": PAIR_COLUMNS_3D,
    }


def read_rows(prefix: Path) -> np.ndarray:
    """The timeseries rows (columns :data:`granflow.dem.diagnostics.TS_STATE_COLUMNS`: no
    energy ledger) of one segment: its ``.wall`` and ``.state`` files joined on the step."""
    wall = np.loadtxt(f"{prefix}.wall", comments="#", ndmin=2)
    state = np.loadtxt(f"{prefix}.state", comments="#", ndmin=2)
    if not len(wall) or not len(state):
        return np.zeros((0, len(TS_STATE_COLUMNS)))
    by_step = {int(s[0]): s for s in state}
    rows = []
    for w in wall:
        s = by_step.get(int(w[0]))
        if s is not None:  # step, t, H, P_w, ke_trans, ke_rot, n_contacts, F_top, F_bottom
            rows.append([w[0], 0.0, s[1], w[1], s[2], s[3], s[4], w[2], w[3]])
    return np.asarray(rows, float).reshape(-1, len(TS_STATE_COLUMNS))


# ----------------------------------------------------------------------------- the runner


class _State(SimpleNamespace):
    """What :class:`granflow.dem.runner._Runner` asks of the simulation and its system: step,
    time, H, the counts of run.json, and the wall law its stages set."""

    def set_wall_law(self, law, g_p, g_fast=None, tau=None):
        self.wall = {"law": int(law), "g_p": g_p, "g_fast": g_fast, "tau": tau}

    @property
    def system(self):
        return self


class _LammpsRunner(_Runner):
    """granflow's protocol with LAMMPS doing the steps (module docstring)."""

    def __init__(self, cfg: dict, out_dir: Path, lmp: dict, ranks: int, launcher: list | None):
        super().__init__(cfg, out_dir)
        self.lmp, self.ranks, self.launcher = lmp, ranks, launcher
        self.work = self.ckdir

    # ------------------------------------------------------------ fresh / resume / save
    def fresh(self):
        from granflow.dem.setup import initial_state, initial_state_3d, state_from_file

        cfg = self.cfg
        if (self.work / "meta.json").exists():
            raise ConfigError(
                f"{self.work} holds a checkpoint of granflow's own engine; continue it without "
                "--engine lammps, or use another --out"
            )
        shutil.rmtree(self.work, ignore_errors=True)
        self.work.mkdir(parents=True)
        title = f"granflow seed {cfg['seed']} N {cfg['N']}"
        if cfg["dimension"] == 3:
            init = initial_state_3d(cfg)
            box = write_data_3d(init, cfg["L_x"], cfg["L_z"], self.work / "start.data",
                                title + " 3D")  # fmt: skip
        else:
            init = state_from_file(cfg) if cfg["init_state"] else initial_state(cfg)
            box = write_data(init, cfg["L_x"], self.work / "start.data", title)
        (self.work / INPUT).write_text(input_script(cfg))
        nf = int(init["n_flow"])
        self.sim = _State(step=0, t=0.0, H=float(init["H"]), n=len(init["x"]), nf=nf,
                          nb=int(init["n_bottom"]), it0=nf + int(init["n_bottom"]),
                          n_particles=len(init["x"]), n_builds=None, wall=None)  # fmt: skip
        self.phase_start = 0
        self.ts_prep, self.ts_prod = [], []
        self.snap_done = 0
        self.pending, self.chunks = [], []
        self.segments = []  # prefixes of the completed segments
        self.seconds = 0.0
        self.box = box
        self.info = {"H_initial": self.sim.H, "phases": {}, "steady_state": {"reached": False},
                     "snapshot_times": [], "init_state": init.get("source")}  # fmt: skip
        self._enter("steady" if cfg["init_state"] else "compress")
        self.save()

    def save(self):
        """The protocol state after a segment (the arrays in ``ts.npz``, then the JSON)."""
        np.savez(self.work / "ts.tmp.npz", ts_prep=_stack(self.ts_prep),
                 ts_prod=_stack(self.ts_prod))  # fmt: skip
        os.replace(self.work / "ts.tmp.npz", self.work / "ts.npz")
        sim = {k: getattr(self.sim, k) for k in ("step", "t", "H", "n", "nf", "nb", "it0", "wall")}
        write_json_atomic(self.work / STATE, {
            "config": json.loads(json.dumps(self.cfg)), "phase": self.phase,
            "phase_start": self.phase_start, "snap_done": self.snap_done, "info": self.info,
            "segments": self.segments, "sim": sim, "seconds": self.seconds, "box": self.box,
            "pbar": PBAR_FILTER,
        })  # fmt: skip

    def resume(self) -> bool:
        path = self.work / STATE
        if not path.is_file():
            return False
        st = json.loads(path.read_text())
        if st.get("pbar") != PBAR_FILTER:
            raise ConfigError(
                f"{self.work} holds a LAMMPS run of a granflow before 2026-12-21, whose "
                "restart files have no filter atom (its Pbar was a window restarted at each "
                "segment); finish it with that granflow, or delete it to start afresh"
            )
        from granflow.dem.protocol import _result_config

        if _result_config(st["config"]) != json.loads(json.dumps(_result_config(self.cfg))):
            raise ConfigError(f"{self.work} holds a LAMMPS run of another configuration; use "
                              "another --out")  # fmt: skip
        ts = np.load(self.work / "ts.npz")
        self.ts_prep = [ts["ts_prep"]] if len(ts["ts_prep"]) else []
        self.ts_prod = [ts["ts_prod"]] if len(ts["ts_prod"]) else []
        self.phase, self.phase_start = st["phase"], int(st["phase_start"])
        self.snap_done, self.info, self.segments = int(st["snap_done"]), st["info"], st["segments"]
        self.seconds, self.box = float(st["seconds"]), st["box"]
        self.sim = _State(**st["sim"], n_particles=st["sim"]["n"], n_builds=None)
        self.pending, self.chunks = [], []
        return True

    # ------------------------------------------------------------ one LAMMPS segment
    def _wall_vars(self) -> dict:
        """The stage's wall law as the input's variables (:func:`input_script`): Pbar moves
        at the rate of granflow's (``System.set_prep_law``: min(1, dt / tau)), and not under
        the paper's law, as in granflow."""
        w = self.sim.wall
        if w["law"] == int(WallLaw.PAPER):
            return {"filtered": 0, "gsoft": w["g_p"], "gfast": w["g_p"], "frate": 0.0}
        frate = min(1.0, self.dt / float(w["tau"]))
        return {"filtered": 1, "gsoft": w["g_p"], "gfast": w["g_fast"], "frate": frate}

    def command(self, variables: dict, log: str) -> list:
        cmd = [self.lmp["lmp"], "-in", INPUT, "-log", log, "-screen", "none", "-nocite"]
        for k, v in variables.items():
            cmd += ["-var", k, repr(v) if isinstance(v, float) else str(v)]
        if self.launcher is not None:
            return [*self.launcher, *cmd]
        if self.ranks > 1:
            # hydra forks the ranks on this node (also inside a SLURM job: no nested srun)
            return [self.lmp["mpirun"], "-launcher", "fork", "-np", str(self.ranks), *cmd]
        return cmd

    def segment(self, nsteps: int, snaps: tuple | None = None) -> np.ndarray:
        """Run ``nsteps`` steps in one LAMMPS process from the newest restart (the data file
        for the first); ``snaps``: (first, last) snapshot step dumped. Returns its rows."""
        k = len(self.segments)
        prefix = f"seg{k:05d}"
        start = "start.data" if k == 0 else f"{self.segments[-1]}.restart"
        var = {"fresh": int(k == 0), "start": start, "prefix": prefix, "nsteps": nsteps,
               **self._wall_vars(), "dump": int(snaps is not None),
               "d0": snaps[0] if snaps else 0, "d1": snaps[1] if snaps else 0,
               **filter_atom(self.box)}  # fmt: skip
        for f in self.work.glob(f"{prefix}.*"):
            f.unlink()
        cmd = self.command(var, f"{prefix}.log")
        t0 = time.perf_counter()
        proc = self.proc = subprocess.Popen(cmd, cwd=self.work, env=self.lmp["env"],
                                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                            start_new_session=True)  # fmt: skip
        output, _ = proc.communicate()
        self.proc = None
        self._stop_if()  # a signal stopped it: the newest restart is the previous segment's
        self.seconds += time.perf_counter() - t0
        self.session_seconds += time.perf_counter() - t0
        self.session_steps += nsteps
        if proc.returncode != 0 or not (self.work / f"{prefix}.restart").exists():
            log = self.work / f"{prefix}.log"
            text = (log.read_text(errors="replace") if log.exists() else "") + output.decode(
                errors="replace"
            )
            errors = [ln.strip() for ln in text.splitlines() if "ERROR" in ln] or ["no ERROR line"]
            raise LammpsFailed(
                f"LAMMPS stretch {prefix} failed (exit code {proc.returncode}): {errors[0]}; its "
                f"log: {log} (the run continues from the restart before it once that is fixed)"
            )
        rows = read_rows(self.work / prefix)
        rows = rows[rows[:, 0] > self.sim.step] if len(rows) else rows
        if len(rows):
            rows[:, 1] = rows[:, 0] * self.dt
        self.sim.step += nsteps
        self.sim.t = self.sim.step * self.dt
        if len(rows):
            self.sim.H = float(rows[-1, 2])
        self.segments.append(prefix)
        return rows

    # ------------------------------------------------------------ the protocol
    def _on_signal(self, signum, _frame):
        """SIGINT / SIGTERM: stop the running LAMMPS process; the loop stops after it."""
        self.stop = signum
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)

    def _stop_if(self):
        if self.stop:
            raise Interrupted(self.stop, self.sim.step, self.work)

    def loop(self, progress: bool = False):
        self.stop, self.proc = None, None
        self.session_seconds, self.session_steps = 0.0, 0
        sigs = (signal.SIGTERM, signal.SIGINT)
        old = {}
        if threading.current_thread() is threading.main_thread():
            old = {s: signal.signal(s, self._on_signal) for s in sigs}
        try:
            self._loop(progress)
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    def _loop(self, progress: bool):
        while self.phase != "done":
            if self.phase == "production":
                self._production_segment()
            else:
                rows = self.segment(self._next_stop() - self.sim.step)
                if len(rows):
                    self.ts_prep.append(rows)
                self._decide()
            self.save()
            self._stop_if()
            if progress:
                print(f"granflow simulate --engine lammps: {self.phase} t = {self.sim.t:g} "
                      f"H = {self.sim.H:.3f}", file=sys.stderr, flush=True)  # fmt: skip
        self.info["wall_seconds_last_session"] = self.session_seconds
        self.info["particle_steps_per_s"] = (
            self.session_steps * self.sim.n / self.session_seconds
            if self.session_seconds > 0
            else None
        )

    def _production_segment(self):
        """A stretch of production (about steady_block long, whole rows), dumping the
        snapshots that fall into it."""
        first = self.phase_start + self.snap_steps
        last = self.phase_start + self.nsnap * self.snap_steps
        block = _steps(self.cfg["steady_block"], self.dt)
        block = max(self.ts_every, block // self.ts_every * self.ts_every)
        stop = min(self.sim.step + block, last)
        k0 = self.snap_done + 1  # the next snapshot
        d0 = self.phase_start + k0 * self.snap_steps
        snaps = (d0, min(last, stop)) if d0 <= stop else None
        rows = self.segment(stop - self.sim.step, snaps)
        if len(rows):
            self.ts_prod.append(rows)
        while self.snap_done < self.nsnap and first + self.snap_done * self.snap_steps <= stop:
            self.info["snapshot_times"].append(
                (self.phase_start + (self.snap_done + 1) * self.snap_steps) * self.dt
            )
            self.snap_done += 1
        if self.snap_done >= self.nsnap:
            self._leave("production")
            self.phase = "done"

    def finish(self) -> Path:
        from granflow.io.lammps import import_lammps

        out, work = self.out, self.work
        dumped = [s for s in self.segments if (work / f"{s}.atoms").exists()]
        imported = work / "imported"
        shutil.rmtree(imported, ignore_errors=True)
        imeta = import_lammps([work / f"{s}.atoms" for s in dumped],
                              [work / f"{s}.pairs" for s in dumped], imported,
                              kinds={2: "bottom", 3: "top"}, dt=self.dt,
                              dimension=self.cfg["dimension"])  # fmt: skip
        ts_prod = _stack(self.ts_prod)
        self.info["production_drift"] = production_drift(ts_prod, self.cfg)
        meta = run_metadata(self.cfg, self.sim, self.info, self.snap_done, self.ts_every * self.dt)
        three_d = self.cfg["dimension"] == 3
        if three_d:
            meta = _as_3d(meta, self.cfg)
        meta["engine"] = {
            "name": "lammps",
            "lammps_version": lammps_version(self.lmp),
            "executable": self.lmp["lmp"] if self.lmp.get("source") == "user" else "wheel",
            "launcher": self.launcher,
            "ranks": self.ranks,
            "segments": len(self.segments),
            "lammps_seconds": self.seconds,  # over every session
            "pressure_control": "the top wall by granflow's wall law of each stage (fix move "
            "variable: x at V_top, dH/dt from the force of the grains on it, fix store/force); "
            "the filtered law's Pbar: granflow's running mean of P_w (Pbar += (P_w - Pbar) "
            "dt / prep_filter_time each step), the x coordinate of one non-interacting atom "
            "moved by fix move, continuous across the segments",
            "contact": "pair granular hooke k_n e_n damping coeff_restitution, tangential "
            "linear_history k_t 0 mu; walls: fix freeze (m_eff = m of the flowing disk)",
            **(
                {
                    "spheres": "dimension 3: m = d^3 (set density 6/pi), nve/sphere (inertia "
                    "2/5 m r^2); walls: square grids of frozen spheres; the wall law with the "
                    "wall's area L_x L_z in place of L_x (P_w = F_y / (L_x L_z))"
                }
                if three_d
                else {}
            ),
            "input": f"{KEPT_DIR}/{INPUT}",
        }
        meta["import"] = {k: v for k, v in imeta.items() if k not in ("parameters",)}
        names = (schema.PARTICLES, schema.CONTACTS, schema.TIMESERIES, PREP_TIMESERIES,
                 schema.RUN_JSON)  # fmt: skip
        with _io.staged_files([out / n for n in names]) as tmp:
            for n in (schema.PARTICLES, schema.CONTACTS):
                shutil.copyfile(imported / n, tmp[out / n])
            _io.write_parquet_atomic(timeseries_frame(ts_prod, TS_STATE_COLUMNS),
                                     tmp[out / schema.TIMESERIES])  # fmt: skip
            _io.write_parquet_atomic(timeseries_frame(_stack(self.ts_prep), TS_STATE_COLUMNS),
                                 tmp[out / PREP_TIMESERIES])  # fmt: skip
            write_json_atomic(tmp[out / schema.RUN_JSON], meta)
        kept = out / KEPT_DIR
        shutil.rmtree(kept, ignore_errors=True)
        kept.mkdir()
        for f in [work / INPUT, *sorted(work.glob("seg*.log"))]:
            shutil.copy2(f, kept / f.name)
        shutil.rmtree(work, ignore_errors=True)
        return out


def _as_3d(meta: dict, cfg: dict) -> dict:
    """run.json of a 3D run: ``dimension`` 3 and ``L_z`` beside ``L_x`` (the 3D contract of
    :mod:`granflow.schema`), the wall laws of the stages' records with the wall's area L_x L_z
    where the 2D records write L_x."""
    out = {}
    for k, v in meta.items():
        if k == "L_x":
            out[schema.DIMENSION_KEY] = 3
            out["L_x"], out["L_z"] = v, cfg["L_z"]
        else:
            out[k] = v
    prep = out["preparation"] = dict(out["preparation"])
    for name, rec in prep.items():
        if isinstance(rec, dict) and isinstance(rec.get("wall_law"), str):
            prep[name] = {**rec, "wall_law": rec["wall_law"].replace("L_x", "(L_x L_z)")}
    out["preparation"]["protocol"] = out["preparation"]["protocol"].replace("P0 L_x", "P0 L_x L_z")
    return out


def _stack(rows) -> np.ndarray:
    rows = [r for r in rows if len(r)]
    return np.concatenate(rows, axis=0) if rows else np.zeros((0, 9))


def run(config: dict | None, out_dir, *, ranks: int | None = None, launcher=None,
        executable=None, progress: bool | None = None) -> Path:  # fmt: skip
    """The whole protocol with LAMMPS into the run directory ``out_dir`` (module docstring);
    ``ranks``: MPI ranks (default: the ``threads`` parameter); ``launcher``: the command
    before ``lmp`` instead of ``mpirun -launcher fork -np ranks`` (:func:`launcher_command`:
    e.g. ``"srun -n {ranks}"``); ``executable``: a LAMMPS of the user's own instead of the
    wheel's (:func:`find_lammps`). Errors as :func:`granflow.dem.runner.run`, plus
    :class:`LammpsMissing` and :class:`LammpsFailed`."""
    cfg = make_config(config)
    check_config(cfg)
    lmp = find_lammps(executable)
    ranks = int(ranks or cfg["threads"])
    launcher = launcher_command(launcher, ranks)
    if ranks > 1 and lmp["mpirun"] is None and launcher is None:
        raise LammpsMissing(f"no mpirun for {lmp['lmp']}: pip install -e '.[{EXTRA}]'"
                            " (lammps[mpi] brings MPICH's mpirun), put one on PATH, or give "
                            "--launcher")  # fmt: skip
    out = check_output_dir(out_dir)
    kept = out / KEPT_DIR / INPUT
    if (
        kept.is_file()
        and not (out / schema.RUN_JSON).exists()
        and kept.read_text().startswith(HEADER)
    ):  # a complete run whose files snakemake removed as incomplete: ours to redo
        shutil.rmtree(out / KEPT_DIR)
    if existing_run(out, cfg):
        done = json.loads((out / schema.RUN_JSON).read_text())
        if (done.get("engine") or {}).get("name", "granflow") != "lammps":
            raise ConfigError(f"run directory {str(out)!r} holds a run of engine granflow; "
                              "use another --out")  # fmt: skip
        return out
    out.mkdir(parents=True, exist_ok=True)
    with DirectoryLock(out):
        runner = _LammpsRunner(cfg, out, lmp, ranks, launcher)
        if not runner.resume():
            runner.fresh()
        runner.loop(cfg["progress"] if progress is None else progress)
        return runner.finish()
