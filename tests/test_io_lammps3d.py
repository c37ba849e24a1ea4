"""``granflow import lammps`` on 3D runs (spheres): the 3D contract it writes from hand-written
dumps (LAMMPS ``pair/local`` recipe, LIGGGHTS ``pair/gran/local`` layouts), every malformed 3D
input a named one-line error (exit 2, nothing written), and the real 3D LAMMPS fixture of
tests/data/lammps3d against a plain-Python reading of its text."""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granflow import schema
from granflow.cli import main
from granflow.io.lammps import LammpsImportError
from granflow.rundir import read_run
from tests.bad_input import assert_one_line_error
from tests.lammps_text import read_dump, write_dump
from tests.test_import_lammps import run_import

LX, LZ = 8.0, 4.0
BOX = [(0.0, LX), (-1.0, 5.0), (-2.0, 2.0)]
ACOLS = "id type x y z vx vy vz omegax omegay omegaz radius mass".split()
PCOLS = [f"c_pp[{k}]" for k in (1, 2)] + [f"c_pl[{k}]" for k in range(1, 10)]
BOTH = (2, 3)


def atoms_rows(shift=0.0):
    """6 spheres: bottom wall 1, flowing 2-5, top wall 6; 3 touches 2 across x = 0 and
    5 touches 4 across z = +-2."""
    return [
        [1, 2, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0],
        [2, 1, 0.6 + shift, 0.95, 0.1, 0.1, -0.2, 0.05, 0.3, -0.1, 0.2, 0.5, 1.0],
        [3, 1, 7.7, 1.0, 0.2, -0.4, 0.05, 0.0, -1.5, 0.0, 0.4, 0.5, 1.0],
        [4, 1, 4.0, 2.0, 1.8, 0.2, 0.0, -0.3, 0.0, 0.7, 0.0, 0.6, 1.728],
        [5, 1, 4.1, 2.1, -1.9, 0.3, 0.1, 0.2, 0.1, 0.1, 0.1, 0.5, 1.0],
        [6, 3, 4.0, 3.05, 1.7, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0],
    ]


def _minimum_image(d):
    return [d[0] - LX * round(d[0] / LX), d[1], d[2] - LZ * round(d[2] / LZ)]


def pair_rows(atoms):
    """3D recipe rows (LAMMPS conventions: d = x_i - x_j, normal force on i along d, p1 p2 p3
    the tangential force on i, across d)."""
    pos = {r[0]: r[2:5] for r in atoms}
    rows = []
    tang = (0.5, -0.3, 0.2)
    for i, j, fn in ((2, 1, 3.0), (3, 2, 2.0), (4, 6, 1.5), (5, 4, 1.0), (4, 2, 0.0)):
        d = _minimum_image([a - b for a, b in zip(pos[i], pos[j], strict=True)])
        r = math.sqrt(sum(c * c for c in d))
        n = [c / r for c in d]
        t = [a - sum(x * y for x, y in zip(tang, n, strict=True)) * b
             for a, b in zip(tang, n, strict=True)]  # fmt: skip
        t = [fn * c for c in t]
        rows.append([i, j, *d, *(fn * c for c in n), *t])
    return rows


def make(tmp_path, nsnap=3, acols=ACOLS, arows=None, prows=None, pcols=PCOLS, box=BOX,
         flags=("pp", "ff", "pp")):  # fmt: skip
    """Dumps of ``nsnap`` snapshots: atoms ``arows(s)`` (default atoms_rows), pairs
    ``prows(pair_rows(atoms_rows(...)))`` (default the recipe's rows of atoms_rows)."""
    snaps_a, snaps_p = [], []
    for s in range(nsnap):
        a = atoms_rows(0.01 * s) if arows is None else arows(s)
        snaps_a.append((100 * s, acols, a, box))
        rows = pair_rows(atoms_rows(0.01 * s))
        snaps_p.append((100 * s, pcols, rows if prows is None else prows(rows), box))
    fa, fp = tmp_path / "atoms.dump", tmp_path / "pairs.dump"
    write_dump(fa, snaps_a, flags=flags)
    write_dump(fp, snaps_p, local=True)
    return fa, fp


def test_3d_contract_and_values(tmp_path):
    fa, fp = make(tmp_path)
    out = tmp_path / "run"
    meta = run_import(fa, fp, out)
    run = read_run(out, dimensions=BOTH)  # the reader's validation accepts it
    assert run.dimension == 3 and run.L_x == LX and run.L_z == LZ and run.n_snapshots == 3
    js = json.loads((out / "run.json").read_text())
    assert js == meta and js["dimension"] == 3 and js["L_z"] == LZ
    assert js["box"]["zlo"] == -2.0 and js["mapping"]["pairs"]["fnz"] == "c_pl[6]"
    P = pd.read_parquet(out / schema.PARTICLES)
    C = pd.read_parquet(out / schema.CONTACTS)
    assert {c: str(t) for c, t in P.dtypes.items()} == schema.PARTICLE_COLUMNS_3D
    assert {c: str(t) for c, t in C.dtypes.items()} == schema.CONTACT_COLUMNS_3D
    p0 = P[P.snapshot == 0].set_index("id")
    assert p0.loc[5, "z"] == pytest.approx(-1.9 + 2.0)  # z - zlo, wrapped into [0, L_z)
    assert p0.loc[4, "omega_x"] == 0.0 and p0.loc[4, "omega_y"] == 0.7
    assert p0.loc[2, "vz"] == 0.05 and p0.loc[2, "omega_z"] == 0.2
    c0 = C[C.snapshot == 0].set_index(["p", "q"])
    assert len(c0) == 4  # the zero-force row (4, 2) is dropped
    # contact 5-4 across the z period: l = x_4 - x_5 = (-0.1, -0.1, 1.8 - (-1.9) - 4)
    r = c0.loc[(5, 4)]
    assert (r.lx, r.ly, r.lz) == pytest.approx((-0.1, -0.1, -0.3), abs=1e-12)
    lv = np.array([r.lx, r.ly, r.lz])
    f = np.array([r.fx, r.fy, r.fz])
    n = lv / np.linalg.norm(lv)
    assert f @ lv < 0  # repulsive: the force on p points from q to p
    assert r.fn == pytest.approx(1.0, rel=1e-12) and r.fn == pytest.approx(-f @ n)
    ft = np.array([r.ftx, r.fty, r.ftz])
    np.testing.assert_allclose(ft, f + r.fn * n, atol=1e-12)
    assert abs(ft @ n) < 1e-12 and r.ft == pytest.approx(np.linalg.norm(ft), rel=1e-12)
    assert r.overlap == pytest.approx(0.5 + 0.6 - np.linalg.norm(lv), rel=1e-12)
    # the dump's tangential force on i = 5 (p1 p2 p3) is the contract's, on p = 5
    tang = pair_rows(atoms_rows())[3][8:]
    np.testing.assert_allclose(ft, tang, atol=1e-12)


def test_density_and_scaled_or_unwrapped_z(tmp_path):
    ref_dir = tmp_path / "ref"
    ref_dir.mkdir()
    run_import(*make(ref_dir), ref_dir / "run")
    ref = pd.read_parquet(ref_dir / "run" / schema.PARTICLES)

    def density(s):
        return [r[:-1] + [r[-1] / (4 / 3 * math.pi * r[-2] ** 3)] for r in atoms_rows(0.01 * s)]

    def scaled(s):
        return [r[:4] + [(r[4] - BOX[2][0]) / LZ] + r[5:] for r in atoms_rows(0.01 * s)]

    def unwrapped(s):
        return [r[:4] + [r[4] - 3 * LZ] + r[5:] for r in atoms_rows(0.01 * s)]

    for name, rows, cols in (("density", density, ACOLS[:-1] + ["density"]),
                             ("zs", scaled, ACOLS[:4] + ["zs"] + ACOLS[5:]),
                             ("zu", unwrapped, ACOLS[:4] + ["zu"] + ACOLS[5:])):  # fmt: skip
        d = tmp_path / name
        d.mkdir()
        run_import(*make(d, acols=cols, arows=rows), d / "run")
        P = pd.read_parquet(d / "run" / schema.PARTICLES)
        for col in ("z", "mass"):
            np.testing.assert_allclose(P[col], ref[col], rtol=1e-12, atol=1e-12)


def _liggghts_rows(keywords):
    """The contacts of pair_rows as LIGGGHTS pair/gran/local columns (the fixed order)."""
    atoms = atoms_rows()
    pos = {r[0]: r[2:5] for r in atoms}
    vel = {r[0]: r[5:8] for r in atoms}

    def rows(recipe):
        out = []
        for row in recipe:
            i, j = int(row[0]), int(row[1])
            fnv, ftv = row[5:8], row[8:11]
            total = [a + b for a, b in zip(fnv, ftv, strict=True)]
            by = {"pos": pos[i] + pos[j], "vel": vel[i] + vel[j], "id": [i, j, 0],
                  "force": total, "force_normal": fnv, "force_tangential": ftv,
                  "torque": [0.1, 0.2, 0.3], "history": [0.0, 0.0, 0.0], "contactArea": [0.1],
                  "delta": [0.01]}  # fmt: skip
            order = ("pos", "vel", "id", "force", "force_normal", "force_tangential", "torque",
                     "history", "contactArea", "delta")  # fmt: skip
            out.append([v for k in order if k in keywords for v in by[k]])
        return out

    return rows


@pytest.mark.parametrize(
    "keywords, spec, tangential",
    [
        (("force_tangential", "id", "force_normal", "force"),
         "cpgl force_tangential id force_normal force", True),  # any order: columns fixed
        (("pos", "vel", "id", "force", "torque", "history", "contactArea"), "cpgl", False),
    ],
)  # fmt: skip
def test_liggghts_pair_gran_local_layouts(tmp_path, keywords, spec, tangential):
    ref_dir = tmp_path / "ref"
    ref_dir.mkdir()
    run_import(*make(ref_dir), ref_dir / "run")
    ref = pd.read_parquet(ref_dir / "run" / schema.CONTACTS)
    rows = _liggghts_rows(keywords)
    ncol = len(rows(pair_rows(atoms_rows()))[0])
    fa, fp = make(tmp_path, prows=rows, pcols=[f"c_cpgl[{k}]" for k in range(1, ncol + 1)])
    meta = run_import(fa, fp, tmp_path / "run", liggghts_pairs=spec)
    assert meta["mapping"]["liggghts_pairs"]["compute"] == "cpgl"
    assert ("ftx" in meta["mapping"]["pairs"]) == tangential
    C = pd.read_parquet(tmp_path / "run" / schema.CONTACTS)
    cols = ["p", "q", "fx", "fy", "fz", "lx", "ly", "lz", "fn", "ft", "ftx", "fty", "ftz"]
    pd.testing.assert_frame_equal(C[cols], ref[cols], rtol=1e-12, atol=1e-12)


def _cli(tmp_path, fa, fp, capsys, *extra, kinds=("--kind", "2=bottom", "--kind", "3=top")):
    out = tmp_path / "bad_run"
    rc = main(["import", "lammps", str(fa), "--pairs", str(fp), "--out", str(out), "--dt",
               "0.001", *kinds, *extra])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2, err
    assert_one_line_error(err)
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".bad_run")]
    return err


def _drop(col):
    i = ACOLS.index(col)
    return {"acols": ACOLS[:i] + ACOLS[i + 1 :],
            "arows": lambda s: [r[:i] + r[i + 1 :] for r in atoms_rows(0.01 * s)]}  # fmt: skip


def _rows_with(fn):
    return {"prows": lambda rows: [fn(r) for r in rows]}


BAD = [
    ("missing vz", _drop("vz"), (), ("atoms.dump", "column vz missing", "a 3D run", "'z'")),
    ("missing omegay", _drop("omegay"), (), ("column omegay missing", "3D run")),
    ("missing mass", _drop("mass"), (), ("column mass missing", "mass, density")),
    (
        "2D recipe on 3D atoms",
        {"pcols": PCOLS[:8], **_rows_with(lambda r: r[:8])},
        (),
        ("pairs.dump", "has 8 columns", "3D recipe's 11", "z varies"),
    ),
    (
        "dz but no fz",
        {},
        (
            "--pair-columns",
            "p=c_pp[1],q=c_pp[2],dx=c_pl[1],dy=c_pl[2],dz=c_pl[3],fnx=c_pl[4],fny=c_pl[5]",
        ),
        ("--pair-columns", "fnz missing for a 3D run"),
    ),  # fmt: skip
    (
        "ftx fty without ftz",
        {},
        (
            "--pair-columns",
            "p=c_pp[1],q=c_pp[2],fnx=c_pl[4],fny=c_pl[5],fnz=c_pl[6],ftx=c_pl[7],fty=c_pl[8]",
        ),
        ("give ftx, fty, ftz together",),
    ),  # fmt: skip
    (
        "non-periodic z",
        {"flags": ("pp", "ff", "ff")},
        (),
        ("box boundary in z is 'ff', expected periodic 'pp'", "a 3D run"),
    ),
    ("--dimension 2 on spheres", {}, ("--dimension", "2"), ("'z'", "a 3D run", "2D run")),
    (
        "normal and tangential z swapped",
        _rows_with(lambda r: r[:7] + [r[10], r[8], r[9], r[7]]),
        (),
        ("the normal force", "along the branch", "c_pl[6]"),
    ),
    (
        "force on q",
        _rows_with(lambda r: r[:5] + [-v for v in r[5:]]),
        (),
        ("fnz (c_pl[6])", "ftz (c_pl[9])", "pushes p away from q in only 0 of", "are p and q"),
    ),
    (
        "dz of another contact",
        _rows_with(lambda r: r[:4] + [r[4] + 0.5] + r[5:]),
        (),
        ("columns dx (c_pl[1]), dy (c_pl[2]), dz (c_pl[3])", "wrong column"),
    ),
    ("liggghts without id", {}, ("--liggghts-pairs", "cpgl force"), ("keyword 'id' missing",)),
    (
        "liggghts bad keyword",
        {},
        ("--liggghts-pairs", "cpgl id forces"),
        ("keyword 'forces' unknown",),
    ),
    (
        "both layouts",
        {},
        ("--liggghts-pairs", "cpgl", "--pair-columns", "p=a,q=b,fnx=c,fny=d"),
        ("at most one of --pair-columns and --liggghts-pairs",),
    ),
]


@pytest.mark.parametrize("what, dumps, extra, fragments", BAD, ids=[b[0] for b in BAD])
def test_malformed_3d_input_is_a_named_error(tmp_path, capsys, what, dumps, extra, fragments):
    fa, fp = make(tmp_path, **dumps)
    err = _cli(tmp_path, fa, fp, capsys, *extra)
    for f in fragments:
        assert f in err, (f, err)


def test_z_extent_changing_between_snapshots(tmp_path, capsys):
    fa, fp = make(tmp_path)
    text = fa.read_text().split("ITEM: TIMESTEP")
    text[2] = text[2].replace("-2.0000000000000000e+00 2.0000000000000000e+00",
                              "-2.0000000000000000e+00 2.5000000000000000e+00")  # fmt: skip
    fa.write_text("ITEM: TIMESTEP".join(text))
    err = _cli(tmp_path, fa, fp, capsys)
    assert "box z is pp with extent 4.5" in err and "L_z = 4.0" in err


def test_dimension_option(tmp_path, capsys):
    fa, fp = make(tmp_path)
    run_import(fa, fp, tmp_path / "run", dimension=3)
    assert read_run(tmp_path / "run", dimensions=BOTH).dimension == 3
    # a first snapshot flat in z is a 3D run when --dimension 3 says so
    first_flat = tmp_path / "first_flat"
    first_flat.mkdir()
    flat_rows = [r[:4] + [0.0] + r[5:] for r in atoms_rows()]
    fa1, fp1 = first_flat / "a.dump", first_flat / "p.dump"
    write_dump(fa1, [(0, ACOLS, flat_rows, BOX), (100, ACOLS, atoms_rows(), BOX)])
    write_dump(fp1, [(0, PCOLS, [], BOX), (100, PCOLS, pair_rows(atoms_rows()), BOX)], local=True)
    with pytest.raises(LammpsImportError, match="timestep 100.*a 3D run.*--dimension"):
        run_import(fa1, fp1, first_flat / "run2")
    meta = run_import(fa1, fp1, first_flat / "run", dimension=3)
    assert meta["dimension"] == 3 and meta["n_snapshots"] == 2
    # flat in every snapshot: a 2D run
    flat = tmp_path / "flat"
    flat.mkdir()
    fa2, fp2 = make(flat, arows=lambda s: flat_rows, prows=lambda rows: [])
    err = _cli(flat, fa2, fp2, capsys, "--dimension", "3")
    assert "--dimension 3 but column z holds one value for all atoms in every snapshot" in err
    with pytest.raises(LammpsImportError, match="--dimension 4"):
        run_import(fa, fp, tmp_path / "run4", dimension=4)


def test_3d_names_in_a_2d_mapping(tmp_path, capsys):
    from tests.test_import_lammps import make as make2d

    fa, fp = make2d(tmp_path)
    err = _cli(tmp_path, fa, fp, capsys, "--pair-columns",
               "p=c_pp[1],q=c_pp[2],fnx=c_pl[3],fny=c_pl[4],fnz=c_pl[5]")  # fmt: skip
    assert "fnz given for a 2D run" in err


# ----------------------------------------------------------------------------- real LAMMPS

DATA = Path(__file__).parent / "data" / "lammps3d"
ATOMS, PAIRS, LOG = DATA / "atoms.dump.gz", DATA / "pairs.dump.gz", DATA / "log.lammps"


def test_fixture_is_small_and_regenerable():
    assert sum(f.stat().st_size for f in DATA.iterdir()) < 300_000
    assert "-in shear3d_small.in -log log.lammps" in (DATA / "README.md").read_text()
    assert LOG.read_text().startswith("LAMMPS (")  # made by LAMMPS itself
    assert "dimension       3" in (DATA / "shear3d_small.in").read_text()


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    out = tmp_path_factory.mktemp("fx3d") / "run"
    run_import(ATOMS, PAIRS, out, dt=None, log=LOG)  # types 2, 3: the walls
    return out


def test_fixture_particles_match_the_text(imported):
    run = read_run(imported, dimensions=BOTH)
    assert run.dimension == 3 and run.L_x == 6.0 and run.L_z == 6.0
    P = pd.read_parquet(imported / schema.PARTICLES)
    snaps = read_dump(ATOMS)
    assert len(snaps) == 4 and sorted(P.snapshot.unique()) == [0, 1, 2, 3]
    for s, (ts, box, a) in enumerate(snaps):
        p = P[P.snapshot == s].sort_values("id")
        order = np.argsort(a["id"])
        assert len(p) == len(a["id"]) == 272
        assert p.t.iloc[0] == pytest.approx(ts * 1e-4, rel=1e-12)
        for mine, theirs in (("y", "y"), ("vx", "vx"), ("vz", "vz"), ("omega_x", "omegax"),
                             ("omega_y", "omegay"), ("omega_z", "omegaz"), ("mass", "mass"),
                             ("radius", "radius")):  # fmt: skip
            np.testing.assert_array_equal(p[mine].to_numpy(), np.array(a[theirs])[order])
        for axis, k in (("x", 0), ("z", 2)):
            lo, hi = box[k]
            want = np.mod(np.array(a[axis])[order] - lo, hi - lo)
            np.testing.assert_array_equal(p[axis].to_numpy(), want)
        assert (p.kind == 0).sum() == 200 and (p.kind == 1).sum() == (p.kind == 2).sum() == 36


def test_fixture_contacts_match_the_text_and_the_sign_conventions(imported):
    C = pd.read_parquet(imported / schema.CONTACTS)
    atoms = read_dump(ATOMS)
    pairs = read_dump(PAIRS)
    for s, ((_, _, a), (_, _, pr)) in enumerate(zip(atoms, pairs, strict=True)):
        pos = {int(i): (x, y, z) for i, x, y, z in zip(a["id"], a["x"], a["y"], a["z"],
                                                       strict=True)}  # fmt: skip
        c = C[C.snapshot == s].set_index(["p", "q"])
        assert len(c) == len(pr["c_pp[1]"])  # every dumped pair carries a force
        repulsive = 0
        for k in range(len(pr["c_pp[1]"])):
            i, j = int(pr["c_pp[1]"][k]), int(pr["c_pp[2]"][k])
            row = c.loc[(i, j)]  # p = patom1, q = patom2
            # force on p: the normal (fx fy fz) plus the tangential (p1 p2 p3) force on i
            f = [pr[f"c_pl[{m}]"][k] + pr[f"c_pl[{m + 3}]"][k] for m in (4, 5, 6)]
            assert [row.fx, row.fy, row.fz] == pytest.approx(f, rel=1e-12, abs=1e-12)
            # branch x_q - x_p from the positions, minimum image in x and z
            lv = [pos[j][m] - pos[i][m] for m in range(3)]
            for m, L in ((0, 6.0), (2, 6.0)):
                lv[m] -= L * round(lv[m] / L)
            assert [row.lx, row.ly, row.lz] == pytest.approx(lv, abs=1e-9)
            # pair/local dx dy dz = x_i - x_j = -l (this LAMMPS)
            d = [pr[f"c_pl[{m}]"][k] for m in (1, 2, 3)]
            assert d == pytest.approx([-v for v in lv], abs=1e-4)  # 6-digit dumps
            repulsive += sum(a_ * b_ for a_, b_ in zip(f, lv, strict=True)) < 0
        assert repulsive >= 0.95 * len(c)  # compressed contacts repel: f . l < 0
    n = np.stack([C.lx, C.ly, C.lz]) / np.sqrt(C.lx**2 + C.ly**2 + C.lz**2).to_numpy()
    fvec = np.stack([C.fx, C.fy, C.fz])
    np.testing.assert_allclose(C.fn, -(fvec * n).sum(0), rtol=1e-12)
    ft = np.stack([C.ftx, C.fty, C.ftz])
    assert np.abs((ft * n).sum(0)).max() < 1e-9 * np.abs(C.fn).max()
    np.testing.assert_allclose(C.ft, np.sqrt((ft**2).sum(0)), rtol=1e-12)
