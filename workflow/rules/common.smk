# Shared names and helpers of the study workflow (no rules here).

import os
import shlex
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

R = config["results"]
#: the engine of the simulations, granflow's DEM or LAMMPS (docs/workflow.md#engines)
ENGINE = config.get("engine", "granflow")
#: `lammps: {executable, launcher}`: your own LAMMPS, rank launcher (docs/workflow.md#engines)
LAMMPS = config.get("lammps") or {}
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
    "fig8_shear_balance",
    "fig9_tc_tcs",
    "fig10_cascade",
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
    rheo = config.get("rheology")
    if rheo:
        if float(rheo["window"]) not in windows:
            problems.append(f"rheology.window = {rheo['window']} is not in average.windows")
        if rheo["method"] not in AVG["methods"]:
            problems.append(f"rheology.method = {rheo['method']} is not in average.methods")
    if "artoni" not in AVG["methods"]:
        problems.append("average.methods must include artoni (the figures and checks use it)")
    # a key must be a V_top; one outside the sweep is unused (a sweep restricted with
    # `--config 'V_top=[10]'` keeps the config file's entries for the other V_top)
    for key in config.get("simulate_by_V_top") or {}:
        try:
            float(key)
        except ValueError:
            problems.append(
                f"simulate_by_V_top: {key!r} is not a number; expected a V_top value as key"
            )
    return problems


def _check_names():
    """Sweep points that name the same run after formatting (`V_top: [10, "10"]`, two V_top
    equal to 6 significant digits, `seeds: [1, "1"]`, two `simulate_by_V_top` keys of one
    V_top) and a V_top its run directory name does not hold (the simulator gets that name)."""
    problems = []
    for key, values, names, prefix in (("V_top", config["V_top"], V_TOPS, "V"),
                                       ("seeds", config["seeds"], SEEDS, "seed")):
        by_name = {}
        for value, name in zip(values, names):
            by_name.setdefault(name, []).append(value)
        problems += [
            f"{key}: {' and '.join(repr(v) for v in vs)} name the same run ({prefix}{name}); "
            "expected distinct values"
            for name, vs in by_name.items() if len(vs) > 1
        ]
    problems += [
        f"V_top = {v!r} would run as V_top = {name} (the run directory V{name} holds 6 "
        f"significant digits, and the simulator gets them); expected a V_top of at most 6 "
        "significant digits"
        for v, name in zip(config["V_top"], V_TOPS)
        if V_TOPS.count(name) == 1 and float(name) != float(v)
    ]
    by_value = {}
    for key in config.get("simulate_by_V_top") or {}:
        try:
            by_value.setdefault(f"{float(key):g}", []).append(key)
        except ValueError:
            pass  # named by _check_config
    problems += [
        f"simulate_by_V_top: keys {' and '.join(repr(k) for k in keys)} are the same V_top; "
        "expected each V_top once"
        for keys in by_value.values() if len(keys) > 1
    ]
    return problems


def _check_results():
    """`results` must be a directory that can be written, and one of its own: not the root,
    the home directory, the repository or a directory above it (their files would mix with
    the study's, and a `snakemake --delete-all-output` would reach them)."""
    from granflow._io import OutputPathError, check_output_dir

    try:
        check_output_dir(R, "results")
    except OutputPathError as exc:
        return [str(exc)]
    where = Path(R).resolve()
    repo = Path(workflow.main_snakefile).resolve().parent
    if where == Path(where.anchor) or where == Path.home().resolve() or where in (repo, *repo.parents):
        return [
            f"results = {R!r} is {str(where)!r}, the root, the home directory, the repository or "
            "a directory above it; expected a directory of the study's own (e.g. 'results')"
        ]
    return []


def _check_sweep():
    """Before any job: every sweep point's `granflow simulate --set ...` through the simulator's
    own validation (granflow.config.make_config), `average.extra_args` through `granflow
    average`'s parser, and each window against the tallest cell the parameters allow
    (granflow.config.max_cell_height); a key given twice in a --configfile is refused."""
    import shlex

    from granflow.cg.cli import _average_parser
    from granflow.config import ConfigError, load_yaml, make_config, max_cell_height
    from granflow.dem.cli import parse_overrides

    problems = []
    try:
        for f in workflow.config_settings.configfiles:
            load_yaml(f)
    except ConfigError as exc:
        problems.append(str(exc))
    tallest = 0.0
    failed = {}  # message -> runs
    for v, v_text in zip(config["V_top"], V_TOPS):
        for s in SEEDS:
            sets = simulate_sets(SimpleNamespace(V=v_text, seed=s), res("simulate", "threads"))
            try:
                cfg = make_config(parse_overrides([shlex.split(sets)[1:]]))
            except ConfigError as exc:
                where = f"V_top = {v!r}" if "'V_top'" in str(exc) else "simulate"
                failed.setdefault(f"{where}: {exc}", []).append(f"V{v_text}/seed{s}")
                continue
            tallest = max(tallest, max_cell_height(cfg))
    problems += [f"{msg} (runs {', '.join(runs)})" for msg, runs in failed.items()]
    problems += _check_engine(cfg if not failed else None)
    for w in AVG["windows"]:
        if tallest and float(w) > tallest:
            problems.append(
                f"average.windows: W = {w} is wider than any cell of these runs can be (at most "
                f"{tallest:.4g} d high, at solid fraction 0.05); expected W below that"
            )
    parser = _average_parser()

    def refuse(message):
        raise ValueError(message)

    parser.error = refuse
    own = ("--window", "--method", "--kernel", "--threads", "--out")
    try:
        extra = shlex.split(AVG.get("extra_args", ""))
        taken = [a for a in extra if a.split("=")[0] in own]
        if taken:
            problems.append(
                f"average.extra_args: {taken[0]} is set by the workflow (average.windows, "
                "methods, kernel, resources); expected other `granflow average` options"
            )
        parser.parse_args(["RUN", "--out", "OUT", *extra])
    except ValueError as exc:
        problems.append(f"average.extra_args = {AVG.get('extra_args')!r}: {exc}")
    return problems

def _check_engine(cfg):
    """`engine: lammps`: LAMMPS installed (the extra named otherwise) and parameters it can
    run (granflow.engines.lammps.check_config on one sweep point's parameters)."""
    if ENGINE != "lammps":
        return []
    from granflow.config import ConfigError
    from granflow.engines.lammps import check_config, find_lammps, launcher_command

    try:
        find_lammps(LAMMPS.get("executable"))
        if LAMMPS.get("launcher") is not None:
            launcher_command(LAMMPS["launcher"], 1)
        if cfg is not None:
            check_config(cfg)
    except ConfigError as exc:
        return [f"engine: lammps: {exc}"]
    return []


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


def simulate_by_V_top(v):
    """The `simulate_by_V_top` entry of V_top = v (keys compared as numbers), or {}; a key
    that is not a number matches nothing (`_check_config` reports it)."""
    for key, sets in (config.get("simulate_by_V_top") or {}).items():
        try:
            if float(key) == float(v):
                return sets
        except ValueError:
            continue
    return {}


def init_state_of(v):
    """The `init_state` file of the runs of V_top = v ([] if they start from the lattice)."""
    path = dict(config["simulate"], **simulate_by_V_top(v)).get("init_state")
    return [path] if path else []


#: the relaxation runs of the `relaxed_states` target (schema: `relax`)
RELAX = config.get("relax") or {"V_top": [], "seed": 1, "simulate": {}, "state_times": []}


def relax_sets(wildcards, threads):
    """`--set ...` of the relaxation run of one V_top: the study's simulate settings for that
    V_top without its init_state, then the config's `relax.simulate`."""
    items = dict(config["simulate"], **simulate_by_V_top(wildcards.V))
    items.pop("init_state", None)
    items.update(RELAX["simulate"], V_top=wildcards.V, seed=RELAX["seed"], threads=threads)
    return "--set " + " ".join(
        shlex.quote(f"{k}={'null' if v is None else v}") for k, v in items.items()
    )


def simulate_sets(wildcards, threads):
    """`--set key=value ...` of one run: the config's simulate section, its simulate_by_V_top
    entry for this V_top, V_top, seed, threads."""
    items = dict(config["simulate"], **simulate_by_V_top(wildcards.V), V_top=wildcards.V,
                 seed=wildcards.seed, threads=threads)  # fmt: skip
    return "--set " + " ".join(
        shlex.quote(f"{k}={'null' if v is None else v}") for k, v in items.items()
    )


def simulate_args(wildcards, threads):
    """The arguments of `granflow simulate` after --out: `simulate_sets`, and with
    `engine: lammps` the engine with one MPI rank per thread of the rule (granflow's own
    command is unchanged)."""
    sets = simulate_sets(wildcards, threads)
    if ENGINE == "lammps":
        own = [(f"--{opt}", LAMMPS.get(key)) for opt, key in (("lmp", "executable"),
                                                              ("launcher", "launcher"))]
        extra = "".join(f" {opt} {shlex.quote(v)}" for opt, v in own if v is not None)
        return f"{sets} --engine lammps --ranks {threads}{extra}"
    return sets


#: `average.extra_args`, each word quoted for the shell
AVG_EXTRA = " ".join(shlex.quote(a) for a in shlex.split(AVG.get("extra_args", "")))

_problems = _check_results() + _check_config() + _check_names() + _check_sweep()
if _problems:
    raise ValueError("invalid config: " + "; ".join(_problems))


def all_runs(pattern):
    return expand(pattern, R=R, V=V_TOPS, seed=SEEDS)


RHEOLOGY_FIGURES = ["rheology_mu_I", "rheology_nu_I", "rheology_dissipation_I"]


def all_outputs():
    if config.get("rheology"):
        return [f"{R}/tables/rheology.parquet", f"{R}/tables/rheology_fits.parquet"] + expand(
            "{R}/figures/{fig}.{ext}", R=R, fig=RHEOLOGY_FIGURES, ext=["png", "pdf"]
        )
    tables = ["profiles", "scale_dependence", "layering", "dissipation_checks"]
    figs = expand(
        "{R}/figures/{fig}_V{V}.{ext}", R=R, fig=FIGURES, V=V_TOPS, ext=["png", "pdf"]
    )
    return (
        [f"{R}/tables/{t}.parquet" for t in tables]
        + figs
        + [f"{R}/figures/checks_summary.{ext}" for ext in ("png", "pdf")]
    )
