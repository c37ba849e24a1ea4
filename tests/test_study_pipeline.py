"""The workflow's file-level steps on fake run directories and synthetic per-run tables."""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granflow.study import pipeline

sys.path.insert(0, str(Path(__file__).parent))

from study_synthetic import synthetic_layering, synthetic_profiles, synthetic_series  # noqa: E402

ANALYSIS = {"bulk_margin": 15, "wall_zone": 10, "edge": 1,
            "reference": {"method": "artoni", "window": 1}, "figure_window": 2,
            "layering_zone": 10}  # fmt: skip


def _fake_run(path, y_top, n=50, L_x=20.0, seed=1, v_top=10.0, n_snapshots=2):
    rng = np.random.default_rng(1)
    path.mkdir(parents=True)
    params = {"L_x": L_x, "seed": seed, "parameters": {"V_top": v_top}}
    (path / "run.json").write_text(json.dumps(params))
    tau = 0.3  # synthetic_walls: mu P
    noise = 0.01 * rng.standard_normal((3, 64))
    pd.DataFrame({"t": np.arange(64.0), "F_shear_top": -tau * L_x + noise[0],
                  "P_w": 1.0 + noise[1], "H": 40.0, "ke_trans": 100.0 + noise[2],
                  "ke_rot": 1.0}).to_parquet(path / "timeseries.parquet")  # fmt: skip
    rows = []
    for snap in range(n_snapshots):
        kind = np.r_[np.zeros(n), np.ones(10), 2 * np.ones(10)].astype("int8")
        y = np.r_[rng.uniform(1, y_top - 1, n), np.zeros(10), np.full(10, y_top + 0.1 * (snap % 2))]
        rows.append(pd.DataFrame({"snapshot": snap, "t": float(snap), "kind": kind,
                                  "x": rng.uniform(0, L_x, kind.size), "y": y, "vx": y,
                                  "vy": rng.normal(0.0, 0.1, kind.size), "radius": 0.5,
                                  "mass": 1.0}))  # fmt: skip
    pd.concat(rows).to_parquet(path / "particles.parquet")
    return path


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("study")
    runs, profs, lays = [], [], []
    series = []
    for s in (1, 2):
        run = _fake_run(tmp / f"runs/V10/seed{s}", 40.0, seed=s, n_snapshots=64)
        series.append(tmp / f"series/V10_seed{s}.parquet")
        series[-1].parent.mkdir(exist_ok=True)
        synthetic_series(10.0, s, n_snapshots=64, L_x=20.0).to_parquet(series[-1])
        prof = tmp / f"profiles/V10_seed{s}.parquet"
        lay = tmp / f"layering/V10_seed{s}.parquet"
        prof.parent.mkdir(exist_ok=True)
        lay.parent.mkdir(exist_ok=True)
        synthetic_profiles(10.0, s).drop(columns="y_top").to_parquet(prof)
        synthetic_layering(10.0, s).drop(columns="y_top").to_parquet(lay)
        runs.append(run)
        profs.append(prof)
        lays.append(lay)
    t = tmp / "tables"
    pipeline.build_profiles(profs, runs, t / "profiles.parquet")
    pipeline.build_scale_dependence(t / "profiles.parquet", t / "scale.parquet", ANALYSIS)
    pipeline.build_dissipation_checks(t / "profiles.parquet", series, runs, t / "checks.parquet",
                                      ANALYSIS)  # fmt: skip
    pipeline.build_layering(lays, runs, t / "layering.parquet", ANALYSIS)
    return tmp, runs


def test_tables_written_with_y_top(study):
    tmp, _ = study
    prof = pd.read_parquet(tmp / "tables/profiles.parquet")
    # y_top: mean height of the top-wall disks over the snapshots (40 and 40.1 in turn)
    assert prof["y_top"].to_numpy() == pytest.approx(40.05)
    for name in ("scale", "checks", "layering"):
        assert len(pd.read_parquet(tmp / f"tables/{name}.parquet")) > 0


@pytest.mark.parametrize(
    "name",
    ["fig1_snapshot", "fig2_velocity_density", "fig3_energy_scale", "fig4_stress",
     "fig5_fluxes", "fig6_powers", "fig7_layering", "fig8_shear_balance", "fig9_tc_tcs",
     "checks_summary"],
)  # fmt: skip
def test_every_figure(study, name):
    tmp, runs = study
    t = tmp / "tables"
    inputs = {"profiles": t / "profiles.parquet", "scale": t / "scale.parquet",
              "layering": t / "layering.parquet", "checks": t / "checks.parquet",
              "run_dir": runs[0]}  # fmt: skip
    out = [tmp / f"figures/{name}.png", tmp / f"figures/{name}.pdf"]
    pipeline.build_figure(name, 10.0, out, ANALYSIS, **inputs)
    assert all(p.stat().st_size > 1000 for p in out)


def test_unknown_figure(study):
    with pytest.raises(ValueError, match="unknown figure"):
        pipeline.build_figure("fig10", 10.0, [], ANALYSIS)


@pytest.mark.parametrize("ledger", ["absent", "null", "present"])
def test_wall_reads_the_production_ledger_only_where_run_json_has_one(tmp_path, ledger):
    """run.json's ``energy_ledger``: absent (a run from before the ledger), null (the LAMMPS
    engine writes no ledger) or a dict: only the last gives the wall summary a ledger."""
    run = _fake_run(tmp_path / "run", 40.0)
    params = json.loads((run / "run.json").read_text())
    production = {"work_in": 3.0, "dissipated": 2.9, "closes": True}
    if ledger != "absent":
        params["energy_ledger"] = None if ledger == "null" else {"production": production}
    (run / "run.json").write_text(json.dumps(params))
    (v_top, seed), wall = pipeline._wall(run)
    assert (v_top, seed) == (10.0, 1)
    np.testing.assert_allclose(wall["wall_power"], 0.3 * 10.0, rtol=0.01)
    if ledger == "present":
        assert wall["ledger"] == production
    else:
        assert "ledger" not in wall
