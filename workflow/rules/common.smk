# Shared names and helpers of the study workflow (no rules here).

import os
import shutil
import sys
from pathlib import Path

R = config["results"]
V_TOPS = [f"{float(v):g}" for v in config["V_top"]]
SEEDS = [str(int(s)) for s in config["seeds"]]
AVG = config["average"]
ANALYSIS = config["analysis"]
RUN_FILES = ["run.json", "particles.parquet", "contacts.parquet", "timeseries.parquet"]
FIGURES = [
    "fig1_snapshot",
    "fig2_velocity_density",
    "fig3_energy_scale",
    "fig4_stress",
    "fig5_fluxes",
    "fig6_powers",
    "fig7_layering",
]


def _check_config():
    windows = [float(w) for w in AVG["windows"]]
    ref = ANALYSIS["reference"]
    problems = []
    if float(ref["window"]) not in windows:
        problems.append(f"analysis.reference.window = {ref['window']} is not in average.windows")
    if ref["method"] not in AVG["methods"]:
        problems.append(f"analysis.reference.method = {ref['method']} is not in average.methods")
    if float(ANALYSIS["figure_window"]) not in windows:
        problems.append(f"analysis.figure_window = {ANALYSIS['figure_window']} is not in average.windows")
    if "artoni" not in AVG["methods"]:
        problems.append("average.methods must include artoni (the figures and checks use it)")
    if problems:
        raise ValueError("invalid config: " + "; ".join(problems))


_check_config()

# The rules call the `granflow` CLI of the Python environment that runs snakemake (e.g. .venv),
# also when that environment is not activated.
if shutil.which("granflow") is None:
    os.environ["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"


wildcard_constraints:
    V=r"[-+0-9.eE]+",
    seed=r"[0-9]+",


def res(step, key):
    """threads / mem_mb / runtime (minutes) of a step, from config['resources']."""
    return config["resources"][step][key]


def run_dir(wildcards):
    return f"{R}/runs/V{wildcards.V}/seed{wildcards.seed}"


def run_inputs(wildcards):
    """The files of one run directory, by name (run, particles, contacts, timeseries)."""
    base = run_dir(wildcards)
    return {f.split(".")[0]: f"{base}/{f}" for f in RUN_FILES}


def simulate_sets(wildcards, threads):
    """`--set key=value ...` of one run: the config's simulate section, V_top, seed, threads."""
    items = dict(config["simulate"], V_top=wildcards.V, seed=wildcards.seed, threads=threads)
    return "--set " + " ".join(f"{k}={'null' if v is None else v}" for k, v in items.items())


def all_runs(pattern):
    return expand(pattern, R=R, V=V_TOPS, seed=SEEDS)


def all_outputs():
    tables = ["profiles", "scale_dependence", "layering", "dissipation_checks"]
    figs = expand(
        "{R}/figures/{fig}_V{V}.{ext}", R=R, fig=FIGURES, V=V_TOPS, ext=["png", "pdf"]
    )
    return (
        [f"{R}/tables/{t}.parquet" for t in tables]
        + figs
        + [f"{R}/figures/checks_summary.{ext}" for ext in ("png", "pdf")]
    )
