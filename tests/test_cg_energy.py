"""The coarse-grained dissipation fields D, D_n, D_t, D_slip, E_el (issue 25 item 3).

Against the naive reference of tests/cg_reference.py (shares no code with granflow.cg), the
exact sum rule (the integral of D over the cell is the cell's total dissipated power) and the
reader's rules for the optional energy columns.
"""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from cg_reference import reference  # noqa: E402
from cg_synthetic import shear_run  # noqa: E402

from granflow import schema  # noqa: E402
from granflow.cg import average  # noqa: E402
from granflow.cg.fields import ENERGY_FIELDS  # noqa: E402
from granflow.rundir import RunDirError, read_run  # noqa: E402

ENERGY = tuple(schema.CONTACT_ENERGY_COLUMNS)


def with_energy(run_dir, seed=3, keep=None):
    """Give every contact of ``run_dir`` random non-negative energy terms (zero where
    ``keep(contacts, particles)`` is False); returns the contacts table."""
    rng = np.random.default_rng(seed)
    f = Path(run_dir) / schema.CONTACTS
    C = pd.read_parquet(f)
    n = len(C)
    for name in ENERGY:
        C[name] = rng.uniform(0.0, 2.0, n)
    C["power_slip"] = rng.normal(0.5, 1.0, n)  # sliding terms of either sign at a snapshot
    if keep is not None:
        P = pd.read_parquet(Path(run_dir) / schema.PARTICLES)
        ok = keep(C, P)
        for name in ENERGY:
            C[name] = np.where(ok, C[name], 0.0)
    C.to_parquet(f, index=False)
    return C


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    run = shear_run(tmp_path_factory.mktemp("energy"), n=25, L_x=5.0, H=5.0, gamma_dot=1.0,
                    y_ref=2.5, n_snapshots=3, seed=7, contacts_per_snapshot=20,
                    cutoff=1.5)  # fmt: skip
    with_energy(run)
    return run


@pytest.mark.parametrize("kernel", ["heaviside", "lucy"])
def test_energy_fields_agree_with_naive_reference(small_run, kernel):
    df = average(read_run(small_run), windows=(1.0, 2.0), methods=("babic", "artoni"),
                 kernel=kernel)  # fmt: skip
    for W in (1.0, 2.0):
        for method in ("babic", "artoni"):
            got = df[(df.window == W) & (df.method == method)]
            ref = reference(small_run, W, method, kernel)
            for name in ENERGY_FIELDS:
                a = got[name].to_numpy()
                b = np.asarray(ref[name], dtype=float)
                scale = np.nanmax(np.abs(b))
                assert scale > 0, name
                ok = np.isclose(a, b, rtol=1e-12, atol=1e-12 * scale, equal_nan=True)
                assert ok.all(), (name, W, method, np.nanmax(np.abs(a - b)) / scale)
                se = got[f"{name}_se"].to_numpy()[np.isfinite(a)]
                assert np.isfinite(se).all() and (se >= 0).all() and (se > 0).any(), name


def test_dissipation_integrates_to_the_cells_dissipated_power(tmp_path):
    """With a Heaviside window every disk's weight integrates to 1/L_x over the grid (contacts
    away from the grid ends), so L_x * integral of D dy is the snapshot mean of the summed
    contact powers, channel by channel, to round-off."""
    H, L_x, W = 20.0, 12.0, 2.0
    run = shear_run(tmp_path, n=150, L_x=L_x, H=H, n_snapshots=5, seed=4,
                    contacts_per_snapshot=120)  # fmt: skip

    def inside(C, P):
        y = P.set_index(["snapshot", "id"])["y"]
        yp = y.loc[list(zip(C.snapshot, C.p, strict=True))].to_numpy()
        yq = y.loc[list(zip(C.snapshot, C.q, strict=True))].to_numpy()
        return (np.minimum(yp, yq) > W) & (np.maximum(yp, yq) < H - W)

    C = with_energy(run, keep=inside)
    assert (C.power_n > 0).sum() > 100
    df = average(read_run(run), windows=(W,), methods=("artoni",))
    dy = 0.1
    S = C.snapshot.nunique()
    for field, cols in (("D_n", ["power_n"]), ("D_t", ["power_t"]), ("D_slip", ["power_slip"]),
                        ("D", ["power_n", "power_t", "power_slip"]),
                        ("E_el", ["energy_n", "energy_t"])):  # fmt: skip
        total = C[cols].to_numpy().sum() / S
        assert L_x * df[field].sum() * dy == pytest.approx(total, rel=1e-12), field


def test_gamma_minus_D_is_the_conversion_rate_less_D(small_run):
    df = average(read_run(small_run), windows=(2.0,), methods=("babic", "artoni"))
    a = df[df.method == "artoni"]
    b = df[df.method == "babic"]
    assert np.allclose(a.gamma_minus_D, a.gamma_k + a.gamma_gamma - a.D, rtol=0, atol=1e-12)
    assert np.allclose(b.gamma_minus_D, b.gamma_k - b.D, rtol=0, atol=1e-12)
    # the dissipation fields do not depend on the fluctuation decomposition
    for name in ("D", "D_n", "D_slip", "E_el"):
        assert np.array_equal(a[name].to_numpy(), b[name].to_numpy()), name


def test_a_run_without_energy_columns_has_no_dissipation_fields(tmp_path):
    run = shear_run(tmp_path, n=25, L_x=5.0, H=5.0, n_snapshots=2, seed=1,
                    contacts_per_snapshot=10, cutoff=1.5)  # fmt: skip
    r = read_run(run)
    assert r.energy is None
    df = average(r, windows=(1.0,), methods=("artoni",))
    assert not set(ENERGY_FIELDS) & set(df.columns)
    assert "gamma_k" in df.columns


def test_some_energy_columns_without_the_others_are_refused(tmp_path):
    run = shear_run(tmp_path, n=25, L_x=5.0, H=5.0, n_snapshots=2, seed=1,
                    contacts_per_snapshot=10, cutoff=1.5)  # fmt: skip
    C = with_energy(run).drop(columns=["energy_t"])
    C.to_parquet(Path(run) / schema.CONTACTS, index=False)
    with pytest.raises(RunDirError, match=r"contacts.parquet.*'energy_t'.*all of"):
        read_run(run)


def test_a_negative_dashpot_power_is_refused(tmp_path):
    run = shear_run(tmp_path, n=25, L_x=5.0, H=5.0, n_snapshots=2, seed=1,
                    contacts_per_snapshot=10, cutoff=1.5)  # fmt: skip
    C = with_energy(run)
    C.loc[3, "power_n"] = -1.0
    C.to_parquet(Path(run) / schema.CONTACTS, index=False)
    with pytest.raises(RunDirError, match=r"column 'power_n' holds negative values"):
        read_run(run)
