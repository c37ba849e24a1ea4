"""`granflow average` and `granflow layering` refuse bad input with exit code 2 and one line
naming the file, column or option and what was expected, before any work; the input run
directory and an existing output stay byte-identical. The run-directory checks sit in the
reader (granflow.rundir.read_run), so every reader of a run directory gets them."""

import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from bad_input import assert_one_line_error, digest  # noqa: E402
from cg_synthetic import shear_run, write_run  # noqa: E402
from test_bad_input_simulate import read_only_dir  # noqa: E402

from granflow.cg import average  # noqa: E402
from granflow.cli import main  # noqa: E402
from granflow.rundir import read_run  # noqa: E402

L_X = 8.0


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = shear_run(tmp_path_factory.mktemp("good"), n=60, L_x=L_X, H=8.0, n_snapshots=3,
                  contacts_per_snapshot=40)  # fmt: skip
    return (pd.read_parquet(d / "particles.parquet"), pd.read_parquet(d / "contacts.parquet"),
            json.loads((d / "run.json").read_text()))  # fmt: skip


def run_cli(capsys, tmp_path, run, *args, command="average"):
    """Run the command with an existing output file; return (code, stderr) and assert that the
    run directory and that output are byte-identical afterwards."""
    out_default = tmp_path / "existing.parquet"
    out_default.write_bytes(b"an earlier result")
    argv = [command, str(run), *args]
    if "--out" not in args:
        argv += ["--out", str(out_default)]
    before = digest(run), digest(out_default)
    rc = main(argv)
    err = capsys.readouterr().err
    assert (digest(run), digest(out_default)) == before
    return rc, err


def _variant(tmp_path, good, P=None, C=None, params=None):
    P0, C0, params0 = good
    return write_run(tmp_path / "run", P0 if P is None else P, C0 if C is None else C,
                     params0 if params is None else params)  # fmt: skip


# -------------------------------------------------------------------- silently wrong results
def _lx(value):
    return lambda P, C, params: (P, C, dict(params, L_x=value))


def _wrapped_small_lx(P, C, params):
    half = L_X / 2
    return P.assign(x=np.mod(P.x, half)), C, dict(params, L_x=half)


def _large_lx(P, C, params):
    return P, C, dict(params, L_x=4 * L_X)


def _reversed_forces(P, C, params):
    return P, C.assign(fx=-C.fx, fy=-C.fy), params


def _reversed_forces_without_fn(P, C, params):
    return P, C.assign(fx=-C.fx, fy=-C.fy).drop(columns=["fn", "ft", "overlap"]), params


def _duplicate_row(P, C, params):
    return P, pd.concat([C, C.iloc[[5]]], ignore_index=True), params


def _duplicate_swapped(P, C, params):
    row = C.iloc[[5]].copy()
    row[["p", "q"]] = row[["q", "p"]].to_numpy()
    row[["lx", "ly", "fx", "fy"]] = -row[["lx", "ly", "fx", "fy"]].to_numpy()
    return P, pd.concat([C, row], ignore_index=True), params


# physically impossible content: exit 0 today would average nonsense
def _move_flowing(snapshot, y, which=0):
    """Flowing disk ``which`` of ``snapshot`` moved to height ``y`` (walls at 0 and 8, largest
    radius 0.6), its contacts dropped."""

    def make(P, C, params):
        P = P.copy()
        rows = P.index[(P.snapshot == snapshot) & (P.kind == 0)]
        P.loc[rows[which], "y"] = y
        ids = P.loc[rows[which], "id"]
        C = C[~(((C.p == ids) | (C.q == ids)) & (C.snapshot == snapshot))]
        return P, C, params

    return make


def _all_flowing_shifted(dy):
    def make(P, C, params):
        flowing_ids = set(P.id[P.kind == 0])
        C = C[~(C.p.isin(flowing_ids) | C.q.isin(flowing_ids))]
        return P.assign(y=np.where(P.kind == 0, P.y + dy, P.y)), C, params

    return make


def _far_contact(factor):
    """Contact 0 between the same p and a disk about ``factor`` (r_p + r_q) away, with its
    branch consistent with the positions (so that only the distance is wrong)."""

    def make(P, C, params):
        P = P.copy()
        c = C.iloc[0]
        s0 = P[P.snapshot == c.snapshot]
        ip, iq = s0.index[s0.id == c.p][0], s0.index[s0.id == c.q][0]
        rsum = P.at[ip, "radius"] + P.at[iq, "radius"]
        lx, ly = C.at[C.index[0], "lx"], C.at[C.index[0], "ly"]
        k = factor * rsum / np.hypot(lx, ly)
        P.at[iq, "x"] = np.mod(P.at[ip, "x"] + k * lx, L_X)
        P.at[iq, "y"] = P.at[ip, "y"] + k * ly
        C = C[~(((C.p == c.q) | (C.q == c.q)) & (C.snapshot == c.snapshot))].copy()
        row = c.to_frame().T.astype(C.dtypes.to_dict())
        row["lx"], row["ly"] = k * lx, k * ly
        return P, pd.concat([row, C], ignore_index=True), params

    return make


def _repeat_snapshot(t_new=None, change=None):
    def make(P, C, params):
        P2 = P[P.snapshot == 1].assign(snapshot=3)
        if t_new is not None:
            P2 = P2.assign(t=t_new)
        if change:
            P2 = P2.assign(**{change: P2[change] + 1e-3})  # the branches stay
        C2 = C[C.snapshot == 1].assign(snapshot=3)
        return pd.concat([P, P2], ignore_index=True), pd.concat([C, C2], ignore_index=True), params

    return make


def _t_varies(P, C, params):
    P = P.copy()
    P.loc[P.index[P.snapshot == 2][4], "t"] += 0.01
    return P, C, params


def _attractive_fn(P, C, params):
    """Forces of the opposite convention with fn computed from them (all fn < 0)."""
    return P, C.assign(fx=-C.fx, fy=-C.fy, fn=-C.fn, ft=-C.ft), params


#: physically impossible content (the cases of _check_walls, _check_snapshots, ...)
IMPOSSIBLE = [
        (_move_flowing(1, -9.0), ["particles.parquet", "flowing disk", "snapshot 1",
                                  "below the lowest bottom-wall", "between the walls"]),
        (_move_flowing(0, 17.0, which=3), ["particles.parquet", "snapshot 0",
                                           "above the highest top-wall"]),
        (_move_flowing(2, -0.65), ["below the lowest bottom-wall", "the largest radius"]),
        (_all_flowing_shifted(-20.0), ["below the lowest bottom-wall", "column 'kind'"]),
        (_all_flowing_shifted(+20.0), ["above the highest top-wall"]),
        (_far_contact(1.05), ["contacts.parquet", "apart", "more than r_p + r_q",
                              "expected touching disks"]),
        (_far_contact(3.0), ["contacts.parquet", "expected touching disks"]),
        (_repeat_snapshot(), ["particles.parquet", "snapshots 1 and 3 have the same time",
                              "column 't'"]),
        (_repeat_snapshot(t_new=99.0), ["particles.parquet", "snapshot 3 (t = 99)",
                                        "repeats snapshot 1", "velocities"]),
        (_t_varies, ["particles.parquet", "column 't' varies within snapshot 2"]),
        (_attractive_fn, ["contacts.parquet", "'fx', 'fy'", "of", "contacts have f . l < 0",
                          "opposite convention"]),
]  # fmt: skip
IMPOSSIBLE_IDS = ["flowing-below-bottom", "flowing-above-top", "flowing-just-below", "all-below",
         "all-above", "contact-5%-apart", "contact-far", "same-time", "same-state",
         "t-varies", "fn-from-flipped-forces"]  # fmt: skip


@pytest.mark.parametrize(
    "make,fragments",
    [
        (_lx(L_X / 2), ["particles.parquet", "column 'x'", "L_x = 4", "run.json",
                        "expected x wrapped into [0, L_x)"]),
        (_lx(1.0), ["particles.parquet", "column 'x'", "L_x = 1", "run.json"]),
        (_wrapped_small_lx, ["particles.parquet", "solid fraction", "L_x", "run.json"]),
        (_large_lx, ["particles.parquet", "column 'x'", "empty strip", "L_x = 32", "run.json"]),
        (_reversed_forces, ["contacts.parquet", "'fx', 'fy'", "f . l < 0", "force ON p BY q",
                            "opposite convention", "repulsive contacts (fn > 0)"]),
        (_reversed_forces_without_fn, ["contacts.parquet", "'fx', 'fy'", "opposite convention"]),
        (_duplicate_row, ["contacts.parquet", "appears 2 times", "expected each contact once"]),
        (_duplicate_swapped, ["contacts.parquet", "appears 2 times", "q, p"]),
        *IMPOSSIBLE,
    ],
    ids=["L_x-half", "L_x-1", "L_x-half-wrapped", "L_x-4x", "force-on-q-by-p",
         "force-on-q-by-p-no-fn", "duplicate-contact", "duplicate-contact-swapped",
         *IMPOSSIBLE_IDS],
)  # fmt: skip
@pytest.mark.parametrize("command", ["average", "layering"])
def test_inconsistent_run_directory_is_refused(good, tmp_path, capsys, make, fragments, command):
    run = _variant(tmp_path, good, *make(*good))
    rc, err = run_cli(capsys, tmp_path, run, command=command)
    assert rc == 2
    assert_one_line_error(err, *fragments)


@pytest.mark.parametrize(
    "make",
    [_move_flowing(1, -0.55), _move_flowing(1, 8.55), _far_contact(1.005),
     _repeat_snapshot(t_new=99.0, change="vx"), _repeat_snapshot(t_new=99.0, change="y")],
    ids=["flowing-within-a-radius", "flowing-within-a-radius-top", "contact-within-1%",
         "new-velocities", "new-positions"],
)  # fmt: skip
def test_possible_content_near_the_bounds_is_accepted(good, tmp_path, make):
    read_run(_variant(tmp_path, good, *make(*good)))


def test_the_unmodified_run_reads_and_simulator_conventions_pass(good, tmp_path):
    run = read_run(_variant(tmp_path, good))
    assert run.L_x == L_X and run.n_snapshots == 3


def test_a_few_attractive_contacts_are_accepted(good, tmp_path):
    """A damped collision ends slightly attractive (fn < 0, f . l > 0): 13 % of the contacts of
    the quick V_top = 100 run. Without fn, up to half of the contacts may be so."""
    P, C, params = good
    flip = np.arange(len(C)) % 3 == 0
    C2 = C.assign(fx=np.where(flip, -C.fx, C.fx), fy=np.where(flip, -C.fy, C.fy),
                  fn=np.where(flip, -C.fn, C.fn))  # fmt: skip
    read_run(_variant(tmp_path, good, C=C2))
    read_run(_variant(tmp_path / "b", good, C=C2.drop(columns=["fn"])))


# -------------------------------------------------------------------- options
@pytest.mark.parametrize(
    "args,fragments",
    [
        (["--window", "2", "2"], ["window 2.0 given twice", "expected each window once"]),
        (["--method", "babic", "babic"], ["method 'babic' given twice"]),
    ],
    ids=["duplicate-window", "duplicate-method"],
)
def test_bad_averaging_option_is_refused(good, tmp_path, capsys, args, fragments):
    rc, err = run_cli(capsys, tmp_path, _variant(tmp_path, good), *args)
    assert rc == 2
    assert_one_line_error(err, *fragments)


@pytest.mark.parametrize(
    "command,what", [("average", "the averaging"), ("layering", "the layering")]
)
def test_grid_above_the_memory_is_refused(good, tmp_path, capsys, monkeypatch, command, what):
    monkeypatch.setenv("GRANFLOW_MAX_MEMORY_MB", "1")
    rc, err = run_cli(capsys, tmp_path, _variant(tmp_path, good), "--dy", "0.002",
                      "--window", "1", command=command)  # fmt: skip
    assert rc == 2
    assert_one_line_error(err, what, "needs about", "GiB", "dy = 0.002", "snapshots")


# -------------------------------------------------------------------- sizes for the cell
# the cell of `good`: disk centres span 8 d (walls at y = 0 and 8), mean diameter ~1 d; the
# same rules for average and layering: 1e-3 d <= dy <= every window / slice width <= the cell
SIZES = [
    (["--dy", "9"], ["--dy", "dy = 9", "larger than the cell", "expected dy <= 8"]),
    (["--dy", "50", "--window", "100"], ["--dy", "larger than the cell"]),
    (["--dy", "1e-4"], ["--dy", "finer than 0.001", "diameter", "expected dy >= 0.00100"]),
    (["--dy", "1e-9"], ["--dy", "finer than 0.001", "diameter"]),
    (["--dy", "1e-300"], ["--dy", "finer than 0.001"]),
    (["--window", "9"], ["--window", "window W = 9.0", "wider than the cell", "W <= 8"]),
    (["--window", "1e300"], ["--window", "wider than the cell"]),
    (["--window", "0.05"], ["--window", "narrower than the grid spacing dy = 0.1", "W >= dy"]),
    (["--window", "1e-6", "--dy", "2e-3"], ["--window", "narrower than the grid spacing"]),
    (["--window", "2", "--dy", "3"], ["--window", "W = 2", "narrower than", "dy = 3"]),
]
LAYERING_ONLY = [
    (["--slice-width", "9"], ["--slice-width", "slice width b = 9.0", "wider than the cell"]),
    (["--slice-width", "1e300"], ["--slice-width", "wider than the cell"]),
    (["--slice-width", "0.01"], ["--slice-width", "narrower than the grid spacing", "b >= dy"]),
    (["--slice-width", "0.5", "--dy", "0.7"], ["--slice-width", "narrower than", "dy = 0.7"]),
]


SIZE_CASES = [(c, a, f) for c in ("average", "layering") for a, f in SIZES] + [
    ("layering", a, f) for a, f in LAYERING_ONLY
]


@pytest.mark.parametrize("command,args,fragments", SIZE_CASES,
                         ids=[f"{c} {' '.join(a)}" for c, a, _ in SIZE_CASES])  # fmt: skip
def test_size_that_makes_no_sense_for_the_cell(good, tmp_path, capsys, command, args, fragments):
    if command == "average" and "--window" not in args:
        args = [*args, "--window", "1"]
    rc, err = run_cli(capsys, tmp_path, _variant(tmp_path, good), *args, command=command)
    assert rc == 2
    assert_one_line_error(err, *fragments)


@pytest.mark.parametrize(
    "command,args",
    [
        ("average", ["--window", "8", "--dy", "8"]),  # at the bounds: accepted
        ("average", ["--window", "0.01", "--dy", "0.01"]),
        ("layering", ["--window", "8", "--slice-width", "8", "--dy", "0.5"]),
        ("layering", ["--window", "0.002", "--slice-width", "0.002", "--dy", "0.002"]),
    ],
)
def test_sizes_at_the_bounds_are_accepted(good, tmp_path, capsys, command, args):
    out = tmp_path / "o.parquet"
    assert main([command, str(_variant(tmp_path, good)), *args, "--out", str(out)]) == 0
    assert len(pd.read_parquet(out)) > 0


@pytest.mark.parametrize(
    "command,args,option",
    [
        ("average", ["--threads", "0"], "--threads"),
        ("average", ["--threads", "two"], "--threads"),
        ("average", ["--dy", "0"], "--dy"),
        ("average", ["--dy", "nan"], "--dy"),
        ("average", ["--window", "-1"], "--window"),
        ("layering", ["--slice-width", "-1"], "--slice-width"),
        ("layering", ["--window", "inf"], "--window"),
    ],
)
def test_bad_option_value_is_an_argparse_error(good, tmp_path, capsys, command, args, option):
    with pytest.raises(SystemExit) as exc:
        run_cli(capsys, tmp_path, _variant(tmp_path, good), *args, command=command)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert_one_line_error(err, f"argument {option}", "expected a")


def test_too_many_threads_are_said(good, tmp_path, capsys):
    import numba

    out = tmp_path / "p.parquet"
    rc = main(["average", str(_variant(tmp_path, good)), "--window", "1", "--threads", "999",
               "--out", str(out)])  # fmt: skip
    assert rc == 0 and out.exists()
    assert f"--threads 999 but numba has {numba.config.NUMBA_NUM_THREADS}" in (
        capsys.readouterr().err
    )


# -------------------------------------------------------------------- --out
def _symlink_to_input(tmp_path, run):
    link = tmp_path / "link.parquet"
    link.symlink_to(run / "contacts.parquet")
    return link


@pytest.mark.parametrize(
    "make_out,fragments",
    [
        (lambda t, r: r / "particles.parquet", ["is the input", "particles.parquet", "destroy"]),
        (lambda t, r: r / "run.json", ["is the input", "run.json"]),
        (lambda t, r: r / "timeseries.parquet", ["is the input", "timeseries.parquet"]),
        (_symlink_to_input, ["is the input", "contacts.parquet"]),
        (lambda t, r: r, ["is a directory", "expected a file path"]),
        (lambda t, r: t, ["is a directory"]),
        (lambda t, r: "", ["--out is empty"]),
        (lambda t, r: read_only_dir(t) / "p.parquet", ["cannot write", "writable location"]),
        (lambda t, r: r / "particles.parquet" / "p.parquet", ["is a file", "expected a dir"]),
    ],
    ids=["particles", "run.json", "timeseries", "symlink", "run-dir", "dir", "empty",
         "read-only", "below-a-file"],
)  # fmt: skip
@pytest.mark.parametrize("command", ["average", "layering"])
def test_bad_out_is_refused_before_work(good, tmp_path, capsys, make_out, fragments, command):
    run = _variant(tmp_path, good)
    (run / "timeseries.parquet").write_bytes(b"timeseries")
    out = make_out(tmp_path, run)
    rc, err = run_cli(capsys, tmp_path, run, "--out", str(out), command=command)
    assert rc == 2
    assert_one_line_error(err, "--out", *fragments)


def test_a_new_file_in_the_run_directory_is_allowed(good, tmp_path, capsys):
    run = _variant(tmp_path, good)
    before = digest(run)
    assert main(["layering", str(run), "--out", str(run / "layering.parquet")]) == 0
    after = digest(run)
    assert {k: v for k, v in after.items() if k != "layering.parquet"} == before


@pytest.mark.parametrize("kw", [{"windows": []}, {"methods": ()}])
def test_average_without_window_or_method_is_refused(good, tmp_path, kw):
    with pytest.raises(ValueError, match="expected at least one of each"):
        average(read_run(_variant(tmp_path, good)), **kw)


def test_average_prints_no_pandas_warning(good, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        df = average(read_run(_variant(tmp_path, good)), windows=(1, 2), dy=0.2)
    assert (df.L_x == L_X).all() and (df.note == "synthetic").all()
