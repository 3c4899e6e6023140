"""A study's set-up at the case limit: memory and time of planning and
resuming 100 000 cases.

    python benchmarks/setup_memory.py [--cases 100000] [--out docs/benchmarks]

The study: a sweep of the state-feedback scenario over a grid of X(0)
(`--cases` points), as `ofnmpc sweep` plans it: `expand` (a lazy
`CasePlan`; each grid value checked once), `CasePlan.check` (every case
resolved and validated, none kept), then `run_cases` on a store where every
case is already done (each case made again, keyed, found, read, the table
rebuilt; nothing simulates). Memory: the process's
resident set (VmRSS) before, and its peak (VmHWM) after each phase, from
/proc/self/status (tracemalloc would slow the set-up tenfold). The
store's records are written here with the metrics of one real case.
"""

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from drake_ofnmpc.provenance import header
from drake_ofnmpc.studies.cases import (
    case_key,
    case_yaml,
    compute_case,
    run_cases,
    write_record,
)
from drake_ofnmpc.studies.engine import Engine
from drake_ofnmpc.studies.sweep import expand


def _mb(field: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    return math.nan


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=100_000)
    p.add_argument("--out", default="docs/benchmarks")
    args = p.parse_args(argv)
    side = math.isqrt(args.cases)
    xs = [round(-1.0 + 2.0 * i / (side - 1), 9) for i in range(side)]
    ys = [
        round(-1.0 + 2.0 * i / (args.cases // side - 1), 9)
        for i in range(args.cases // side)
    ]
    # two keys, so that `expand` checks each value once and `check` the
    # product (with one key they are the same cases)
    X0 = [[x, 0.0, y, 0.0] for x in xs for y in ys]
    grid = {"X0": X0[: len(X0) // 2], "duration": [1.0, 1.1]}
    n = 2 * (len(X0) // 2)
    expand("state_feedback", [], {"X0": X0[:2]})  # imports
    rss0 = _mb("VmRSS")
    t0 = time.perf_counter()
    cases = expand("state_feedback", [], grid)
    t_expand = time.perf_counter() - t0
    hwm_expand, rss_expand = _mb("VmHWM"), _mb("VmRSS")
    t0 = time.perf_counter()
    cases.check()
    t_check = time.perf_counter() - t0
    hwm_check, rss_check = _mb("VmHWM"), _mb("VmRSS")
    tmp = Path(tempfile.mkdtemp(prefix="ofnmpc-setup-"))
    (tmp / "cases").mkdir()
    metrics = compute_case(
        case_yaml(cases[0]), "state_feedback", [], 0.05, "k", math.inf
    )["metrics"]
    for c in cases:
        key = case_key(case_yaml(c), 0.05, True, c["systems"])
        rec = {"key": key, "base": "state_feedback", "overrides": c["overrides"]}
        write_record(
            tmp / "cases" / f"{key}.json", {**rec, "status": "ok", "metrics": metrics}
        )
    t0 = time.perf_counter()
    rows = run_cases("state_feedback", cases, tmp, Engine(jobs=1))
    t_resume = time.perf_counter() - t0
    hwm_resume = _mb("VmHWM")
    assert len(rows) == n and all(r["status"] == "ok" for r in rows)
    assert len(cases) == n
    md = [
        f"A {n}-case sweep's set-up (state feedback, a grid of X(0)): `expand` "
        "(a lazy plan; each grid value checked once), `CasePlan.check` (every "
        "case resolved and validated, none kept: what `ofnmpc sweep` does "
        "before it opens its folder) and `run_cases` resuming a store where "
        "every case is done (nothing simulates).",
        "",
        f"Resident set before: {rss0:.0f} MB (Python, numpy, Drake).",
        "",
        "| phase | wall [s] | per case [ms] | peak resident set [MB] | "
        "above the start, per case [kB] |",
        "|---|---|---|---|---|",
        f"| expand | {t_expand:.0f} | {1e3 * t_expand / n:.2f} | {hwm_expand:.0f} "
        f"| {1024 * (rss_expand - rss0) / n:.2f} (held after) |",
        f"| check | {t_check:.0f} | {1e3 * t_check / n:.2f} | {hwm_check:.0f} "
        f"| {1024 * (rss_check - rss0) / n:.2f} (held after) |",
        f"| resume (key, find, read, table) | {t_resume:.0f} | "
        f"{1e3 * t_resume / n:.2f} | {hwm_resume:.0f} | "
        f"{1024 * (hwm_resume - rss0) / n:.1f} (peak) |",
    ]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = header() + "\n" + "\n".join(md) + "\n"
    (out / "setup_memory.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
