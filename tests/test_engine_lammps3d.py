"""``granflow simulate --engine lammps`` with ``dimension: 3`` (spheres): the config's 3D
parameters and their errors (granflow's own DEM refuses dimension 3), the 3D initial state, its
data file, the 3D input parsed back against the config; with LAMMPS installed (the ``lammps``
extra) a tiny 3D run through the import and ``granflow average``: run.json of the 3D contract,
the wall law with the wall's area, and the exact sum rules of the averaged mass, volume and
momentum against the spheres of the snapshots; the same run on 2 MPI ranks, and one killed by
SIGTERM that continues from its newest 3D restart."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granflow import schema
from granflow.cli import main
from granflow.config import (
    ConfigError,
    make_config,
    n_wall_spheres,
    parameters_record,
    wall_extent,
)
from granflow.dem.protocol import _result_config
from granflow.dem.setup import initial_state_3d
from granflow.engines import lammps as E
from granflow.rundir import read_run

sys.path.insert(0, str(Path(__file__).parent))

from test_engine_lammps import _have_lammps, needs_lammps  # noqa: E402  (the same skip rule)

#: a tiny 3D cell: 200 spheres between two walls of 11 x 11 spheres, L_x = L_z = 10, a soft
#: contact (k_n = 1e4) for a large step; every stage a few blocks of 0.5 (seconds of LAMMPS)
TINY3D = dict(progress=False, dimension=3, L_x=10, N=200, k_n=1e4, dt=4e-4, g_p=1000,
              init_fill=1.0, init_spacing=1.25, init_velocity=0.1, prep_compress_speed=10,
              prep_g_p=30, prep_time=1, prep_max_time=4, steady_min_time=0.5,
              steady_max_time=1, steady_block=0.5, steady_nblocks=3, t_production=1,
              snapshot_interval=0.25, V_top=2, seed=3)  # fmt: skip


def _sets(**extra) -> list[str]:
    return ["--set", *(f"{k}={v}" for k, v in {**TINY3D, **extra}.items())]


# ----------------------------------------------------------------------------- the config


def test_dimension_and_depth_defaults():
    cfg2 = make_config()
    assert cfg2["dimension"] == 2 and cfg2["L_z"] is None
    # the records of a 2D run are those of before the 3D parameters existed
    assert "dimension" not in parameters_record(cfg2) and "L_z" not in parameters_record(cfg2)
    assert "dimension" not in _result_config(cfg2) and wall_extent(cfg2) == cfg2["L_x"]
    cfg3 = make_config(dict(TINY3D))
    assert cfg3["dimension"] == 3 and cfg3["L_z"] == cfg3["L_x"] == 10.0
    assert parameters_record(cfg3)["L_z"] == 10.0 and wall_extent(cfg3) == 100.0
    assert make_config(dict(TINY3D, L_z=12))["L_z"] == 12.0


@pytest.mark.parametrize(
    "bad, name",
    [
        ({"dimension": 1}, "dimension"),
        ({"dimension": 2.5}, "dimension"),
        ({"dimension": True}, "dimension"),
        ({"dimension": "3d"}, "dimension"),
        ({"L_z": 12.0}, "L_z"),  # a depth in 2D
        ({**TINY3D, "L_z": 3.0}, "L_z"),
        ({**TINY3D, "H_init": 4.0}, "H_init"),  # 200 spheres need 4 layers of 8 x 8
        ({**TINY3D, "dt": 2e-3}, "dt"),  # the sphere's m_eff = d_min^3 / 2
        ({**TINY3D, "g_p": 0.3}, "g_p"),  # below L_x L_z P0 dt / 0.1 = 0.4
    ],
)
def test_bad_3d_values_are_named(bad, name):
    with pytest.raises(ConfigError, match=f"'{name}'"):
        make_config(bad)


def test_granflow_engine_refuses_dimension_3(tmp_path, capsys):
    rc = main(["simulate", "--out", str(tmp_path / "run"), *_sets()])
    err = capsys.readouterr().err
    assert rc == 2 and "'dimension'" in err and "--engine lammps" in err
    assert not (tmp_path / "run").exists()


def test_lammps_engine_refuses_a_3d_init_state(tmp_path):
    state = tmp_path / "state.parquet"
    state.write_bytes(b"")
    with pytest.raises(ConfigError, match="'init_state'"):
        E.check_config(make_config(dict(TINY3D, init_state=str(state))))


# ----------------------------------------------------------------------------- the state


def test_initial_state_3d():
    cfg = make_config(TINY3D)
    s = initial_state_3d(cfg)
    nw = n_wall_spheres(10.0, 0.2) ** 2
    assert n_wall_spheres(10.0, 0.2) == 11  # spacing 10/11 <= 1.2 (1 - p) = 0.96
    kind = s["kind"]
    assert (kind == 0).sum() == 200 and (kind == 1).sum() == nw == (kind == 2).sum()
    assert s["n_flow"] == 200 and s["n_bottom"] == s["n_top"] == nw
    d = 2 * s["radius"]
    assert d.min() >= 0.8 and d.max() <= 1.2
    assert np.array_equal(s["mass"], d**3)  # density 6/pi
    assert np.all(s["y"][kind == 1] == 0.0) and np.all(s["y"][kind == 2] == s["H"])
    assert np.all((s["x"] >= 0) & (s["x"] < 10)) and np.all((s["z"] >= 0) & (s["z"] < 10))
    # no overlap (minimum image in x and z), wall spheres among themselves excepted
    pos = np.stack([s["x"], s["y"], s["z"]], axis=1)
    dl = pos[:, None, :] - pos[None, :, :]
    for a in (0, 2):
        dl[..., a] -= 10.0 * np.round(dl[..., a] / 10.0)
    gap = np.sqrt((dl**2).sum(-1)) - (s["radius"][:, None] + s["radius"][None, :])
    flowing = kind == 0
    pair = flowing[:, None] | flowing[None, :]
    np.fill_diagonal(pair, False)
    assert gap[pair].min() > 0.0
    walls = ~flowing
    assert np.all(s["vx"][kind == 2] == 2.0) and np.all(s["vx"][kind == 1] == 0.0)
    for c in ("vy", "vz", "omega_x", "omega_y", "omega_z"):
        assert np.all(s[c][walls] == 0.0)
    # the seed decides: the same state again, another one for another seed
    again = initial_state_3d(cfg)
    assert all(np.array_equal(again[k], s[k]) for k in ("x", "y", "z", "vx", "vz", "radius"))
    other = initial_state_3d(make_config(dict(TINY3D, seed=4)))
    assert not np.array_equal(other["vz"], s["vz"])


def test_data_file_is_the_3d_initial_state(tmp_path):
    cfg = make_config(TINY3D)
    init = initial_state_3d(cfg)
    box = E.write_data_3d(init, cfg["L_x"], cfg["L_z"], tmp_path / "start.data")
    lines = (tmp_path / "start.data").read_text().splitlines()
    n = len(init["x"])
    assert box["atoms"] == n and f"{n} atoms" in lines and "3 atom types" in lines
    assert "0.0 10.0 xlo xhi" in lines and "0.0 10.0 zlo zhi" in lines
    i = lines.index("Atoms # sphere") + 2
    atoms = np.array([ln.split() for ln in lines[i : i + n]], float)
    assert np.array_equal(atoms[:, 0], np.arange(1, n + 1))
    assert np.array_equal(atoms[:, 1], [E.TYPES[int(k)] for k in init["kind"]])
    assert [(atoms[:, 1] == t).sum() for t in (1, 2, 3)] == [200, 121, 121]
    assert np.array_equal(atoms[:, 2], 2 * init["radius"])
    # density 1 here; the input's `set density 6/pi` makes m = d^3 (the run's dumps show it)
    assert np.all(atoms[:, 3] == 1.0)
    for k, c in ((4, "x"), (5, "y"), (6, "z")):
        assert np.array_equal(atoms[:, k], init[c])
    assert box["ylo"] < (init["y"] - init["radius"]).min()
    assert box["yhi"] > (init["y"] + init["radius"]).max()
    j = lines.index("Velocities") + 2
    vel = np.array([ln.split() for ln in lines[j : j + n]], float)
    for k, c in enumerate(("vx", "vy", "vz", "omega_x", "omega_y", "omega_z"), start=1):
        assert np.array_equal(vel[:, k], init[c])


def test_3d_input_is_the_config():
    cfg = make_config(dict(TINY3D, L_z=12, e_n=0.7, mu=0.3, V_top=-1.5, P0=2.0))
    text = E.input_script(cfg)
    var = dict(re.findall(r"^variable\s+(\w+) equal (\S+)$", text, re.M))
    assert {k: float(var[k]) for k in E.input_parameters(cfg)} == {
        "Lx": 10.0, "Lz": 12.0, "kn": 1e4, "kt": 1e4 * 2 / 7, "en": 0.7, "mu": 0.3,
        "dt": 4e-4, "Vtop": -1.5, "P0": 2.0, "skin": cfg["skin"],
        "nts": round(cfg["timeseries_interval"] / 4e-4),
        "nsnap": round(cfg["snapshot_interval"] / 4e-4),
    }  # fmt: skip
    assert '"dimension 3"' in text and f'"set group all density {6 / math.pi!r}"' in text
    assert re.search(r"^fix\s+nve free nve/sphere$", text, re.M)
    assert "disc" not in text and "enforce2d" not in text
    # the wall law with the wall's area A = L_x L_z where 2D has L_x
    assert var["A"] == "v_Lx*v_Lz" and var["Pw"] == "c_ftop[2]/v_A"
    assert '"variable vh equal (v_Pw-v_P0)*v_A/${gfast}"' in text
    assert "(v_pbar-v_P0)*v_A/${gsoft}+(v_Pw-v_pbar)*v_A/${gfast}" in text
    assert "v_Lx/" not in text
    assert "0.2*mass*c_rw[1]*c_rw[1]*(c_rw[2]*c_rw[2]+c_rw[3]*c_rw[3]+c_rw[4]*c_rw[4])" in text
    assert "property/atom radius omegax omegay omegaz" in text
    # the dumps: the columns granflow import lammps reads in 3D, in its recipe's order
    atoms = re.search(r'"dump da grains custom 1 \$\{prefix\}\.atoms (.*?)"', text).group(1)
    assert atoms.split() == ["id", "type", "x", "y", "z", "vx", "vy", "vz", "omegax", "omegay",
                             "omegaz", "radius", "mass"]  # fmt: skip
    local = re.search(r'"compute pl all pair/local (.*?) cutoff radius"', text).group(1)
    assert local.split() == ["dx", "dy", "dz", "fx", "fy", "fz", "p1", "p2", "p3"]
    pairs = re.search(r'"dump dp all local 1 \$\{prefix\}\.pairs (.*?)"', text).group(1)
    assert pairs.split() == ["c_pp[1]", "c_pp[2]", *(f"c_pl[{k}]" for k in range(1, 10))]


# ----------------------------------------------------------------------------- a 3D run


@pytest.fixture(scope="module")
def run3d(tmp_path_factory):
    if not _have_lammps():
        pytest.skip("LAMMPS not installed (pip install -e '.[lammps]')")
    run = tmp_path_factory.mktemp("lammps3d") / "run"
    assert main(["simulate", "--engine", "lammps", "--ranks", "1", "--out", str(run),
                 *_sets()]) == 0  # fmt: skip
    return run


@needs_lammps
def test_tiny_3d_run_is_a_3d_run_directory(run3d):
    meta = json.loads((run3d / schema.RUN_JSON).read_text())
    assert meta["complete"] and meta["engine"]["name"] == "lammps" and meta["engine"]["ranks"] == 1
    assert meta[schema.DIMENSION_KEY] == 3 and meta["L_x"] == 10.0 and meta["L_z"] == 10.0
    assert meta["parameters"]["dimension"] == 3 and meta["parameters"]["L_z"] == 10.0
    assert meta["n_flow"] == 200 and meta["n_bottom_wall"] == meta["n_top_wall"] == 121
    assert list(meta["preparation"])[1:] == ["compress", "prep", "steady", "production"]
    assert meta["preparation"]["compress"]["g_p"] == pytest.approx(1.0 * 100.0 / 10)  # P0 A / v
    assert "(L_x L_z)" in meta["preparation"]["steady"]["wall_law"]
    run = read_run(run3d, dimensions=(2, 3))
    assert run.dimension == 3 and run.L_z == 10.0 and run.n_snapshots == 4
    P = pd.read_parquet(run3d / schema.PARTICLES)
    assert list(P.columns) == list(schema.PARTICLE_COLUMNS_3D)
    F = P[P.kind == 0]
    # LAMMPS' masses: density 6/pi, m = d^3 (to the dump's 15 digits)
    assert np.allclose(F.mass, (2 * F.radius) ** 3, rtol=1e-13, atol=0)
    assert F.vz.std() > 0 and F.omega_x.std() > 0  # the spheres move in 3D
    # the top wall slides at V_top along x only
    top = P[P.kind == schema.KIND_TOP_WALL]
    assert np.allclose(top.vx, 2.0) and np.all(top.vz == 0.0)
    ts = pd.read_parquet(run3d / schema.TIMESERIES)
    assert len(ts) == round(TINY3D["t_production"] / 0.01) and np.all(np.diff(ts.t) > 0)
    assert ts.ke_rot.gt(0).all() and ts.P_w.mean() > 0
    assert _wall_law_holds(run3d)
    # the same command again does nothing
    assert main(["simulate", "--engine", "lammps", "--out", str(run3d), *_sets()]) == 0


@needs_lammps
def test_tiny_3d_run_averages_to_its_spheres(run3d, tmp_path):
    """``granflow average`` of the run: with the heaviside kernel every sphere's window lies on
    the grid (checked), so the averaged density, solid fraction and momentum summed over the
    grid times dy L_x L_z are the spheres' mass, volume and momentum (mean over snapshots) to
    round-off: a wrong L_z, sphere volume or dimension breaks them."""
    W, dy = 0.5, 0.1
    prof = tmp_path / "profiles.parquet"
    assert main(["average", str(run3d), "--window", str(W), "--method", "artoni", "--kernel",
                 "heaviside", "--dy", str(dy), "--out", str(prof)]) == 0  # fmt: skip
    df = pd.read_parquet(prof)
    assert (df.dimension == 3).all() and np.isfinite(df.nu).all()
    P = pd.read_parquet(run3d / schema.PARTICLES)
    F = P[P.kind == 0]
    lo = math.floor(P.y.min() / dy) * dy
    hi = math.ceil(P.y.max() / dy) * dy
    assert F.y.min() - W / 2 >= lo and F.y.max() + W / 2 <= hi  # the sum rule's premise
    cell = dy * 10.0 * 10.0
    per = F.groupby("snapshot")
    mass = per.mass.sum().mean()
    assert df.rho.sum() * cell == pytest.approx(mass, rel=1e-10)
    vol = (4.0 / 3.0 * np.pi * F.radius**3).groupby(F.snapshot).sum().mean()
    assert df.nu.sum() * cell == pytest.approx(vol, rel=1e-10)
    for a in "xyz":
        p = (F.mass * F[f"v{a}"]).groupby(F.snapshot).sum().mean()
        assert (df.rho * df[f"v{a}"]).sum() * cell == pytest.approx(p, rel=1e-9, abs=1e-9 * mass)


def _wall_law_holds(run):
    """The 3D wall law over the production: <P_w> - P0 = g_p dH / (L_x L_z T) (explicit Euler,
    up to one step at each end)."""
    ts = pd.read_parquet(run / schema.TIMESERIES)
    T = ts.t.iloc[-1] - ts.t.iloc[0]
    dH = ts.H.iloc[-1] - ts.H.iloc[0]
    return ts.P_w.iloc[1:].mean() - 1.0 == pytest.approx(TINY3D["g_p"] * dH / (100.0 * T),
                                                         abs=5e-3)  # fmt: skip


@needs_lammps
def test_tiny_3d_run_with_2_ranks(tmp_path):
    run = tmp_path / "run"
    assert main(["simulate", "--engine", "lammps", "--ranks", "2", "--out", str(run),
                 *_sets()]) == 0  # fmt: skip
    meta = json.loads((run / schema.RUN_JSON).read_text())
    assert meta["engine"]["ranks"] == 2 and meta[schema.DIMENSION_KEY] == 3
    assert read_run(run, dimensions=(2, 3)).n_snapshots == 4
    assert _wall_law_holds(run)


@needs_lammps
def test_killed_3d_run_continues_from_its_restart(tmp_path):
    """SIGTERM after three stretches, the same command again: the 3D restart (spheres, their
    masses and contact history) carries the run on to a complete 3D run directory."""
    repo = Path(__file__).resolve().parents[1]
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "granflow.cli", "simulate", "--engine", "lammps", "--out",
           str(run), *_sets()]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(repo))
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    state = run / "checkpoint" / E.STATE
    deadline = time.monotonic() + 120
    done = 0
    while time.monotonic() < deadline and proc.poll() is None:
        if state.is_file():
            done = len(json.loads(state.read_text())["segments"])
            if done >= 3:
                break
        time.sleep(0.05)
    assert proc.poll() is None and done >= 3, "the run ended before it could be killed"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    kept = json.loads(state.read_text())["segments"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((run / schema.RUN_JSON).read_text())
    assert meta[schema.DIMENSION_KEY] == 3 and meta["engine"]["segments"] > len(kept)
    log = (run / E.KEPT_DIR / f"seg{len(kept):05d}.log").read_text()
    assert f"read_restart {kept[-1]}.restart" in log
    P = pd.read_parquet(run / schema.PARTICLES)
    assert np.allclose(P.mass, (2 * P.radius) ** 3, rtol=1e-13, atol=0)  # kept by the restart
    assert _wall_law_holds(run)
