"""The workflow refuses a bad config when the Snakefile is parsed, before the first job: every
sweep point's simulate parameters go through the simulator's own validation, the averaging
options through `granflow average`'s parser, each window against the tallest possible cell;
YAML errors name the file and line, a key given twice is refused. A dry run shows it."""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent))

from bad_input import digest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "workflow" / "config" / "quick.yaml"


def dry_run(tmp_path, *args):
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"), "-n",
           "--directory", str(tmp_path), *args]  # fmt: skip
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    return proc.returncode, proc.stdout + proc.stderr


def quick_with(tmp_path, change) -> Path:
    cfg = yaml.safe_load(QUICK.read_text())
    change(cfg)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _set(section, key, value):
    def change(cfg):
        (cfg if section is None else cfg[section])[key] = value

    return change


CASES = [
    (_set("simulate", "t_prodution", 24), ["unknown parameter 't_prodution'", "simulate"]),
    (_set("simulate", "N", "abc"), ["parameter 'N' must be an integer", "'abc'"]),
    (_set(None, "V_top", [1e5]), ["V_top", "must be a number in [-10000, 10000]", "100000"]),
    (_set(None, "V_top", [float("nan")]), ["V_top", "nan"]),
    (_set("simulate", "dt", 0.01), ["parameter 'dt' must be in (0,"]),
    (_set("average", "windows", [1, 2, 500]), ["average.windows", "W = 500",
                                               "wider than any cell"]),
    (_set("average", "extra_args", "--bogus 3"), ["average.extra_args", "--bogus"]),
    (_set("average", "extra_args", "--dy -1"), ["average.extra_args", "argument --dy",
                                                "expected a positive number"]),
    (_set("average", "extra_args", "--window 3"), ["average.extra_args", "--window",
                                                   "set by the workflow"]),
    (_set("average", "extra_args", "--dy 0.1 ; touch PWNED"), ["average.extra_args",
                                                               "unrecognized arguments"]),
    (_set(None, "simulate_by_V_top", {"fast": {"t_production": 48}}), ["simulate_by_V_top",
                                                                       "'fast'", "not a number"]),
    (_set(None, "simulate_by_V_top", {10: {"t_production": -4}}), ["t_production",
                                                                   "V10/seed1"]),
    # sweep points that name the same run after formatting
    (_set(None, "V_top", [10, "10"]), ["V_top: 10 and '10' name the same run (V10)"]),
    (_set(None, "V_top", [1, 1.0000001]), ["V_top: 1 and 1.0000001 name the same run (V1)"]),
    (_set(None, "V_top", [100, "100.00000004", 3]), ["V_top: 100 and '100.00000004'",
                                                    "(V100)"]),
    (_set(None, "V_top", ["1e1", 10]), ["V_top: '1e1' and 10", "(V10)"]),
    (_set(None, "V_top", [1.0000001]), ["V_top = 1.0000001 would run as V_top = 1",
                                        "at most 6 significant digits"]),
    (_set(None, "seeds", [1, "1"]), ["seeds: 1 and '1' name the same run (seed1)"]),
    (_set(None, "seeds", ["02", 2, 3]), ["seeds: '02' and 2", "(seed2)"]),
    (_set(None, "simulate_by_V_top", {10: {"t_production": 48}, "10.0": {"t_production": 24}}),
     ["simulate_by_V_top: keys 10 and '10.0' are the same V_top"]),
    # results
    (_set(None, "results", "/"), ["results = '/'", "the root", "expected a directory"]),
    (_set(None, "results", str(ROOT)), [f"results = {str(ROOT)!r}", "the repository"]),
    (_set(None, "results", str(ROOT.parent)), ["a directory above it"]),
    (_set(None, "results", "/sys/granflow-results"), ["results '/sys/granflow-results'",
                                                      "cannot write"]),
]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("change,fragments", CASES, ids=[
    "misspelled-key", "N-abc", "V_top-1e5", "V_top-nan", "dt-too-large", "window-500",
    "extra-bogus", "extra-dy", "extra-window", "extra-injection", "by-V_top-unknown",
    "by-V_top-bad-value", "V_top-int-and-str", "V_top-1e-7-apart", "V_top-4e-8-apart-str",
    "V_top-1e1", "V_top-7-digits", "seeds-int-and-str", "seeds-leading-zero",
    "by-V_top-same-key", "results-root", "results-repo", "results-above-repo",
    "results-read-only",
])  # fmt: skip
def test_bad_config_is_refused_by_a_dry_run(tmp_path, change, fragments):
    bad = quick_with(tmp_path, change)
    before = digest(tmp_path)
    rc, out = dry_run(tmp_path, "--configfile", str(bad))
    assert rc != 0
    assert "invalid config" in out, out[-3000:]
    for f in fragments:
        assert f in out, f"{f!r} not in {out[-3000:]!r}"
    assert not (tmp_path / "PWNED").exists()
    assert {k: v for k, v in digest(tmp_path).items() if not k.startswith(".snakemake")} == {
        k: v for k, v in before.items() if not k.startswith(".snakemake")
    }


@pytest.mark.slow
def test_duplicate_key_in_a_configfile_is_refused_with_its_line(tmp_path):
    text = QUICK.read_text() + "\nseeds: [1]\n"
    bad = tmp_path / "dup.yaml"
    bad.write_text(text)
    rc, out = dry_run(tmp_path, "--configfile", str(bad))
    assert rc != 0
    line = len(text.splitlines())
    assert f"line {line}: key 'seeds' given twice" in out, out[-3000:]


@pytest.mark.slow
@pytest.mark.parametrize("text,fragments", [
    ("results: r\nV_top: [1\nseeds: [1]\n", ["workflow/config/config.yaml", "line 3",
                                            "not valid YAML"]),
    ("results: r\nresults: s\n", ["workflow/config/config.yaml", "line 2", "given twice"]),
], ids=["malformed", "duplicate"])  # fmt: skip
def test_the_default_config_file_names_file_and_line(tmp_path, text, fragments):
    """The default config (the `configfile:` of the Snakefile, relative to the working
    directory) is read by granflow's strict loader first. (A malformed --configfile is read by
    snakemake itself before the Snakefile, and its message names neither file nor line.)"""
    (tmp_path / "workflow" / "config").mkdir(parents=True)
    (tmp_path / "workflow" / "config" / "config.yaml").write_text(text)
    rc, out = dry_run(tmp_path)
    assert rc != 0
    for f in fragments:
        assert f in out, f"{f!r} not in {out[-3000:]!r}"


@pytest.mark.slow
def test_extra_args_reach_the_command_quoted(tmp_path):
    good = quick_with(tmp_path, _set("average", "extra_args", "--dy 0.05"))
    rc, out = dry_run(tmp_path, "--configfile", str(good), "-p")
    assert rc == 0, out[-3000:]
    assert "--threads 1 --dy 0.05 --out" in out


@pytest.mark.slow
def test_simulate_by_V_top_reaches_only_its_runs(tmp_path):
    def change(cfg):
        cfg["V_top"] = [1, 10]
        cfg["seeds"] = [1]
        # an entry of a V_top outside the sweep (a sweep restricted from the config file's)
        # is unused, not refused
        cfg["simulate_by_V_top"] = {1: {"t_production": 48}, 100: {"t_production": 7}}

    good = quick_with(tmp_path, change)
    rc, out = dry_run(tmp_path, "--configfile", str(good), "-p")
    assert rc == 0, out[-3000:]
    commands = [line for line in out.splitlines() if "granflow simulate" in line]
    assert len(commands) == 2, commands
    for line in commands:
        assert ("t_production=48" in line) == ("V_top=1 " in line), line
        assert "t_production=7" not in line


@pytest.mark.slow
@pytest.mark.parametrize("make", [
    lambda t: (t / "afile").write_text("mine") and "afile",
    lambda t: (t / "afile").write_text("mine") and "afile/sub",
], ids=["file", "below-a-file"])  # fmt: skip
def test_results_that_is_an_existing_file_is_refused(tmp_path, make):
    results = make(tmp_path)
    bad = quick_with(tmp_path, _set(None, "results", results))
    before = digest(tmp_path / "afile")
    rc, out = dry_run(tmp_path, "--configfile", str(bad))
    assert rc != 0
    assert "invalid config" in out and f"results {results!r}" in out, out[-3000:]
    assert "Traceback" not in out
    assert digest(tmp_path / "afile") == before
