"""``granflow import lammps`` on hand-written dumps: the contract it writes, every option, every
bad input (named error, exit code 2, nothing written), and streaming memory."""

import gzip
import json
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granflow import schema
from granflow.cli import main
from granflow.io import lammps as L
from granflow.io.lammps import LammpsImportError, import_lammps
from granflow.rundir import read_run
from tests.lammps_text import write_dump

LX = 10.0
BOX = [(0.0, LX), (-1.0, 5.0), (-0.5, 0.5)]
ACOLS = "id type x y z vx vy omegaz radius mass".split()
PCOLS = "c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4] c_pl[5] c_pl[6]".split()


def atoms_rows(shift=0.0):
    """5 disks: bottom wall 1, flowing 2-4, top wall 5; 3 touches 2 across x = 0."""
    return [
        [1, 2, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0],
        [2, 1, 0.6 + shift, 0.95, 0.0, 0.1, -0.2, 0.3, 0.5, 1.0],
        [3, 1, 9.7, 1.0, 0.0, -0.4, 0.05, -1.5, 0.5, 1.0],
        [4, 1, 5.0, 2.0, 0.0, 0.2, 0.0, 0.0, 0.6, 1.44],
        [5, 3, 5.0, 3.05, 0.0, 1.0, 0.0, 0.0, 0.5, 1.0],
    ]


def pair_rows(atoms):
    """Recipe rows (LAMMPS conventions: dx = x_i - x_j, fn on i along it, ft on i)."""
    pos = {r[0]: (r[2], r[3]) for r in atoms}
    rows = []
    for i, j, fn, ft in ((2, 1, 3.0, 0.5), (3, 2, 2.0, -0.25), (4, 5, 1.5, 0.1), (4, 2, 0, 0)):
        dx = pos[i][0] - pos[j][0]
        dx -= LX * round(dx / LX)
        dy = pos[i][1] - pos[j][1]
        d = (dx * dx + dy * dy) ** 0.5
        nx, ny = dx / d, dy / d
        rows.append([i, j, dx, dy, fn * nx, fn * ny, -ft * ny, ft * nx])
    return rows


def make(tmp_path, nsnap=3, atoms_name="atoms.dump", pairs_name="pairs.dump", **kw):
    snaps_a, snaps_p = [], []
    for s in range(nsnap):
        a = atoms_rows(shift=0.01 * s)
        snaps_a.append((100 * s, kw.get("acols", ACOLS), a, BOX))
        snaps_p.append((100 * s, PCOLS, pair_rows(a), BOX))
    fa, fp = tmp_path / atoms_name, tmp_path / pairs_name
    write_dump(fa, snaps_a, flags=kw.get("flags", ("pp", "ff", "pp")))
    write_dump(fp, snaps_p, local=True)
    return fa, fp


def run_import(fa, fp, out, **kw):
    kw.setdefault("kinds", {2: "bottom", 3: "top"})
    kw.setdefault("dt", 0.001)
    return import_lammps(fa, fp, out, **kw)


def test_contract_and_values(tmp_path):
    fa, fp = make(tmp_path)
    out = tmp_path / "run"
    meta = run_import(fa, fp, out)
    run = read_run(out)  # the averaging's validator accepts it
    assert run.n_snapshots == 3 and run.L_x == LX
    P = pd.read_parquet(out / schema.PARTICLES)
    C = pd.read_parquet(out / schema.CONTACTS)
    assert {c: str(t) for c, t in P.dtypes.items()} == schema.PARTICLE_COLUMNS
    assert {c: str(t) for c, t in C.dtypes.items()} == schema.CONTACT_COLUMNS
    np.testing.assert_allclose(P[P.snapshot == 2].t, 0.2)
    assert P[P.id == 1].kind.unique().tolist() == [1] and P[P.id == 5].kind.tolist()[0] == 2
    assert (P[P.id.isin([2, 3, 4])].kind == 0).all()
    c0 = C[C.snapshot == 0].set_index(["p", "q"])
    assert len(c0) == 3  # the zero-force row (4, 2) is dropped
    assert meta["dropped"]["zero_force_pairs"] == 3
    # contact 3-2 across the periodic boundary: branch x_2 - x_3 = 0.6 - 9.7 + 10
    r = c0.loc[(3, 2)]
    assert r.lx == pytest.approx(0.9, abs=1e-12) and r.ly == pytest.approx(-0.05, abs=1e-12)
    # force ON 3 BY 2 is repulsive: points from 2 to 3, i.e. against the branch
    assert r.fx * r.lx + r.fy * r.ly < 0
    # the dump's tangential force -0.25 (-n_y, n_x) with n = (x_3 - x_2)/|..| is +0.25 along
    # the contract's t = (-n_y, n_x) with n from p = 3 to q = 2
    assert r.fn == pytest.approx(2.0, rel=1e-12) and r.ft == pytest.approx(0.25, abs=1e-12)
    assert r.overlap == pytest.approx(1.0 - np.hypot(0.9, 0.05), rel=1e-12)
    js = json.loads((out / "run.json").read_text())
    assert js["L_x"] == LX and js["timesteps"] == [0, 100, 200] and js["dt"] == 0.001
    assert js["files"]["atoms"][0]["size"] == fa.stat().st_size
    assert js["mapping"]["pairs"]["fnx"] == "c_pl[3]"


def test_positions_unwrapped_and_scaled(tmp_path):
    a = atoms_rows()
    un = [r[:2] + [r[2] + 2 * LX] + r[3:] for r in a]  # xu two periods away
    sc = [r[:2] + [r[2] / LX, (r[3] - BOX[1][0]) / (BOX[1][1] - BOX[1][0])] + r[4:] for r in a]
    ref = None
    for name, rows, cols in (("plain", a, ACOLS),
                             ("xu", un, ["id", "type", "xu", "yu"] + ACOLS[4:]),
                             ("xs", sc, ["id", "type", "xs", "ys"] + ACOLS[4:])):  # fmt: skip
        d = tmp_path / name
        d.mkdir()
        write_dump(d / "a.dump", [(0, cols, rows, BOX)])
        write_dump(d / "p.dump", [(0, PCOLS, pair_rows(a), BOX)], local=True)
        run_import(d / "a.dump", d / "p.dump", d / "run")
        P = pd.read_parquet(d / "run" / schema.PARTICLES)
        if ref is None:
            ref = P
        else:
            np.testing.assert_allclose(P.x, ref.x, atol=1e-12)
            np.testing.assert_allclose(P.y, ref.y, atol=1e-12)


def test_gzip_and_one_file_per_snapshot_by_glob(tmp_path):
    for s in (2, 0, 1):  # written out of order: sorted by their timestep
        a = atoms_rows(0.01 * s)
        write_dump(tmp_path / f"a.{s}.dump.gz", [(100 * s, ACOLS, a, BOX)])
        write_dump(tmp_path / f"p.{s}.dump", [(100 * s, PCOLS, pair_rows(a), BOX)], local=True)
    out = tmp_path / "run"
    rc = main(["import", "lammps", str(tmp_path / "a.*.dump.gz"), "--pairs",
               str(tmp_path / "p.*.dump"), "--out", str(out), "--kind", "2=bottom",
               "--kind", "3=top", "--dt", "0.5"])  # fmt: skip
    assert rc == 0
    P = pd.read_parquet(out / schema.PARTICLES)
    assert sorted(P.t.unique()) == [0.0, 50.0, 100.0]
    x2 = P[P.id == 2].sort_values("snapshot").x.to_numpy()
    np.testing.assert_allclose(x2, [0.6, 0.61, 0.62])


def test_pair_columns_mapping(tmp_path):
    """Another layout: extra columns, other order, total force only (LIGGGHTS-like)."""
    a = atoms_rows()
    rows = []
    for p, q, dx, dy, fnx, fny, ftx, fty in pair_rows(a):
        rows.append([7.0, fnx + ftx, q, fny + fty, p, 0.0, dy, dx])
    cols = ["idx", "fxt", "j", "fyt", "i", "junk", "ddy", "ddx"]
    write_dump(tmp_path / "a.dump", [(0, ACOLS, a, BOX)])
    write_dump(tmp_path / "p.dump", [(0, cols, rows, BOX)], local=True)
    mapping = "p=i,q=j,fnx=fxt,fny=fyt,dx=ddx,dy=ddy"
    run_import(tmp_path / "a.dump", tmp_path / "p.dump", tmp_path / "run", pair_columns=mapping)
    (tmp_path / "ref").mkdir()
    make(tmp_path / "ref", nsnap=1)
    run_import(tmp_path / "ref" / "atoms.dump", tmp_path / "ref" / "pairs.dump", tmp_path / "r2")
    C1 = pd.read_parquet(tmp_path / "run" / schema.CONTACTS)
    C2 = pd.read_parquet(tmp_path / "r2" / schema.CONTACTS)
    for c in ("p", "q", "fx", "fy", "lx", "ly", "fn", "ft"):
        np.testing.assert_allclose(C1[c], C2[c], rtol=1e-12, atol=1e-12, err_msg=c)


def test_dt_from_log(tmp_path):
    fa, fp = make(tmp_path)
    log = tmp_path / "log.lammps"
    log.write_text("LAMMPS (22 Jul 2025)\ntimestep        ${dt}\ntimestep        0.0025\nrun 10\n")
    meta = run_import(fa, fp, tmp_path / "run", dt=None, log=log)
    assert meta["dt"] == 0.0025
    log.write_text("timestep 0.001\ntimestep 0.002\n")
    with pytest.raises(LammpsImportError, match="several time steps"):
        run_import(fa, fp, tmp_path / "run2", dt=None, log=log)
    log.write_text("run 10\n")
    with pytest.raises(LammpsImportError, match="no 'timestep VALUE'"):
        run_import(fa, fp, tmp_path / "run3", dt=None, log=log)


# ----------------------------------------------------------------------------- bad input


def _cli(tmp_path, fa, fp, capsys, *extra):
    out = tmp_path / "bad_run"
    rc = main(["import", "lammps", str(fa), "--pairs", str(fp), "--out", str(out),
               "--kind", "2=bottom", "--kind", "3=top", "--dt", "0.001", *extra])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".bad_run")]  # no temp dir
    return err


def test_missing_column(tmp_path, capsys):
    fa, fp = make(tmp_path, acols=[c if c != "omegaz" else "omegax" for c in ACOLS])
    err = _cli(tmp_path, fa, fp, capsys)
    assert "atoms.dump" in err and "omegaz missing" in err


def test_3d_run(tmp_path, capsys):
    a = atoms_rows()
    a[3][4] = 0.7
    write_dump(tmp_path / "a.dump", [(0, ACOLS, a, BOX)])
    write_dump(tmp_path / "p.dump", [(0, PCOLS, pair_rows(a), BOX)], local=True)
    err = _cli(tmp_path, tmp_path / "a.dump", tmp_path / "p.dump", capsys)
    assert "3D run" in err and "line 13" in err and "'z'" in err


def test_unknown_atom_id(tmp_path, capsys):
    a = atoms_rows()
    rows = pair_rows(a)
    rows[1][1] = 99
    write_dump(tmp_path / "a.dump", [(0, ACOLS, a, BOX)])
    write_dump(tmp_path / "p.dump", [(0, PCOLS, rows, BOX)], local=True)
    err = _cli(tmp_path, tmp_path / "a.dump", tmp_path / "p.dump", capsys)
    assert "p.dump: line 11 (timestep 0)" in err and "atom id 99" in err


def test_timestep_in_one_file_only(tmp_path, capsys):
    fa, _ = make(tmp_path, nsnap=3)
    a = atoms_rows()
    snaps = [(0, PCOLS, pair_rows(a), BOX), (200, PCOLS, pair_rows(a), BOX)]
    write_dump(tmp_path / "p.dump", snaps, local=True)
    err = _cli(tmp_path, fa, tmp_path / "p.dump", capsys)
    assert "timestep 100 has no snapshot in the pairs dump" in err


def test_non_periodic_x(tmp_path, capsys):
    fa, fp = make(tmp_path, flags=("ff", "ff", "pp"))
    err = _cli(tmp_path, fa, fp, capsys)
    assert "box boundary in x is 'ff', expected periodic 'pp'" in err


def test_wrong_pair_columns_and_kind(tmp_path, capsys):
    fa, fp = make(tmp_path)
    err = _cli(
        tmp_path, fa, fp, capsys, "--pair-columns", "p=c_pp[1],q=c_pp[2],fnx=nope,fny=c_pl[4]"
    )
    assert "'nope'" in err and "missing from 'ITEM: ENTRIES'" in err
    err = _cli(tmp_path, fa, fp, capsys, "--pair-columns", "p=c_pp[1],bogus=x")
    assert "name 'bogus' unknown" in err
    err = _cli(tmp_path, fa, fp, capsys, "--kind", "4=sideways")
    assert "kind 'sideways' unknown" in err


def test_swapped_dx_column_is_caught(tmp_path, capsys):
    fa, fp = make(tmp_path)
    err = _cli(tmp_path, fa, fp, capsys, "--pair-columns",
               "p=c_pp[1],q=c_pp[2],dx=c_pl[2],dy=c_pl[1],fnx=c_pl[3],fny=c_pl[4]")  # fmt: skip
    assert "wrong column or wrong snapshot" in err


def _truncate(path, nlines):
    lines = Path(path).read_text().splitlines(keepends=True)
    Path(path).write_text("".join(lines[:-nlines]))


def test_truncated_last_snapshot_refused_or_dropped(tmp_path, capsys):
    fa, fp = make(tmp_path, nsnap=3)
    _truncate(fa, 2)
    err = _cli(tmp_path, fa, fp, capsys)
    assert "truncated last snapshot" in err and "timestep 200" in err and "atoms.dump" in err
    out = tmp_path / "run"
    with pytest.warns(UserWarning, match="dropped the truncated last snapshot"):
        meta = run_import(fa, fp, out, drop_truncated=True)
    assert meta["timesteps"] == [0, 100]
    assert meta["dropped"]["truncated_snapshot"]["timestep"] == 200
    assert read_run(out).n_snapshots == 2


def test_garbage_row_named(tmp_path, capsys):
    fa, fp = make(tmp_path, nsnap=2)
    text = fa.read_text().replace("4 1 5.0 2.0", "4 1 5.0 abc", 1)
    fa.write_text(text)
    err = _cli(tmp_path, fa, fp, capsys)
    assert "atoms.dump: line 13 (timestep 0)" in err and "expected 10 numbers" in err


def test_existing_run_dir_untouched(tmp_path, capsys):
    fa, fp = make(tmp_path)
    out = tmp_path / "bad_run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    rc = main(["import", "lammps", str(fa), "--pairs", str(fp), "--out", str(out), "--dt", "1"])
    assert rc == 2 and "not an empty directory" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_failure_midway_leaves_nothing(tmp_path):
    fa, fp = make(tmp_path, nsnap=3)
    text = fp.read_text().rsplit("ITEM: TIMESTEP", 1)
    fp.write_text(text[0] + "ITEM: TIMESTEP" + text[1].replace("\n3 2 ", "\n3 77 ", 1))
    with pytest.raises(LammpsImportError, match="atom id 77"):
        run_import(fa, fp, tmp_path / "run")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["atoms.dump", "pairs.dump"]


def test_help_and_usage(capsys):
    with pytest.raises(SystemExit) as e:
        main(["import", "lammps", "--help"])
    assert e.value.code == 0
    assert "--pair-columns" in capsys.readouterr().out
    assert main(["import", "gromacs"]) == 2


# ----------------------------------------------------------------------------- memory


def test_streams_snapshot_by_snapshot(tmp_path, monkeypatch):
    """Peak Python memory of an import is a few snapshots' worth, not the file's size."""
    rng = np.random.default_rng(1)
    n = 400
    snaps_a, snaps_p = [], []
    for s in range(150):
        rows = [[i + 1, 1, float(rng.uniform(0, LX)), float(rng.uniform(0, 4)), 0.0,
                 float(rng.normal()), float(rng.normal()), 0.0, 0.15, 1.0]
                for i in range(n)]  # fmt: skip
        snaps_a.append((s, ACOLS, rows, BOX))
        snaps_p.append((s, PCOLS, [], BOX))
    fa, fp = tmp_path / "a.dump.gz", tmp_path / "p.dump"
    write_dump(fa, snaps_a)
    write_dump(fp, snaps_p, local=True)
    with gzip.open(fa, "rt") as fh:
        text_size = len(fh.read())
    monkeypatch.setattr(L, "ROWS_PER_GROUP", n)  # one snapshot per row group
    (tmp_path / "warm").mkdir()
    run_import(*make(tmp_path / "warm", nsnap=1), tmp_path / "warm" / "run")  # one-time costs
    tracemalloc.start()
    run_import(fa, fp, tmp_path / "run", kinds={}, no_walls=True)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    per_snapshot = text_size / 150
    # measured: 11-12x one snapshot's text (the text, its lines, the parsed table, the sorted
    # columns and the row group being written); the file is 150 snapshots
    assert peak < 15 * per_snapshot < text_size / 8, (peak, per_snapshot, text_size)
    assert read_run(tmp_path / "run").n_snapshots == 150
