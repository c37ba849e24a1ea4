"""granflow.study.engines (two studies side by side) on hand-made checks tables and snakemake
logs: Welch's rule with Student's quantile, the per-seed wall friction, the verdict counts and
the run times of interrupted and resumed jobs."""

import math

import numpy as np
import pandas as pd
import pytest

from granflow.study import engines as E


def row(check, value, se=np.nan, seed=-1, v_top=10.0, window=np.nan, method="-",
        kind="measure", status=None, source="scatter"):  # fmt: skip
    return {"V_top": v_top, "seed": seed, "window": window, "method": method,
            "kernel": "heaviside", "check": check, "kind": kind, "value": value, "se": se,
            "n_seeds": 3, "se_source": source, "status": status}  # fmt: skip


def table(rows):
    return pd.DataFrame(rows)


def test_welch_difference_of_two_three_seed_means():
    diff, se, dof, t = E.welch(1.0, 0.3, 2, 2.0, 0.4, 2)
    assert diff == pytest.approx(1.0) and se == pytest.approx(0.5)
    assert dof == pytest.approx(0.5**4 / (0.3**4 / 2 + 0.4**4 / 2))  # 3.87: 3 used
    assert t == pytest.approx(3.182, abs=1e-3)
    # two pooled blocking errors: the normal quantile
    assert E.welch(1.0, 0.3, math.inf, 2.0, 0.4, math.inf)[3] == E.K_SIGMA


def friction_rows(tau, p_w):
    return [row(name, v, seed=s + 1) for s in range(3)
            for name, v in (("tau_wall", tau[s]), ("P_wall", p_w[s]))]  # fmt: skip


def test_measures_read_differences_with_their_own_errors():
    a = table([row("H", 50.0, 0.1, window=1.0, method="artoni"),
               row("nu", 0.80, 0.001, window=1.0, method="artoni", source="blocking"),
               *friction_rows([0.30, 0.32, 0.31], [1.0, 1.0, 1.0])])  # fmt: skip
    b = table([row("H", 51.0, 0.1, window=1.0, method="artoni"),
               row("nu", 0.801, 0.001, window=1.0, method="artoni", source="blocking"),
               *friction_rows([0.33, 0.31, 0.35], [1.1, 1.0, 1.0])])  # fmt: skip
    m = E.measures(a, b).set_index("measure")
    # H: 1.0 apart with an error 0.14 and Student's 2.776 (4 dof): resolved
    assert m.loc["H", "status"] == "differs"
    assert m.loc["H", "resolvable"] == pytest.approx(2.776 * math.hypot(0.1, 0.1), rel=1e-3)
    # nu: 0.001 apart, error 0.0014 read with 2 (blocking): not resolved
    assert m.loc["nu", "status"] == "not resolved" and m.loc["nu", "t"] == E.K_SIGMA
    mu_b = np.array([0.33 / 1.1, 0.31, 0.35])
    assert m.loc["mu_w", "b"] == pytest.approx(mu_b.mean())
    assert m.loc["mu_w", "se_b"] == pytest.approx(mu_b.std(ddof=1) / math.sqrt(3))
    assert m.loc["mu_w", "dof_a"] == 2
    # a measure neither table has
    assert m.loc["I", "status"] == "no data"


def test_verdicts_count_states_and_changes():
    def checks(states, extra=()):
        rows = [row(f"c{i}", 0.0, 0.1, kind="physics", status=s, window=1.0, method="artoni")
                for i, s in enumerate(states)]  # fmt: skip
        return table(rows + list(extra))

    a = checks(["pass", "fail", "unresolved", "pass"],
               [row("energy_ledger", 0.0, kind="identity", status="pass")])  # fmt: skip
    b = checks(["pass", "unresolved", "unresolved", None])
    v = E.verdicts(a, b).set_index("kind")
    r = v.loc["physics"]
    assert (r.rows, r.pass_a, r.fail_a, r.unresolved_a) == (4, 2, 1, 1)
    # a missing state counts as unresolved
    assert (r.pass_b, r.fail_b, r.unresolved_b) == (1, 0, 3)
    assert r.changed == 2 and r.changed_checks == "c1, c3"
    # the ledger row only the first study has is counted apart, not as a change
    i = v.loc["identity"]
    assert (i.rows, i.pass_a, i.changed, i.only_a, i.only_b) == (0, 0, 0, 1, 0)


LOG1 = """\
[Mon Dec 21 01:45:12 2026]
localrule simulate:
    output: r/runs/V10/seed1/run.json
    jobid: 9
    wildcards: V=10, seed=1
    resources: tmpdir=/tmp
[Mon Dec 21 01:45:12 2026]
localrule simulate:
    jobid: 13
    wildcards: V=10, seed=3
[Mon Dec 21 02:45:12 2026]
Finished jobid: 9 (Rule: simulate)
[Mon Dec 21 03:15:12 2026]
localrule average:
"""
LOG2 = """\
[Tue Dec 22 10:00:00 2026]
localrule simulate:
    jobid: 4
    wildcards: V=10, seed=3
[Tue Dec 22 10:30:00 2026]
Finished jobid: 4 (Rule: simulate)
"""


def test_run_times_add_the_stretches_of_a_resumed_job(tmp_path):
    (tmp_path / "1.log").write_text(LOG1)
    (tmp_path / "2.log").write_text(LOG2)
    t = E.run_times([tmp_path / "1.log"]).set_index("seed")
    assert t.loc[1, "seconds"] == 3600 and t.loc[1, "complete"]
    assert t.loc[3, "seconds"] == 5400 and not t.loc[3, "complete"]
    t = E.run_times([tmp_path / "1.log", tmp_path / "2.log"]).set_index("seed")
    assert t.loc[3, "seconds"] == 5400 + 1800 and t.loc[3, "complete"]


def test_a_missing_checks_table_is_named(tmp_path, capsys):
    assert E.main([str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    assert "tables/dissipation_checks.parquet: no checks table" in capsys.readouterr().err
