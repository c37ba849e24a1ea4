"""The study workflow: `snakemake --lint`, a bad config, and the quick config end to end.

The end-to-end test runs workflow/config/quick.yaml into a temporary working directory with 2
cores and asserts on the produced tables: every documented column present, no NaN in the bulk,
and the checks table in its three states (granflow.study.dissipation.CHECKS,
docs/workflow.md). It is skipped only while the simulator or averaging CLI (granflow.dem.cli,
granflow.cg.cli) cannot be imported.
"""

import importlib
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from granflow.study import dissipation, layering, scale_dependence
from granflow.study.regions import FIELDS, SE_FIELDS, Regions
from granflow.study.stats import STATES

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "workflow" / "config" / "quick.yaml"


def _missing_clis() -> list[str]:
    missing = []
    for mod in ("granflow.dem.cli", "granflow.cg.cli"):
        try:
            importlib.import_module(mod)
        except ImportError as exc:
            missing.append(f"{mod} ({exc})")
    return missing


def snakemake(*args, cwd=ROOT, timeout=600):
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"), *args]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def test_lint_is_clean():
    proc = snakemake("--lint")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Congratulations, your workflow is in a good condition!" in proc.stdout + proc.stderr


def test_bad_config_names_the_key(tmp_path):
    cfg = yaml.safe_load(QUICK.read_text())
    cfg["average"]["kernel"] = "box"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    proc = snakemake("-n", "--configfile", str(bad), "--directory", str(tmp_path))
    assert proc.returncode != 0
    out = proc.stdout + proc.stderr
    assert "kernel" in out and "'box' is not one of" in out
    cfg = yaml.safe_load(QUICK.read_text())
    cfg["seeds_typo"] = [1]
    bad.write_text(yaml.safe_dump(cfg))
    proc = snakemake("-n", "--configfile", str(bad), "--directory", str(tmp_path))
    assert proc.returncode != 0 and "seeds_typo" in proc.stdout + proc.stderr


def run_end_to_end(configfile: Path, work: Path):
    """`snakemake -j2` of ``configfile`` in ``work`` (skipped while the CLIs cannot be
    imported): ``(work, results root, config, wall seconds)``."""
    missing = _missing_clis()
    if missing:
        pytest.skip(f"simulator/averaging not importable yet: {', '.join(missing)}")
    t0 = time.perf_counter()
    # The timeout only guards against a hang: run time is a benchmark's business, not a test's.
    proc = snakemake("-j2", "--configfile", str(configfile), "--directory", str(work),
                     timeout=1800)  # fmt: skip
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-8000:]
    cfg = yaml.safe_load(configfile.read_text())
    print(f"{configfile.name} workflow: {wall:.1f} s")
    return work, work / cfg["results"], cfg, wall


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    return run_end_to_end(QUICK, tmp_path_factory.mktemp("quick"))


def test_quick_outputs_hold_every_run(quick):
    """Each run's directory is complete and its snapshots reach every per-run table: the
    averaged profiles (every window and method, finite in the bulk), the region series (one
    row per snapshot, region, window and method), the layering profile; every figure file is
    an image with content (the figures' data are checked in tests/test_study_figures.py)."""
    import json

    from matplotlib.image import imread

    _, res, cfg, _ = quick
    windows, methods = cfg["average"]["windows"], cfg["average"]["methods"]
    for v in cfg["V_top"]:
        for s in cfg["seeds"]:
            run = res / f"runs/V{v:g}/seed{s}"
            meta = json.loads((run / "run.json").read_text())
            assert meta["complete"] is True
            n_snap = meta["production"]["n_snapshots"]
            snaps = pd.read_parquet(run / "particles.parquet", columns=["snapshot"])
            assert snaps["snapshot"].nunique() == n_snap > 0
            prof = pd.read_parquet(res / f"profiles/V{v:g}_seed{s}.parquet")
            pairs = set(zip(prof["window"].astype(float), prof["method"], strict=True))
            assert pairs == {(float(w), m) for w in windows for m in methods}
            assert (prof["n_snapshots"] == n_snap).all()
            mid = prof[(prof.y > 0.3 * prof.y.max()) & (prof.y < 0.7 * prof.y.max())]
            assert np.isfinite(mid[["vx", "nu", "T_yx", "T_yy"]].to_numpy()).all()
            # a solid fraction: positive, below the densest packing of disks, pi / sqrt(12)
            assert ((mid["nu"] > 0) & (mid["nu"] < np.pi / np.sqrt(12))).all()
            series = pd.read_parquet(res / f"series/V{v:g}_seed{s}.parquet")
            per = series.groupby(["window", "method", "region"])["snapshot"].nunique()
            assert (per == n_snap).all() and len(per) >= len(windows) * len(methods)
            lay = pd.read_parquet(res / f"layering/V{v:g}_seed{s}.parquet")
            assert len(lay) > 0 and np.isfinite(lay.select_dtypes("number").to_numpy()).any()
        for fig in ("fig1_snapshot", "fig2_velocity_density", "fig3_energy_scale", "fig4_stress",
                    "fig5_fluxes", "fig6_powers", "fig7_layering", "fig8_shear_balance",
                    "fig9_tc_tcs"):  # fmt: skip
            image = imread(res / f"figures/{fig}_V{v:g}.png")
            assert image.shape[0] > 100 and image.shape[1] > 100
            assert image[..., :3].std() > 0.01  # not a blank canvas
            assert (res / f"figures/{fig}_V{v:g}.pdf").read_bytes().startswith(b"%PDF")
    assert imread(res / "figures/checks_summary.png")[..., :3].std() > 0.01


def test_report_captions_are_valid_restructuredtext():
    """Every caption of the workflow report renders without a docutils warning (an unescaped
    |x| is a substitution reference, a lone * an emphasis start)."""
    import io
    import re

    import docutils.core

    for caption in sorted((ROOT / "workflow" / "report").glob("*.rst")):
        text = re.sub(r"\{\{.*?\}\}", "X", caption.read_text())  # the Jinja fields
        warnings = io.StringIO()
        docutils.core.publish_string(text, writer_name="html", settings_overrides={
            "warning_stream": warnings, "report_level": 2})  # fmt: skip
        assert warnings.getvalue() == "", f"{caption.name}: {warnings.getvalue()}"


def test_quick_report(quick):
    work = quick[0]
    proc = snakemake(
        "--configfile", str(QUICK), "--directory", str(work), "--report", "report.html"
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "Undefined substitution" not in proc.stderr, proc.stderr[-4000:]
    assert (work / "report.html").stat().st_size > 10_000


def _bulk(df, regions):
    return df[regions.mask("bulk", df["y"].to_numpy(), df["y_top"].to_numpy())]


def test_quick_profiles_table(quick):
    _, res, cfg, _ = quick
    prof = pd.read_parquet(res / "tables/profiles.parquet")
    cols = ["y", "window", "kernel", "method", "V_top", "seed", "n_snapshots", "stat", "n_seeds"]
    missing = [c for c in cols + ["y_top"] + FIELDS + SE_FIELDS if c not in prof.columns]
    assert not missing, missing
    assert set(prof["stat"]) == {"run", "mean", "std"}
    n_runs = prof[prof.stat == "run"].groupby(["V_top", "seed"]).ngroups
    assert n_runs == len(cfg["V_top"]) * len(cfg["seeds"])
    bulk = _bulk(prof, Regions.from_config(cfg["analysis"]))
    assert len(bulk) > 0
    nan = bulk[FIELDS + SE_FIELDS].isna().sum()
    assert not nan.any(), nan[nan > 0]


def test_quick_scale_dependence(quick):
    _, res, cfg, _ = quick
    sd = pd.read_parquet(res / "tables/scale_dependence.parquet")
    assert list(sd.columns) == scale_dependence.COLUMNS
    assert set(sd["field"]) == {"eps", "Tk_xx"}
    assert set(sd["stat"]) == {"profile", "bulk_mean", "bulk_max_abs", "max_abs"}
    bulk = _bulk(sd[sd.stat == "profile"], Regions.from_config(cfg["analysis"]))
    assert len(bulk) > 0 and bulk[["k_minus_1_pct", "k_minus_1_pct_se"]].notna().all().all()
    summary = sd[sd.stat != "profile"]
    assert summary["k_minus_1_pct"].notna().all()
    ref = summary[(summary.method == "artoni") & (summary.window == 1.0)]
    np.testing.assert_allclose(ref["k_minus_1_pct"], 0.0, atol=1e-9)


def test_quick_layering(quick):
    _, res, cfg, _ = quick
    lt = pd.read_parquet(res / "tables/layering.parquet")
    assert list(lt.columns) == layering.COLUMNS
    prof = _bulk(lt[lt.row == "profile"], Regions.from_config(cfg["analysis"]))
    assert len(prof) > 0 and prof[list(layering.ESTIMATES)].notna().all().all()
    rms = lt[lt.row == "rms"]
    assert len(rms) == 3 * len(cfg["V_top"])
    assert rms[["rms_line_window", "rms_slice_window"]].notna().all().all()


def test_quick_dissipation_checks(quick):
    """The checks table: every run and seed mean, value, error, z, three-state status. The
    identities must not fail; Babic's kinetic mismatch must (the paper's point); the physics
    checks of these short runs may be unresolved or fail, and are printed."""
    _, res, cfg, _ = quick
    checks = pd.read_parquet(res / "tables/dissipation_checks.parquet")
    assert list(checks.columns) == dissipation.COLUMNS
    runs = checks[checks.stat == "run"]
    assert runs.groupby(["V_top", "seed"]).ngroups == len(cfg["V_top"]) * len(cfg["seeds"])
    mean = checks[checks.stat == "mean"]
    assert (mean["n_seeds"] == len(cfg["seeds"])).all()
    assert set(dissipation.CHECKS) <= set(checks["check"])
    rated = checks[checks["status"].notna()]
    assert set(rated["status"]) <= set(STATES) and set(rated["check"]) <= set(dissipation.CHECKS)
    assert rated[["value", "se"]].notna().all().all()
    with pd.option_context("display.width", 200, "display.max_rows", 400):
        show = mean[mean["status"].notna() & mean["method"].isin(["artoni", "-"])]
        print(show[["V_top", "window", "check", "kind", "value", "se", "status"]].to_string())
    ident = mean[(mean["kind"] == "identity") & mean["status"].notna()]
    assert not (ident["status"] == "fail").any(), ident[ident["status"] == "fail"].to_string()
    top = max(float(v) for v in cfg["V_top"])
    babic = mean[(mean.check == "mismatch_k") & (mean.method == "babic") & (mean.V_top == top)]
    assert (babic["status"] == "fail").all(), babic.to_string()
    budget = runs[runs.check == "energy_budget"]
    assert budget["window"].isna().all() and len(budget) == len(cfg["V_top"]) * len(cfg["seeds"])
