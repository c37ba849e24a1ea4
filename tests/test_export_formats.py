"""``granflow export`` read back by independent readers: ``ase.io`` (extended XYZ), a
hand-written ``xml.etree`` reader (VTK XML PolyData, .pvd), a plain ``str.split`` reader
(tests/lammps_text.py) and ``granflow import lammps`` (the round trip). Values compare exactly:
the writer prints 17 significant digits."""

import json
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest

from granflow import schema
from granflow.cli import main
from granflow.io import ExportError, export, import_lammps
from granflow.rundir import RunDirError, read_run
from tests.lammps_text import read_dump

LX = 8.0


@pytest.fixture
def run_dir(tmp_path):
    """A contract run directory written with pandas only: 3 snapshots, 6 disks, 4 contacts."""
    rng = np.random.default_rng(7)
    P, C = [], []
    for s in range(3):
        ids = np.array([3, 10, 11, 12, 13, 20], np.int32)
        kind = np.array([1, 0, 0, 0, 0, 2], np.int8)
        x = np.array([0.5, 0.45, 7.6, 4.0, 4.1, 4.0]) + 0.01 * s
        y = np.array([0.0, 0.9, 1.0, 2.0, 2.95, 3.9]) + rng.normal(0, 1e-3, 6)
        r = np.array([0.5, 0.5, 0.5, 0.55, 0.5, 0.5])
        P.append(pd.DataFrame({
            "snapshot": np.int32(s), "t": 0.25 * s + 1.0, "id": ids, "kind": kind,
            "x": np.mod(x, LX), "y": y, "vx": rng.normal(size=6), "vy": rng.normal(size=6),
            "omega": rng.normal(size=6), "radius": r, "mass": 4 * r * r,
        }))  # fmt: skip
        pos = {int(i): (xx % LX, yy) for i, xx, yy in zip(ids, x, y, strict=True)}
        rows = []
        for p, q in ((10, 3), (11, 10), (12, 13), (13, 20)):
            lx = pos[q][0] - pos[p][0]
            lx -= LX * round(lx / LX)
            ly = pos[q][1] - pos[p][1]
            f = rng.normal(size=2)
            f = -f if f[0] * lx + f[1] * ly > 0 else f  # repulsive: the import checks it
            rows.append({"snapshot": np.int32(s), "p": np.int32(p), "q": np.int32(q),
                         "fx": f[0], "fy": f[1], "lx": lx, "ly": ly, "fn": 0.0, "ft": 0.0,
                         "overlap": 0.0})  # fmt: skip
        C.append(pd.DataFrame(rows))
    d = tmp_path / "src"
    d.mkdir()
    pd.concat(P).astype(schema.PARTICLE_COLUMNS).to_parquet(d / schema.PARTICLES, index=False)
    pd.concat(C).astype(schema.CONTACT_COLUMNS).to_parquet(d / schema.CONTACTS, index=False)
    (d / schema.RUN_JSON).write_text(json.dumps({"L_x": LX, "parameters": {"dt": 0.05}}))
    return d


def _tables(d):
    P = pd.read_parquet(d / schema.PARTICLES).sort_values(["snapshot", "id"], ignore_index=True)
    C = pd.read_parquet(d / schema.CONTACTS)
    C = C.sort_values(["snapshot", "p", "q"], ignore_index=True)
    return P, C


def test_extxyz_read_by_ase(run_dir, tmp_path):
    # ase is in the test extra (CI installs it); a venv made before it was added skips this
    ase_io = pytest.importorskip("ase.io", reason="pip install -e '.[test]' installs ase")
    out = tmp_path / "x"
    assert main(["export", str(run_dir), "--format", "extxyz", "--out", str(out)]) == 0
    P, C = _tables(run_dir)
    frames = ase_io.read(out / "particles.extxyz", index=":", format="extxyz")
    assert len(frames) == 3
    for s, fr in enumerate(frames):
        p = P[P.snapshot == s]
        np.testing.assert_array_equal(fr.positions[:, 0], p.x)
        np.testing.assert_array_equal(fr.positions[:, 1], p.y)
        np.testing.assert_array_equal(fr.positions[:, 2], 0.0)
        np.testing.assert_array_equal(fr.arrays["velo"][:, :2], p[["vx", "vy"]].to_numpy())
        for col in ("radius", "omega", "mass", "kind", "id"):
            np.testing.assert_array_equal(fr.arrays[col], p[col].to_numpy(), err_msg=col)
        assert fr.info["Time"] == p.t.iloc[0] and fr.info["snapshot"] == s
        assert fr.cell[0, 0] == LX and list(fr.pbc) == [True, False, False]
    local = read_dump(out / "contacts.dump")
    for s, (ts, _, c) in enumerate(local):
        ref = C[C.snapshot == s]
        assert ts == s
        np.testing.assert_array_equal(c["ParticleIdentifiers.A"], ref.p)
        np.testing.assert_array_equal(c["ParticleIdentifiers.B"], ref.q)
        for col in ("fx", "fy", "lx", "ly"):
            np.testing.assert_array_equal(c[col], ref[col], err_msg=col)
        # normal force, repulsive positive: minus the force along the unit branch
        d = np.hypot(ref.lx, ref.ly)
        np.testing.assert_allclose(c["fn"], -(ref.fx * ref.lx + ref.fy * ref.ly) / d, rtol=1e-14)


def _vtp(path):
    """Hand-written VTK XML PolyData reader: {name: array}, points, cells, piece attributes."""
    root = ET.parse(path).getroot()
    assert root.get("type") == "PolyData"
    piece = root.find("PolyData/Piece")
    out = {"_piece": dict(piece.attrib)}
    for arr in piece.iter("DataArray"):
        kind = {"Float64": float, "Int64": int, "Int32": int, "Int8": int}[arr.get("type")]
        vals = np.array([kind(v) for v in (arr.text or "").split()])
        ncomp = int(arr.get("NumberOfComponents", "1"))
        out[arr.get("Name")] = vals.reshape(-1, ncomp) if ncomp > 1 else vals
    return out


def test_vtk_read_by_xml_reader(run_dir, tmp_path):
    out = tmp_path / "v"
    assert main(["export", str(run_dir), "--format", "vtk", "--out", str(out),
                 "--snapshots", "1:"]) == 0  # fmt: skip
    P, C = _tables(run_dir)
    pvd = ET.parse(out / "particles.pvd").getroot()
    sets = pvd.findall("Collection/DataSet")
    assert [d.get("file") for d in sets] == ["particles_00001.vtp", "particles_00002.vtp"]
    assert [float(d.get("timestep")) for d in sets] == [1.25, 1.5]
    cpvd = ET.parse(out / "contacts.pvd").getroot()
    assert [d.get("file") for d in cpvd.findall("Collection/DataSet")] == [
        "contacts_00001.vtp", "contacts_00002.vtp"]  # fmt: skip
    for s in (1, 2):
        p = P[P.snapshot == s]
        v = _vtp(out / f"particles_{s:05d}.vtp")
        assert v["_piece"]["NumberOfPoints"] == "6" and v["_piece"]["NumberOfVerts"] == "6"
        np.testing.assert_array_equal(v["Points"][:, 0], p.x)
        np.testing.assert_array_equal(v["Points"][:, 1], p.y)
        np.testing.assert_array_equal(v["Radius"], p.radius)
        np.testing.assert_array_equal(v["Velocity"][:, 1], p.vy)
        np.testing.assert_array_equal(v["Id"], p.id)
        np.testing.assert_array_equal(v["Kind"], p.kind)
        np.testing.assert_array_equal(v["connectivity"], np.arange(6))
        c = C[C.snapshot == s]
        w = _vtp(out / f"contacts_{s:05d}.vtp")
        assert w["_piece"]["NumberOfLines"] == "4"
        np.testing.assert_array_equal(w["P"], c.p)
        np.testing.assert_array_equal(w["Force"][:, 0], c.fx)
        np.testing.assert_array_equal(w["ForceMagnitude"], np.hypot(c.fx, c.fy))
        xp = p.set_index("id").loc[c.p.to_numpy()]
        start, end = w["Points"][0::2], w["Points"][1::2]
        np.testing.assert_array_equal(start[:, 0], xp.x)
        np.testing.assert_array_equal(end[:, 1], xp.y.to_numpy() + c.ly.to_numpy())
        # the contact across x = 0 (11-10) is drawn short, from x_p to x_p + l
        assert (np.hypot(*(end - start)[:, :2].T) < 1.2).all()
        np.testing.assert_array_equal(w["offsets"], [2, 4, 6, 8])


def test_lammps_round_trip(run_dir, tmp_path):
    """export --format lammps, then import lammps: the same particles and contacts."""
    out = tmp_path / "l"
    assert main(["export", str(run_dir), "--format", "lammps", "--out", str(out)]) == 0
    atoms = read_dump(out / "atoms.dump")
    assert [ts for ts, _, _ in atoms] == [20, 25, 30]  # t / dt with dt = 0.05 of run.json
    back = tmp_path / "back"
    import_lammps(out / "atoms.dump", out / "pairs.dump", back, kinds=["2=bottom", "3=top"],
                  dt=0.05)  # fmt: skip
    P0, C0 = _tables(run_dir)
    P1, C1 = _tables(back)
    for col in ("snapshot", "id", "kind", "x", "y", "vx", "vy", "omega", "radius", "mass"):
        np.testing.assert_array_equal(P1[col], P0[col], err_msg=col)
    np.testing.assert_allclose(P1.t, P0.t, rtol=1e-15)
    for col in ("snapshot", "p", "q", "lx", "ly"):
        np.testing.assert_array_equal(C1[col], C0[col], err_msg=col)
    # the force is split into normal + tangential parts and summed again: to 1 ulp
    for col in ("fx", "fy"):
        np.testing.assert_allclose(C1[col], C0[col], rtol=4e-16, atol=4e-16, err_msg=col)


def test_round_trip_of_real_lammps_data(tmp_path):
    """LAMMPS fixture -> run dir -> export lammps -> import: the same run directory."""
    from tests.test_import_lammps_fixture import ATOMS, LOG, PAIRS

    a = tmp_path / "a"
    import_lammps(ATOMS, PAIRS, a, kinds=["2=bottom", "3=top"], log=LOG)
    export(a, "lammps", tmp_path / "x")
    b = tmp_path / "b"
    import_lammps(tmp_path / "x" / "atoms.dump", tmp_path / "x" / "pairs.dump", b,
                  kinds=["2=bottom", "3=top"], log=LOG)  # fmt: skip
    Pa, Ca = _tables(a)
    Pb, Cb = _tables(b)
    pd.testing.assert_frame_equal(Pa, Pb)
    pd.testing.assert_frame_equal(Ca[["snapshot", "p", "q", "lx", "ly"]],
                                  Cb[["snapshot", "p", "q", "lx", "ly"]])  # fmt: skip
    scale = np.abs(Ca[["fx", "fy"]].to_numpy()).max()
    np.testing.assert_allclose(Cb[["fx", "fy"]], Ca[["fx", "fy"]], rtol=1e-14, atol=1e-14 * scale)


def test_bad_export_input(run_dir, tmp_path, capsys):
    for args, msg in (
        (["--format", "vtk", "--snapshots", "7"], "index out of range"),
        (["--format", "vtk", "--snapshots", "a:b"], "expected an index or START:STOP"),
        (["--format", "vtk", "--snapshots", "2:1"], "selects no snapshot"),
    ):
        assert main(["export", str(run_dir), "--out", str(tmp_path / "o"), *args]) == 2
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err
    (run_dir / schema.RUN_JSON).write_text(json.dumps({"L_x": LX}))
    assert main(["export", str(run_dir), "--format", "lammps", "--out", str(tmp_path / "o")]) == 2
    assert "give --dt" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "nothing"), "--format", "vtk", "--out", "o"]) == 2
    with pytest.raises(ExportError, match="--format 'pdb'"):
        export(run_dir, "pdb", tmp_path / "o")
    pd.read_parquet(run_dir / schema.CONTACTS).drop(columns="lx").to_parquet(
        run_dir / schema.CONTACTS)  # fmt: skip
    with pytest.raises(
        ExportError, match=r"contacts.parquet: column 'lx' missing \(expected dtype float64"
    ):
        export(run_dir, "vtk", tmp_path / "o")


@pytest.mark.parametrize(
    "spoil",
    [
        lambda d: (d / schema.RUN_JSON).unlink(),
        lambda d: (d / schema.RUN_JSON).write_text(json.dumps({"L_x": float("inf")})),
        lambda d: (d / schema.CONTACTS).unlink(),
        lambda d: pd.read_parquet(d / schema.PARTICLES).drop(columns="omega").to_parquet(
            d / schema.PARTICLES),
    ],
    ids=["no-run.json", "L_x-inf", "no-contacts", "no-omega"],
)  # fmt: skip
def test_export_refuses_with_the_message_of_the_one_reader(run_dir, tmp_path, spoil):
    """run.json and the tables' columns are checked by granflow.rundir for both commands."""
    spoil(run_dir)
    with pytest.raises(RunDirError) as want:
        read_run(run_dir)
    with pytest.raises(ExportError) as got:
        export(run_dir, "vtk", tmp_path / "o")
    assert str(got.value) == str(want.value)
    assert not (tmp_path / "o").exists()


def test_export_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["export", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--format" in out and "--snapshots" in out
