"""benchmarks/lammps_dump_damping.py's sums on a head-on pair whose correction is known by hand."""

import importlib.util
import math
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "lammps_dump_damping", Path(__file__).parents[1] / "benchmarks" / "lammps_dump_damping.py"
)
dd = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(dd)

DT, K_N, E_N = 1e-4, 1e5, 0.5


def _frame(step, n, header, rows):
    box = "0 10\n-6 6\n-0.5 0.5\n"
    return (f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF {'ATOMS' if 'id' in header else 'ENTRIES'}\n"
            f"{n}\nITEM: BOX BOUNDS pp ff pp\n{box}ITEM: {header}\n"
            + "".join(" ".join(str(v) for v in r) + "\n" for r in rows))  # fmt: skip


def test_the_correction_of_a_head_on_pair_is_eta_dt(tmp_path):
    """Disk 1 at y = 0 below disk 2 at y = 0.9 (unit masses), pushed apart by 100 each; the
    dumped force on 1 is (0, -100), branch r_12 = (0, -0.9). The half-step velocity differs by
    dv_12 = dt/2 (f_1 - f_2) = (0, -100 dt), i.e. 100 dt more approach along n = (0, -1): the
    applied force is stronger by eta_n 100 dt, so (applied - dumped) / dumped = eta_n dt
    with eta_n = sqrt(4 m_eff k_n / (1 + (pi / ln e)^2)), m_eff = 1/2. The first frame (step 0)
    is skipped; the wall rows (types 2, 3) carry no force."""
    atoms_header = "ATOMS id type x y vx vy omegaz radius mass fx fy"
    atoms = [(1, 1, 5, 0.0, 0.3, 0.0, 0, 0.5, 1.0, 0.0, -100.0),
             (2, 1, 5, 0.9, -0.3, 0.0, 0, 0.5, 1.0, 0.0, 100.0),
             (3, 2, 5, -5.0, 0, 0, 0, 0.5, 1.0, 0, 0),
             (4, 3, 5, 5.0, 0, 0, 0, 0.5, 1.0, 0, 0)]  # fmt: skip
    pairs_header = "ENTRIES c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4] c_pl[5] c_pl[6]"
    pairs = [(1, 2, 0.0, -0.9, 0.0, -100.0, 0.0, 0.0)]
    (tmp_path / "a").write_text(
        _frame(0, 4, atoms_header, atoms) + _frame(5, 4, atoms_header, atoms)
    )
    (tmp_path / "p").write_text(
        _frame(0, 1, pairs_header, pairs) + _frame(5, 1, pairs_header, pairs)
    )
    t = dd.sums(tmp_path / "a", tmp_path / "p", DT, K_N, E_N, margin=1.0)
    eta = math.sqrt(4 * 0.5 * K_N / (1 + (math.pi / math.log(E_N)) ** 2))
    assert t["frames"] == 1
    assert t["Syy"] == pytest.approx(90.0)
    assert t["dSyy"] / t["Syy"] == pytest.approx(eta * DT, rel=1e-12)
    assert t["dSyy_bulk"] == pytest.approx(t["dSyy"])  # its midpoint is > 1 from both walls
    assert t["Sxy"] == 0.0 and t["dSxy"] == 0.0  # head-on along y: no xy part
    assert t["Kyy"] == 0.0  # no y velocity


def test_frames_of_two_different_steps_are_refused(tmp_path):
    atoms = "ATOMS id type x y vx vy omegaz radius mass fx fy"
    pairs = "ENTRIES c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4] c_pl[5] c_pl[6]"
    (tmp_path / "a").write_text(_frame(10, 1, atoms, [(1, 1, 5, 0, 0, 0, 0, 0.5, 1, 0, 0)]))
    (tmp_path / "p").write_text(_frame(20, 1, pairs, [(1, 1, 0.1, 0, 0, 0, 0, 0)]))
    with pytest.raises(SystemExit, match="steps 10 and 20"):
        dd.sums(tmp_path / "a", tmp_path / "p", DT, K_N, E_N, margin=1.0)
