r"""Two studies side by side: the same workflow run with two engines (issue 26: the paper study
with granflow's DEM, ``results/``, and with LAMMPS, ``results_lammps/``; docs/interop.md).

Contract: reads only what the workflow wrote, in each results directory
``tables/dissipation_checks.parquet`` (the study's checks, :mod:`granflow.study.dissipation`)
and, for the times, the snakemake logs of the runs; compares nothing it does not read there.

* :func:`measures`: per V_top, the seed means of the quantities a reader compares (H, the top
  wall's ⟨P_w⟩/P0 and friction μ_w = τ_w/⟨P_w⟩, and the bulk ν, I, μ_eff, P/P0 of the artoni
  W = 1 profiles) with their errors, and their difference. The difference of two seed means
  is read with Welch's rule: :math:`\sigma_\Delta^2 = \sigma_a^2 + \sigma_b^2`, and
  Student's 95 % quantile for the Welch-Satterthwaite degrees of freedom, where an error that
  is a seed scatter has n - 1 of them (3 seeds: 2) and a pooled blocking error many
  (:mod:`granflow.study.stats`). ``differs`` when :math:`|\Delta| > t\,\sigma_\Delta`, else
  ``not resolved`` (never "agrees"), with ``resolvable`` = :math:`t\,\sigma_\Delta`, the
  smallest difference these runs could have told.
  μ_w is formed per seed (τ_w / P_w of each run) and its seed mean read with the seed
  scatter (n - 1 degrees of freedom).
* :func:`verdicts`: per V_top and kind (``identity``, ``physics``) the checks' states (pass /
  fail / unresolved) of each study over the rows both have (same check, window, method,
  kernel, seed mean), and how many rows have another state in the other study; rows only one
  study has (e.g. the energy ledger's, which LAMMPS runs do not carry) are counted apart.
* :func:`run_times`: the wall-clock time of every ``simulate`` job from snakemake's logs
  (``.snakemake/log/*.snakemake.log`` of the working directory; a job interrupted in one log
  and run again in a later one counts both stretches, up to the last time stamp of the log it
  was interrupted in).

``python -m granflow.study.engines results results_lammps`` prints the three as Markdown
tables.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd

from granflow._stats import t_critical
from granflow.study.stats import K_SIGMA

CHECKS_TABLE = Path("tables") / "dissipation_checks.parquet"
#: (name shown, check in the table, window, method): the profile measures are the artoni W = 1
#: bulk means (windows and methods agree there to far below their errors)
MEASURES = (
    ("H", "H", 1.0, "artoni"),
    ("P_w / P0", "P_wall", None, "-"),
    ("mu_w", None, None, "-"),  # tau_wall / P_wall per seed
    ("nu", "nu", 1.0, "artoni"),
    ("I", "I", 1.0, "artoni"),
    ("mu_eff", "mu_eff", 1.0, "artoni"),
    ("P / P0", "P_over_P0", 1.0, "artoni"),
)
#: degrees of freedom given to a pooled blocking error (many blocks): Student's quantile is then
#: the normal one, as :data:`granflow.study.stats.K_SIGMA` reads it
BLOCKING_DOF = math.inf
KEYS = ["V_top", "check", "window", "method", "kernel"]


def read_checks(results: Path) -> pd.DataFrame:
    """The checks table of a results directory (a clear error when the study has not made it)."""
    path = Path(results) / CHECKS_TABLE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no checks table (run the study's workflow first)")
    return pd.read_parquet(path)


def _select(table, check, window, method):
    rows = table[table.check == check]
    if window is None:
        return rows[rows.window.isna()]
    return rows[(rows.window == window) & (rows.method == method)]


def _seed_mean(table, check, window, method, v_top):
    """(value, se, dof) of the seed-mean row of ``check``: dof n - 1 for a seed scatter, many
    for a pooled blocking error; NaNs when the study has no such row."""
    rows = _select(table, check, window, method)
    rows = rows[(rows.V_top == v_top) & (rows.seed == -1)]
    if rows.empty:
        return math.nan, math.nan, math.nan
    r = rows.iloc[0]
    dof = int(r.n_seeds) - 1 if r.se_source == "scatter" else BLOCKING_DOF
    return float(r.value), float(r.se), dof


def _wall_friction(table, v_top):
    """(value, se, dof) of μ_w = τ_w / ⟨P_w⟩: per seed, then their mean and scatter."""
    per = []
    for name in ("tau_wall", "P_wall"):
        rows = _select(table, name, None, "-")
        rows = rows[(rows.V_top == v_top) & (rows.seed >= 0)]
        per.append(rows.set_index("seed").value)
    mu = (per[0] / per[1]).dropna()
    n = len(mu)
    if n < 2:
        return (float(mu.mean()) if n else math.nan), math.nan, math.nan
    return float(mu.mean()), float(mu.std(ddof=1) / math.sqrt(n)), n - 1


def welch(a, se_a, dof_a, b, se_b, dof_b):
    """(difference b - a, its error, degrees of freedom, Student's 95 % quantile): Welch's
    rule for two means with independent errors; dof inf counts as the normal quantile."""
    diff = b - a
    se = math.hypot(se_a, se_b)
    if not (math.isfinite(se) and se > 0):
        return diff, se, math.nan, math.nan
    terms = [s**4 / d for s, d in ((se_a, dof_a), (se_b, dof_b)) if d != math.inf and s > 0]
    if not terms:
        return diff, se, math.inf, K_SIGMA
    dof = se**4 / sum(terms)
    return diff, se, dof, t_critical(max(1, math.floor(dof + 1e-9)))  # (4.0 not 3.99..)


def measures(a: pd.DataFrame, b: pd.DataFrame) -> pd.DataFrame:
    """Per V_top (those both tables have) and measure: both seed means, their errors and
    degrees of freedom, the difference b - a with its error, the quantile, ``resolvable`` and
    ``status`` (module docstring)."""
    rows = []
    for v in sorted(set(a.V_top.unique()) & set(b.V_top.unique())):
        for name, check, window, method in MEASURES:
            if check is None:
                ea, eb = _wall_friction(a, v), _wall_friction(b, v)
            else:
                ea = _seed_mean(a, check, window, method, v)
                eb = _seed_mean(b, check, window, method, v)
            diff, se, dof, t = welch(*ea, *eb)
            ok = math.isfinite(t) and math.isfinite(diff)
            status = ("differs" if abs(diff) > t * se else "not resolved") if ok else "no data"
            rows.append({
                "V_top": v, "measure": name, "a": ea[0], "se_a": ea[1], "dof_a": ea[2],
                "b": eb[0], "se_b": eb[1], "dof_b": eb[2], "diff": diff, "se_diff": se,
                "dof": dof, "t": t, "resolvable": t * se if ok else math.nan, "status": status,
            })  # fmt: skip
    return pd.DataFrame(rows)


def verdicts(a: pd.DataFrame, b: pd.DataFrame) -> pd.DataFrame:
    """Per V_top and kind: each study's pass / fail / unresolved over the seed-mean rows both
    have, how many of those rows changed state, and the rows only one of them has."""

    def seed_rows(t):
        t = t[(t.seed == -1) & t.kind.isin(["identity", "physics"])].copy()
        t["window"] = t.window.fillna(-1.0)
        t["status"] = t.status.fillna("unresolved")
        return t.drop_duplicates(KEYS).set_index(KEYS)

    ra, rb = seed_rows(a), seed_rows(b)
    both = ra[["kind", "status"]].join(rb[["status"]].rename(columns={"status": "status_b"}),
                                       how="inner")  # fmt: skip
    only_a = ra.loc[ra.index.difference(rb.index)]
    only_b = rb.loc[rb.index.difference(ra.index)]
    groups = sorted({(k[0], kind) for r in (ra, rb)
                     for k, kind in zip(r.index, r.kind, strict=True)})  # fmt: skip
    out = []
    for v, kind in groups:
        g = both[(both.index.get_level_values("V_top") == v) & (both.kind == kind)]
        counts = {}
        for col, tag in (("status", "a"), ("status_b", "b")):
            for s in ("pass", "fail", "unresolved"):
                counts[f"{s}_{tag}"] = int((g[col] == s).sum())
        changed = g[g.status != g.status_b]
        out.append({
            "V_top": v, "kind": kind, "rows": len(g), **counts, "changed": len(changed),
            "changed_checks": ", ".join(sorted(set(changed.index.get_level_values("check")))),
            "only_a": _count(only_a, v, kind), "only_b": _count(only_b, v, kind),
        })  # fmt: skip
    return pd.DataFrame(out)


def _count(rows, v_top, kind) -> int:
    """The rows at ``v_top`` of ``kind``."""
    return int(((rows.index.get_level_values("V_top") == v_top) & (rows.kind == kind)).sum())


_STAMP = re.compile(r"^\[(\w{3} \w{3} +\d+ \d\d:\d\d:\d\d \d{4})\]$")
_JOBID = re.compile(r"^\s+jobid: (\d+)$")
_WILD = re.compile(r"^\s+wildcards: V=([^,]+), seed=(\d+)$")
_DONE = re.compile(r"^Finished jobid: (\d+) \(Rule: simulate\)")


def _stamp(text):
    return datetime.strptime(" ".join(text.split()), "%a %b %d %H:%M:%S %Y")


def run_times(logs) -> pd.DataFrame:
    """Wall-clock seconds of every ``simulate`` job (V_top, seed) over snakemake ``logs``,
    in order (module docstring); ``complete`` False for a job no log saw finish."""
    total: dict = {}
    done: set = set()
    for log in logs:
        now = None
        started: dict = {}  # jobid -> (key, start)
        pending = None  # (start) of a "rule simulate" block whose jobid is not read yet
        jobid = None
        for line in Path(log).read_text().splitlines():
            if m := _STAMP.match(line):
                now = _stamp(m.group(1))
            elif line.strip() in ("localrule simulate:", "rule simulate:"):
                pending, jobid = now, None
            elif pending is not None and (m := _JOBID.match(line)):
                jobid = int(m.group(1))
            elif pending is not None and jobid is not None and (m := _WILD.match(line)):
                started[jobid] = ((float(m.group(1)), int(m.group(2))), pending)
                pending = None
            elif (m := _DONE.match(line)) and int(m.group(1)) in started:
                key, t0 = started.pop(int(m.group(1)))
                total[key] = total.get(key, 0.0) + (now - t0).total_seconds()
                done.add(key)
        for key, t0 in started.values():  # interrupted: until the log's last time stamp
            total[key] = total.get(key, 0.0) + (now - t0).total_seconds()
    rows = [{"V_top": k[0], "seed": k[1], "seconds": s, "complete": k in done}
            for k, s in sorted(total.items())]  # fmt: skip
    return pd.DataFrame(rows, columns=["V_top", "seed", "seconds", "complete"])


def _logs(results: Path, given):
    if given:
        return [Path(p) for p in given]
    return sorted((Path(results).resolve().parent / ".snakemake" / "log").glob("*.snakemake.log"))


def _fmt(x, se=None):
    """``x ± se`` to the error's two significant digits (``x`` to 4 without an error)."""
    if not np.isfinite(x):
        return "–"
    if se is None or not np.isfinite(se) or se <= 0:
        return f"{x:.4g}"
    digits = max(0, min(6, 1 - math.floor(math.log10(se))))
    return f"{x:.{digits}f} ± {se:.{digits}f}"


def markdown(m: pd.DataFrame, v: pd.DataFrame, times: dict, names=("a", "b")) -> str:
    """The three tables of :func:`main`."""
    na, nb = names
    out = [f"| V_top | measure | {na} | {nb} | {nb} − {na} | resolvable (95 %) | status |",
           "| --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in m.itertuples():
        out.append(f"| {r.V_top:g} | {r.measure} | {_fmt(r.a, r.se_a)} | {_fmt(r.b, r.se_b)} | "
                   f"{_fmt(r.diff, r.se_diff)} | {_fmt(r.resolvable)} | {r.status} |")  # fmt: skip
    out += [
        "",
        f"| V_top | kind | rows in both | {na} pass / fail / unresolved | "
        f"{nb} pass / fail / unresolved | changed state | checks that changed | "
        f"rows only in {na} / {nb} |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in v.itertuples():
        out.append(
            f"| {r.V_top:g} | {r.kind} | {r.rows} | {r.pass_a} / {r.fail_a} / "
            f"{r.unresolved_a} | {r.pass_b} / {r.fail_b} / {r.unresolved_b} | "
            f"{r.changed} | {r.changed_checks or '–'} | {r.only_a} / {r.only_b} |"
        )
    out += [
        "",
        "| V_top | " + " | ".join(f"{n}: run times (min)" for n in names) + " |",
        "| --- | " + " | ".join("---" for _ in names) + " |",
    ]
    vs = sorted(set().union(*(set(t.V_top) for t in times.values())))
    for vt in vs:
        cells = []
        for n in names:
            t = times[n][times[n].V_top == vt]
            cells.append(
                ", ".join(
                    f"{s / 60:.1f}" + ("" if c else " (unfinished)")
                    for s, c in zip(t.seconds, t.complete, strict=True)
                )
                or "–"
            )
        out.append(f"| {vt:g} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m granflow.study.engines",
                                 description=__doc__.splitlines()[0])  # fmt: skip
    ap.add_argument("a", type=Path, help="results directory of the first study (e.g. results)")
    ap.add_argument("b", type=Path, help="results directory of the second (results_lammps)")
    ap.add_argument("--names", nargs=2, default=("granflow", "LAMMPS"))
    ap.add_argument(
        "--logs-a",
        nargs="*",
        help="snakemake logs of a (default: the "
        "working directory's .snakemake/log, the results directory's parent)",
    )
    ap.add_argument("--logs-b", nargs="*", help="the same for b")
    args = ap.parse_args(argv)
    try:
        ta, tb = read_checks(args.a), read_checks(args.b)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    times = {args.names[0]: run_times(_logs(args.a, args.logs_a)),
             args.names[1]: run_times(_logs(args.b, args.logs_b))}  # fmt: skip
    print(markdown(measures(ta, tb), verdicts(ta, tb), times, tuple(args.names)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
