"""The speed benchmark's report (``benchmarks/vs_lammps.py``, issue 5) says what it measured.

The benchmark itself runs for minutes against LAMMPS and is not run here; these tests check
its bookkeeping on synthetic results (the medians and the exact last line) and its paired
1-/2-thread run on a small cell (alternating chunks, 1 2 2 1 ..., of one trajectory).
"""

import importlib.util
import re
import sys
import threading
from pathlib import Path

import numba
import pytest

from granflow.config import make_config
from granflow.dem.simulation import Simulation
from granflow.dem.system import System

ROOT = Path(__file__).resolve().parents[1]


def load_benchmark(name):
    """A script of benchmarks/ as a module (they are scripts, not part of the package),
    registered under its name: numba's cache of its kernels imports it by that name."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("vs_lammps")


@pytest.fixture(scope="module")
def gbench():
    return load_benchmark("granflow_bench")


def result(code, workers, rep, rate):
    return {"code": code, "workers": workers, "rep": rep, "rate": rate}


def test_summary_medians_and_last_line(bench, capsys):
    results = []
    for rep, (g1, l1, g2, l2, s) in enumerate(
        [
            (20e6, 8e6, 30e6, 14e6, 1.85),
            (25e6, 10e6, 36e6, 15e6, 1.70),
            (22e6, 9e6, 40e6, 16e6, 1.90),
        ],
        start=1,
    ):
        results += [result("granflow", 1, rep, g1), result("lammps", 1, rep, l1)]
        results += [result("granflow", 2, rep, g2), result("lammps", 2, rep, l2)]
        results.append(
            {"code": "granflow", "workers": "1+2", "rep": rep, "scaling": s, "capacity": 1.9}
        )
    assert bench.summarize(results, [1, 2]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    # per-pair ratios: 1 thread 2.5, 2.5, 2.444 -> 2.50; 2 threads 2.143, 2.4, 2.5 -> 2.40;
    # S: median of the paired runs' scalings, not the ratio of the separate runs' medians
    assert lines[-1] == "ratio granflow/lammps: 1 thread 2.50, 2 threads 2.40, scaling 1.85"
    separate = next(line for line in lines if "separate runs" in line)
    assert "ratio of the medians 1.64" in separate  # 36e6 / 22e6
    assert any("alternating chunks of one run (S): median 1.85 (min 1.70, max 1.90)" in line
               for line in lines)  # fmt: skip
    assert any("(C): median 1.90" in line and "S / C: median 0.97" in line for line in lines)


def test_summary_without_lammps_or_paired_runs(bench, capsys):
    results = [result("granflow", 1, 1, 20e6)]
    assert bench.summarize(results, [1]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == "ratio granflow/lammps: 1 thread n/a, 2 threads n/a, scaling n/a"


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_paired_run_alternates_thread_counts_on_one_trajectory(bench, gbench, monkeypatch):
    """1 and 2 threads on one trajectory, and the capacity chunks: two copies at once, each
    in its own thread on the 1-thread driver; rounds in the order 1 2 2x1, 2x1 2 1, ..."""
    cfg = make_config(dict(N=200, L_x=12.0, V_top=10.0, threads=1, progress=False))
    sim = Simulation(cfg)
    sim.advance(500)
    monkeypatch.setattr(gbench, "load_simulation", lambda spec: sim)
    calls = []  # (system, calling thread, numba threads, steps) of every timed advance
    real = System.advance

    def record(self, nsteps, *args, **kwargs):
        calls.append((id(self), threading.current_thread().name, numba.get_num_threads(), nsteps))
        return real(self, nsteps, *args, **kwargs)

    monkeypatch.setattr(System, "advance", record)
    steps_before = sim.step
    try:
        res = gbench.time_granflow_paired({"steps": 400, "settle": 50})
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    chunks = gbench.PAIRED_CHUNKS
    chunk = 400 // chunks
    rounds = [(1, 2, "2x1") if k % 2 == 0 else ("2x1", 2, 1) for k in range(chunks)]
    assert res["order"] == [v for r in rounds for v in r]
    timed = [c for c in calls if c[3] == chunk]
    main_thread = threading.current_thread().name
    i = 0
    for variant in res["order"]:
        if variant == "2x1":
            pair = timed[i : i + 2]
            i += 2
            assert {c[2] for c in pair} == {1}  # the serial driver in both
            assert len({c[0] for c in pair}) == 2 and len({c[1] for c in pair}) == 2
            assert main_thread not in {c[1] for c in pair}
        else:
            assert timed[i][1:3] == (main_thread, variant) and timed[i][0] == id(sim.system)
            i += 1
    assert i == len(timed)
    # the main copy ran every chunk of one trajectory: warm-up, settling, 1, 2 and 2x1 chunks
    assert sim.step == steps_before + 20 + 50 + 3 * chunk * chunks
    assert res["steps"] == chunk * chunks
    assert res["workers"] == "1+2" and len(res["chunk_scalings"]) == chunks
    assert len(res["chunk_capacities"]) == chunks
    assert res["rate_1"] > 0 and res["rate_2"] > 0 and res["capacity"] > 0
    assert res["scaling"] == pytest.approx(res["rate_2"] / res["rate_1"])
    assert re.search(r"scaling \d+\.\d\d .* capacity C = \d+\.\d\d", bench.describe_paired(res))


def test_profile_comes_from_the_phase_counters(gbench, monkeypatch, capsys):
    """The profile reads the cycle counters the step sequence fills: every phase that runs on
    this cell is counted, and the profiled steps give the trajectory of the plain ones."""
    cfg = make_config(dict(N=200, L_x=12.0, V_top=10.0, threads=1, progress=False))
    sim = Simulation(cfg)
    sim.advance(200)
    monkeypatch.setattr(gbench, "load_simulation", lambda spec: sim)
    numba.set_num_threads(1)
    try:
        prof = gbench.profile_granflow({"steps": 600, "settle": 10})
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    per = dict(zip(prof["phases"], prof["per_step_s"][0], strict=True))
    for phase in ("kick+drift", "list build", "forces", "completion+kicks+drift"):
        assert per[phase] > 0, phase
    assert prof["builds"] > 0
    # the phases add up to that call's time, less its Python part (consistency of the counters
    # and their calibration, not a speed)
    assert 0.5 < sum(per.values()) / prof["profiled_s_per_step"] < 1.05
    gbench.print_profile(prof)
    assert "forces" in capsys.readouterr().out


@pytest.fixture(scope="module")
def probe():
    return load_benchmark("vm_probe")


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_machine_probe_reports_its_three_figures(probe, capsys):
    assert probe.main(["--seconds", "0.05", "--rounds", "1"]) == 0
    out = capsys.readouterr().out
    m = re.search(
        r"summary: compute capacity median ([\d.]+), cross-core round trip median (\S+) ns, "
        r"time lost to stalls per core median ([\d.]+) % \(max ([\d.]+) %\)",
        out,
    )
    assert m, out
    capacity, trip, lost = float(m[1]), float(m[2]), float(m[3])
    assert 0.1 < capacity < 2.5  # two copies at once: at most 2x one copy, plus timer noise
    assert trip > 0 or trip != trip  # nan when the two threads cannot run at once
    assert 0 <= lost <= 100
    # the stall probe sees every gap of its loop: spinning while the other core is busy
    gaps = probe.stalls(0.02, probe.cycles_per_us())
    assert len(gaps) == 2 and all((g > probe.STALL_US).all() for g in gaps)
