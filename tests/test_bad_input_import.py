"""``granflow import lammps`` refuses, with exit code 2 and one line naming the option or column
and what was expected, the inputs that used to import silently wrong: a ``--pair-columns``
mapping that mixes up the branch, the normal and the tangential force, x and y, or p and q (the
stresses change sign); a ``--kind`` mapping that names no atom, names the flowing type, or
leaves a wall flowing (ν changes); an absurd time step. The dumps stay byte-identical and
nothing is written. Most cases run on the real LAMMPS fixture (tests/data/lammps)."""

import gzip
import json
import math
import sys
from pathlib import Path

import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from bad_input import assert_one_line_error, digest  # noqa: E402

from granflow.cli import main  # noqa: E402
from granflow.rundir import read_run  # noqa: E402
from tests.test_import_lammps import make  # noqa: E402
from tests.test_import_lammps_fixture import ATOMS, LOG, PAIRS  # noqa: E402

WALLS = ["--kind", "2=bottom", "--kind", "3=top"]


def run_import(capsys, tmp_path, *args, atoms=ATOMS, pairs=PAIRS, dt=("--log", str(LOG))):
    """Import into tmp_path/run; return (code, stderr), asserting that the dumps (and the log)
    are byte-identical afterwards and that a failure leaves no output and no temporary."""
    inputs = [Path(atoms), Path(pairs), LOG]
    before = [digest(p) for p in inputs]
    out = tmp_path / "run"
    rc = main(["import", "lammps", str(atoms), "--pairs", str(pairs), "--out", str(out),
               *dt, *args])  # fmt: skip
    err = capsys.readouterr().err
    assert [digest(p) for p in inputs] == before
    if rc != 0:
        assert not out.exists()
        assert not list(tmp_path.glob(".run.*"))
    return rc, err


def cols(p="c_pp[1]", q="c_pp[2]", **kw):
    return ",".join([f"p={p}", f"q={q}"] + [f"{k}={v}" for k, v in kw.items()])


NORMAL = {"fnx": "c_pl[3]", "fny": "c_pl[4]"}
TANGENTIAL = {"ftx": "c_pl[5]", "fty": "c_pl[6]"}
BRANCH = {"dx": "c_pl[1]", "dy": "c_pl[2]"}


# ------------------------------------------------------------------ --pair-columns
@pytest.mark.parametrize(
    "mapping,fragments",
    [
        (cols(q="c_pp[1]", p="c_pp[2]", **NORMAL, **TANGENTIAL),
         ["fnx (c_pl[3])", "fty (c_pl[6])", "p = c_pp[2]", "pushes p away from q in only",
          "overlapping contacts", "expected at least", "p and q"]),
        (cols(q="c_pp[1]", p="c_pp[2]", **NORMAL), ["p = c_pp[2]", "expected at least"]),
        (cols(fnx="c_pl[4]", fny="c_pl[3]", **TANGENTIAL),
         ["fnx (c_pl[4]), fny (c_pl[3])", "normal force", "degrees from along the branch",
          "x and y"]),
        (cols(**NORMAL, ftx="c_pl[6]", fty="c_pl[5]"),
         ["ftx (c_pl[6]), fty (c_pl[5])", "tangential force", "across the branch"]),
        (cols(fnx="c_pl[3]", fny="c_pl[5]", ftx="c_pl[4]", fty="c_pl[6]"),
         ["fnx (c_pl[3]), fny (c_pl[5])", "along the branch"]),
        (cols(fnx="c_pl[5]", fny="c_pl[6]", ftx="c_pl[3]", fty="c_pl[4]"),
         ["normal force", "the normal and the tangential force"]),
        (cols(fnx="c_pl[4]", fny="c_pl[3]"), ["fnx (c_pl[4]), fny (c_pl[3])", "only",
                                             "expected at least 60%"]),
        (cols(fnx="c_pl[5]", fny="c_pl[6]"), ["fnx (c_pl[5])", "expected at least 60%"]),
        (cols(dx="c_pl[3]", dy="c_pl[4]", fnx="c_pl[1]", fny="c_pl[2]"),
         ["dx (c_pl[3]), dy (c_pl[4])", "x_p - x_q", "wrong column"]),
        (cols(fnx="c_pl[1]", fny="c_pl[2]"),
         ["fnx (c_pl[1]), fny (c_pl[2])", "equal the branch", "hold dx, dy"]),
        (cols(fnx="c_pl[1]", fny="c_pl[2]", **TANGENTIAL), ["equal the branch"]),
        (cols(dx="c_pl[2]", dy="c_pl[1]", **NORMAL, **TANGENTIAL),
         ["dx (c_pl[2]), dy (c_pl[1])", "wrong column"]),
        (cols(dx="c_pl[1]", dy="c_pl[1]", **NORMAL), ["'c_pl[1]' given for both dx and dy"]),
        (cols(**BRANCH, fnx="c_pl[3]", fny="c_pl[3]"), ["given for both fnx and fny"]),
        (cols(q="c_pp[1]", **NORMAL), ["'c_pp[1]' given for both p and q"]),
    ],
    ids=["p-q-swapped", "p-q-swapped-total", "normal-x-y-swapped", "tangential-x-y-swapped",
         "normal-tangential-mixed", "normal-tangential-swapped", "total-x-y-swapped",
         "tangential-as-total", "branch-force-swapped", "branch-as-force",
         "branch-as-normal", "dx-dy-swapped", "one-column-twice", "fnx-fny-one-column",
         "p-q-one-column"],
)  # fmt: skip
def test_wrong_pair_mapping_is_refused(tmp_path, capsys, mapping, fragments):
    rc, err = run_import(capsys, tmp_path, *WALLS, "--pair-columns", mapping)
    assert rc == 2
    assert_one_line_error(err, "granflow import lammps: error", *fragments)


@pytest.mark.parametrize(
    "mapping",
    [None, cols(**BRANCH, **NORMAL, **TANGENTIAL), cols(**NORMAL, **TANGENTIAL),
     cols(**NORMAL), cols(**TANGENTIAL, **NORMAL, **BRANCH)],
    ids=["recipe", "recipe-spelled-out", "no-branch", "normal-only", "other-order"],
)  # fmt: skip
def test_right_pair_mapping_is_accepted(tmp_path, capsys, mapping):
    args = [] if mapping is None else ["--pair-columns", mapping]
    rc, err = run_import(capsys, tmp_path, *WALLS, *args)
    assert rc == 0, err
    read_run(tmp_path / "run")


def _flip(tmp_path, negate=(), swap=False):
    """Hand-written dumps (tests/test_import_lammps.py) with some force columns negated or the
    atoms of every pair swapped (the force then acts on q)."""
    fa, fp = make(tmp_path, nsnap=2)
    lines = fp.read_text().splitlines()
    out = []
    for line in lines:
        w = line.split()
        if len(w) == 8 and not line.startswith("ITEM"):
            for k in negate:
                w[k] = repr(-float(w[k]))
            if swap:
                w[0], w[1] = w[1], w[0]
            line = " ".join(w)
        out.append(line)
    fp.write_text("\n".join(out) + "\n")
    return fa, fp


@pytest.mark.parametrize(
    "negate,swap,fragments",
    [
        ((4, 5, 6, 7), False, ["pushes p away from q in only 0 of", "sign of the force"]),
        ((4, 5), False, ["pushes p away from q in only 0 of"]),
        ((2, 3), True, ["pushes p away from q in only 0 of"]),
        ((), True, ["pushes p away from q in only 0 of"]),
        ((2,), False, ["dx (c_pl[1]), dy (c_pl[2])", "x_p - x_q"]),
        ((5,), False, ["fnx (c_pl[3]), fny (c_pl[4])", "along the branch"]),
    ],
    ids=["force-sign-flipped", "normal-sign-flipped", "p-q-swapped-in-the-data",
         "p-q-swapped-branch-kept", "dx-sign-flipped", "fny-sign-flipped"],
)  # fmt: skip
def test_wrong_pair_data_is_refused(tmp_path, capsys, negate, swap, fragments):
    """The same mix-ups in the data itself (another writer's conventions)."""
    fa, fp = _flip(tmp_path, negate, swap)
    rc, err = run_import(capsys, tmp_path, *WALLS, atoms=fa, pairs=fp, dt=("--dt", "0.001"))
    assert rc == 2
    assert_one_line_error(err, *fragments)


def _negate_one_snapshot(tmp_path, columns, which=-1):
    """The fixture's pairs dump with ``columns`` negated in one snapshot only."""
    parts = gzip.decompress(PAIRS.read_bytes()).decode().split("ITEM: TIMESTEP\n")
    snap = parts[which].splitlines()
    header = snap[7].split()[2:]
    idx = [header.index(c) for c in columns]
    for k in range(8, len(snap)):
        w = snap[k].split()
        for i in idx:
            w[i] = repr(-float(w[i]))
        snap[k] = " ".join(w)
    parts[which] = "\n".join(snap) + "\n"
    out = tmp_path / "pairs.dump"
    out.write_text("ITEM: TIMESTEP\n".join(parts))
    return out


@pytest.mark.parametrize(
    "columns,which",
    [(("c_pl[3]", "c_pl[4]", "c_pl[5]", "c_pl[6]"), -1), (("c_pl[3]", "c_pl[4]"), 1)],
    ids=["force-flipped-in-the-last", "normal-flipped-in-the-first"],
)  # fmt: skip
def test_a_flip_in_one_snapshot_is_refused(tmp_path, capsys, columns, which):
    """Over the run 80 % of the contacts still repel: the per-snapshot bound (1/3) catches it."""
    fp = _negate_one_snapshot(tmp_path, columns, which)
    rc, err = run_import(capsys, tmp_path, *WALLS, pairs=fp)
    assert rc == 2
    assert_one_line_error(err, "pushes p away from q in only", "overlapping contacts of "
                          "timestep", "expected at least 33%")  # fmt: skip


def test_the_old_branch_sign_by_atom_ids_is_accepted(tmp_path, capsys):
    """LAMMPS before 12 Jun 2025 chose the sign of dx dy by atom ids: both signs pass."""
    fa, fp = _flip(tmp_path, negate=(2, 3))
    rc, err = run_import(capsys, tmp_path, *WALLS, atoms=fa, pairs=fp, dt=("--dt", "0.001"))
    assert rc == 0, err


def test_every_pair_listed_the_other_way_round_is_accepted(tmp_path, capsys):
    """(j, i) with x_j - x_i and the force on j is the same contact as (i, j): imported."""
    fa, fp = _flip(tmp_path, negate=(2, 3, 4, 5, 6, 7), swap=True)
    rc, err = run_import(capsys, tmp_path, *WALLS, atoms=fa, pairs=fp, dt=("--dt", "0.001"))
    assert rc == 0, err
    C = pd.read_parquet(tmp_path / "run" / "contacts.parquet")
    assert (C.fn > 0).all()


# ------------------------------------------------------------------ --kind
@pytest.mark.parametrize(
    "args,fragments",
    [
        ([], ["no bottom and no top wall atoms", "no --kind TYPE=bottom given",
              "types present: 1 (140 atoms), 2 (12 atoms), 3 (12 atoms)", "--no-walls"]),
        (["--kind", "2=bottom"], ["no top wall atoms", "no --kind TYPE=top given"]),
        (["--kind", "3=top"], ["no bottom wall atoms"]),
        (["--kind", "2=bottom", "--kind", "3=flowing"], ["no top wall atoms"]),
        (["--kind", "2=bottom", "--kind", "3=bottom"], ["no top wall atoms"]),
        (["--kind", "4=bottom", "--kind", "3=top"],
         ["no bottom wall atoms", "--kind 4=bottom: no atom of type 4", "types present"]),
        (["--kind", "4=bottom", "--kind", "5=top"], ["no bottom and no top wall atoms",
                                                     "no atom of type 4", "no atom of type 5"]),
        (["--kind", "1=bottom", "--kind", "3=top"],
         ["--kind 1=bottom", "type 1 holds 140 of the 164 atoms", "is 1 the flowing type?"]),
        (["--kind", "2=bottom", "--kind", "1=top"], ["--kind 1=top", "flowing type"]),
        (["--kind", "3=bottom", "--kind", "2=top"],
         ["flowing) is at y", "below the lowest bottom-wall atom", "--kind 3=bottom",
          "are the --kind types right"]),
        ([*WALLS, "--kind", "9=flowing"], ["--kind 9=flowing: no atom of type 9 in any snapshot",
                                           "types present: 1, 2, 3"]),
        (["--no-walls", "--kind", "4=bottom"], ["--kind 4=bottom: no atom of type 4"]),
        (["--no-walls", "--kind", "1=top"], ["type 1 holds 140", "flowing type"]),
        (["--no-walls", "--kind", "3=bottom"], ["below the lowest bottom-wall atom"]),
        (["--kind", "2=bottom", "--kind", "2=top"], ["type 2 given twice"]),
    ],
    ids=["no-kind", "no-top", "no-bottom", "top-as-flowing", "both-bottom", "unknown-bottom",
         "unknown-both", "flowing-as-bottom", "flowing-as-top", "walls-swapped",
         "unknown-flowing", "no-walls-unknown", "no-walls-flowing-as-top",
         "no-walls-top-as-bottom", "type-twice"],
)  # fmt: skip
def test_wrong_kind_mapping_is_refused(tmp_path, capsys, args, fragments):
    rc, err = run_import(capsys, tmp_path, *args)
    assert rc == 2
    assert_one_line_error(err, *fragments)


def _some_flowing_as_type_4(tmp_path):
    """The fixture's atoms dump with every 7th flowing atom (type 1) given type 4."""
    lines = gzip.decompress(ATOMS.read_bytes()).decode().splitlines()
    for k, line in enumerate(lines):
        w = line.split()
        if len(w) == 12 and not line.startswith("ITEM") and w[1] == "1" and int(w[0]) % 7 == 0:
            w[1] = "4"
            lines[k] = " ".join(w)
    out = tmp_path / "atoms.dump"
    out.write_text("\n".join(lines) + "\n")
    return out


@pytest.mark.parametrize("extra", [["--kind", "4=top"], ["--kind", "4=top", "--no-walls"]])
def test_a_flowing_type_named_as_a_wall_is_refused(tmp_path, capsys, extra):
    """A minority flowing type given as a wall: its atoms never move together."""
    fa = _some_flowing_as_type_4(tmp_path)
    rc, err = run_import(capsys, tmp_path, *WALLS, *extra, atoms=fa)
    assert rc == 2
    assert_one_line_error(err, "--kind 4=top", "the atoms of type 4 do not move together",
                          "is 4 a flowing type?")  # fmt: skip
    rc, err = run_import(capsys, tmp_path, *WALLS, "--kind", "4=flowing", atoms=fa)
    assert rc == 0, err


@pytest.mark.parametrize(
    "args,no_walls",
    [(WALLS, False), ([*WALLS, "--kind", "1=flowing"], False), (["--no-walls"], True),
     (["--no-walls", "--kind", "2=bottom"], True), (["--no-walls", *WALLS], True)],
    ids=["walls", "flowing-explicit", "no-walls", "no-walls-bottom-only", "no-walls-and-walls"],
)  # fmt: skip
def test_right_kind_mapping_is_accepted(tmp_path, capsys, args, no_walls):
    rc, err = run_import(capsys, tmp_path, *args)
    assert rc == 0, err
    meta = json.loads((tmp_path / "run" / "run.json").read_text())
    assert meta["no_walls"] is no_walls
    assert read_run(tmp_path / "run").n_snapshots == 5
    P = pd.read_parquet(tmp_path / "run" / "particles.parquet")
    walls = {1: 60 if "2=bottom" in args else 0, 2: 60 if "3=top" in args else 0}
    assert {k: int((P.kind == k).sum()) for k in (1, 2)} == walls


# ------------------------------------------------------------------ time step
@pytest.mark.parametrize(
    "value", ["1e-300", "1e300", "0", "-0", "-1e-4", "nan", "inf", "-inf", "1e-16", "2e6"]
)
def test_absurd_dt_is_refused(tmp_path, capsys, value):
    rc, err = run_import(capsys, tmp_path, *WALLS, dt=(f"--dt={value}",))
    assert rc == 2
    assert_one_line_error(err, "--dt", "expected a time step in [1e-15, 1e+06]")


@pytest.mark.parametrize("value", ["1e-300", "0", "-0.001", "1e300", "nan"])
def test_absurd_timestep_in_the_log_is_refused(tmp_path, capsys, value):
    log = tmp_path / "log.lammps"
    log.write_text(f"LAMMPS (22 Jul 2025)\ntimestep {value}\nrun 10\n")
    rc, err = run_import(capsys, tmp_path, *WALLS, dt=("--log", str(log)))
    assert rc == 2
    assert_one_line_error(err, "--log", "line 2: timestep", "expected a time step")


@pytest.mark.parametrize("value", ["1e-15", "1e6", "0.0025"])
def test_time_steps_at_the_bounds_are_accepted(tmp_path, capsys, value):
    rc, err = run_import(capsys, tmp_path, *WALLS, dt=("--dt", value))
    assert rc == 0, err
    t = read_run(tmp_path / "run").t
    assert (t[1:] > t[:-1]).all() and math.isclose(t[0], 40000 * float(value))


# ------------------------------------------------------------------ the Python API
@pytest.mark.parametrize(
    "kw,fragment",
    [
        ({"dt": True}, "--dt True: expected a number"),
        ({"dt": "abc"}, "--dt 'abc': expected a number"),
        ({"dt": float("nan")}, "expected a time step"),
        ({"kinds": {2.5: "bottom", 3: "top"}}, "TYPE must be an integer atom type, got 2.5"),
        ({"kinds": {2: "side", 3: "top"}}, "kind 'side' unknown"),
    ],
    ids=["dt-bool", "dt-text", "dt-nan", "kind-type-float", "kind-name"],
)
def test_api_refuses_the_same(tmp_path, kw, fragment):
    from granflow.io.lammps import LammpsImportError, import_lammps

    kw = {"kinds": {2: "bottom", 3: "top"}, "dt": 1e-4, **kw}
    with pytest.raises(LammpsImportError) as exc:
        import_lammps(ATOMS, PAIRS, tmp_path / "run", **kw)
    assert fragment in str(exc.value)
    assert not (tmp_path / "run").exists()


def test_api_kinds_with_text_types_are_the_same_types(tmp_path):
    from granflow.io.lammps import import_lammps

    meta = import_lammps(ATOMS, PAIRS, tmp_path / "run", kinds={"2": "bottom", "3": "top"},
                         dt="1e-4")  # fmt: skip
    assert meta["kinds"] == {"2": "bottom", "3": "top"} and meta["dt"] == 1e-4
