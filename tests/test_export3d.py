"""``granflow export`` of 3D runs read back by independent readers (``ase.io`` for extended
XYZ, the hand-written VTK XML reader of test_export_formats, ``str.split`` for the dumps) and
the LAMMPS round trip through ``granflow import lammps``; and the 2D export byte for byte as it
was before the 3D contract (sha256 of every file of the real 2D LAMMPS fixture's export)."""

import hashlib
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from synthetic3d import sphere_run  # noqa: E402

from granflow.cli import main  # noqa: E402
from granflow.io import export, import_lammps  # noqa: E402
from tests.lammps_text import read_dump  # noqa: E402
from tests.test_export_formats import _tables, _vtp  # noqa: E402


@pytest.fixture(scope="module")
def run3d(tmp_path_factory):
    return sphere_run(tmp_path_factory.mktemp("src3d") / "run", n_snapshots=3)


def test_3d_extxyz_read_by_ase(run3d, tmp_path):
    ase_io = pytest.importorskip("ase.io", reason="pip install -e '.[test]' installs ase")
    out = tmp_path / "x"
    assert main(["export", str(run3d), "--format", "extxyz", "--out", str(out)]) == 0
    frames = ase_io.read(out / "particles.extxyz", index=":", format="extxyz")
    P, C = _tables(run3d)
    assert [fr.info["snapshot"] for fr in frames] == [0, 1, 2]
    for fr, (_, p) in zip(frames, P.groupby("snapshot"), strict=True):
        np.testing.assert_array_equal(fr.positions, p[["x", "y", "z"]].to_numpy())
        np.testing.assert_array_equal(fr.arrays["velo"], p[["vx", "vy", "vz"]].to_numpy())
        np.testing.assert_array_equal(fr.arrays["omega"],
                                      p[["omega_x", "omega_y", "omega_z"]].to_numpy())  # fmt: skip
        for col in ("radius", "mass", "kind", "id"):
            np.testing.assert_array_equal(fr.arrays[col], p[col].to_numpy(), err_msg=col)
        assert list(fr.pbc) == [True, False, True]
        assert fr.cell[0, 0] == 6.0 and fr.cell[2, 2] == 5.0
        assert fr.cell[1, 1] == pytest.approx((p.y + p.radius).max())
    dumps = read_dump(out / "contacts.dump")
    for s, (ts, box, d) in enumerate(dumps):
        c = C[C.snapshot == s]
        assert ts == s and box[2] == (0.0, 5.0)
        order = np.lexsort((d["ParticleIdentifiers.B"], d["ParticleIdentifiers.A"]))
        for col in ("fx", "fy", "fz", "lx", "ly", "lz"):
            np.testing.assert_array_equal(np.array(d[col])[order], c[col], err_msg=col)
        for col in ("fn", "ft"):  # recomputed from the force and the branch
            np.testing.assert_allclose(np.array(d[col])[order], c[col], rtol=1e-12, atol=1e-12)


def test_3d_vtk_read_by_xml_reader(run3d, tmp_path):
    out = tmp_path / "v"
    export(run3d, "vtk", out, snapshots="1")
    P, C = _tables(run3d)
    p, c = P[P.snapshot == 1], C[C.snapshot == 1]
    v = _vtp(out / "particles_00001.vtp")
    np.testing.assert_array_equal(v["Points"], p[["x", "y", "z"]].to_numpy())
    np.testing.assert_array_equal(v["Velocity"], p[["vx", "vy", "vz"]].to_numpy())
    np.testing.assert_array_equal(v["Omega"], p[["omega_x", "omega_y", "omega_z"]].to_numpy())
    w = _vtp(out / "contacts_00001.vtp")
    assert w["_piece"]["NumberOfLines"] == str(len(c))
    order = np.lexsort((w["Q"], w["P"]))
    f = c[["fx", "fy", "fz"]].to_numpy()
    np.testing.assert_array_equal(w["Force"][order], f)
    np.testing.assert_allclose(w["ForceMagnitude"][order], np.linalg.norm(f, axis=1), rtol=1e-15)
    np.testing.assert_allclose(w["Ft"][order], c.ft, rtol=1e-12, atol=1e-12)
    start, end = w["Points"][0::2][order], w["Points"][1::2][order]
    xp = p.set_index("id").loc[c.p.to_numpy()][["x", "y", "z"]].to_numpy()
    np.testing.assert_array_equal(start, xp)
    np.testing.assert_array_equal(end, xp + c[["lx", "ly", "lz"]].to_numpy())
    assert (np.linalg.norm(end - start, axis=1) < 1.2).all()  # across z = 0 drawn short


def test_3d_lammps_round_trip(run3d, tmp_path):
    """export --format lammps, then import lammps: the same 3D particles and contacts."""
    out = tmp_path / "l"
    export(run3d, "lammps", out, dt=0.25)
    atoms = read_dump(out / "atoms.dump")
    assert [ts for ts, _, _ in atoms] == [0, 1, 2] and atoms[0][1][2] == (0.0, 5.0)
    assert "omegay" in atoms[0][2] and len(read_dump(out / "pairs.dump")[0][2]) == 11
    back = tmp_path / "back"
    meta = import_lammps(out / "atoms.dump", out / "pairs.dump", back,
                         kinds=["2=bottom", "3=top"], dt=0.25)  # fmt: skip
    assert meta["dimension"] == 3 and meta["L_z"] == 5.0
    P0, C0 = _tables(run3d)
    P1, C1 = _tables(back)
    pd.testing.assert_frame_equal(P1, P0, check_exact=True)
    for col in ("snapshot", "p", "q", "lx", "ly", "lz"):
        np.testing.assert_array_equal(C1[col], C0[col], err_msg=col)
    for col in ("fx", "fy", "fz", "fn", "ft", "ftx", "fty", "ftz", "overlap"):
        np.testing.assert_allclose(C1[col], C0[col], rtol=1e-13, atol=1e-13, err_msg=col)


#: sha256 of the export of tests/data/lammps (imported as the test does) by granflow before
#: the 3D contract (commit ed83922): the 2D export must not change by one byte
EXPORT_2D_SHA256 = {
    "extxyz/contacts.dump": "f9b30432c9068f640c082e70be45947de4e66c35736ae516a18376c00070382b",
    "extxyz/particles.extxyz": "acab510586986a1e3ec236f72b89d90325da0d0376f68724f5240a468d39363b",
    "lammps/atoms.dump": "1345c876946eed04f5d47332bf2c45a3046e86f6141378c699df5d8085087ce1",
    "lammps/pairs.dump": "14a961f48ab6ead6b3bd91f326828a8c2e4d984ced3fc078abd34722aba96d16",
    "vtk/contacts.pvd": "8b4e3b6179d91a8c65aa620500004e756dd59c13368c8fb0fafbe221d4284c31",
    "vtk/contacts_00002.vtp": "d565c995d264881d972420f7713e50ab147f05bda99ce7b72c4ccb3ceb5201a5",
    "vtk/particles.pvd": "f073fb199d5209f46fb7281d3ffc6fa2a3d7dd6513c367c0978319fc79d283c3",
    "vtk/particles_00004.vtp": "6cb3554b4e12ad983a703b2027c792b1332d5b62191be87f100a86d329185ba5",
}


def test_2d_export_is_byte_identical(tmp_path):
    from tests.test_import_lammps_fixture import ATOMS, LOG, PAIRS

    run = tmp_path / "run"
    import_lammps(ATOMS, PAIRS, run, kinds=["2=bottom", "3=top"], log=LOG)
    for fmt in ("extxyz", "lammps", "vtk"):
        export(run, fmt, tmp_path / fmt)
    for rel, want in EXPORT_2D_SHA256.items():
        assert hashlib.sha256((tmp_path / rel).read_bytes()).hexdigest() == want, rel
