"""Parameter sweeps: grids of scenario overrides run in parallel processes.

A case is a base scenario (built-in name or YAML file) plus overrides; its
result is one JSON file under `out/cases/`, named by a hash of the case, so a
sweep interrupted and run again skips the finished cases. When the grid
varies `controller.delta` and not `controller.N`, N = round(Tp/δ) is set
with it (one input interval per sample, as in the thesis).
"""

import concurrent.futures as cf
import csv
import dataclasses
import hashlib
import itertools
import json
import math
import multiprocessing
import os
from pathlib import Path

import numpy as np

from .analysis import error_vs_reference, summary
from .diagrams import simulate
from .scenarios import load_scenario
from .verdicts import ball_entry_time, max_error_after


def parse_grid(items) -> dict[str, list]:
    """['observer.e=0.005,0.01', ...] -> {'observer.e': [0.005, 0.01], ...}."""
    import yaml

    grid = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--grid {item!r}: must be key=v1,v2,...")
        key, vals = item.split("=", 1)
        values = [yaml.safe_load(v) for v in vals.split(",") if v.strip()]
        if not values:
            raise ValueError(f"--grid {item!r}: no values")
        grid[key.strip()] = values
    return grid


def expand(base: str, fixed: list[str], grid: dict[str, list]) -> list[dict]:
    """All cases of the grid; each {'values': {...}, 'overrides': [...]}.
    Every case is validated here, before anything runs."""
    keys = list(grid)
    cases = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        values = dict(zip(keys, combo))
        overrides = list(fixed) + [f"{k}={v}" for k, v in values.items()]
        if "controller.delta" in values and "controller.N" not in values:
            sc = load_scenario(base, fixed)
            overrides.append(
                f"controller.N={max(1, round(sc.controller.Tp / values['controller.delta']))}"
            )
        load_scenario(base, overrides)  # raises ValueError naming the problem
        cases.append({"values": values, "overrides": overrides})
    return cases


def case_id(base: str, overrides: list[str]) -> str:
    text = json.dumps([str(base), list(overrides)])
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def run_case(base: str, overrides: list[str], ball_radius: float = 0.05) -> dict:
    """One closed loop (and, for output feedback, its state-feedback twin)."""
    s = load_scenario(base, overrides)
    r = simulate(s)
    m = summary(r)
    m["ball_radius"] = ball_radius
    m["ball_entry_time_s"] = ball_entry_time(r.t, r.X, ball_radius)
    m["hard_feasible_at_0"] = bool(r.diag("hard_feasible")[0] > 0.5)
    m["converged"] = bool(m["final_state_norm"] < ball_radius)
    x_max = np.asarray(s.controller.x_max, float)
    m["max_state_violation"] = float(np.max(np.maximum(np.abs(r.X) - x_max, 0.0)))
    if s.observer is not None:
        ref = simulate(dataclasses.replace(s, observer=None))
        m.update(error_vs_reference(r, ref))
        m["max_state_err_vs_sf"] = max_error_after(r.t, r.X, ref.X, 0.0)
        m["max_state_err_vs_sf_after_0.5s"] = max_error_after(r.t, r.X, ref.X, 0.5)
        m["sf_converged"] = bool(np.linalg.norm(ref.X[-1]) < ball_radius)
    return m


def _worker(args):
    base, overrides, ball, path = args
    try:
        metrics = run_case(base, overrides, ball)
        status = "ok"
    except Exception as err:  # a failing case is recorded, not fatal
        metrics, status = {"error": f"{type(err).__name__}: {err}"}, "error"
    record = {
        "base": str(base),
        "overrides": overrides,
        "status": status,
        "metrics": metrics,
    }
    tmp = Path(str(path) + ".tmp")
    tmp.write_text(json.dumps(_clean(record), indent=1))
    os.replace(tmp, path)  # a case file exists only when complete
    return str(path)


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v


def run_sweep(
    base, fixed, grid, out, jobs: int = 0, ball_radius: float = 0.05, progress=None
) -> list[dict]:
    """Runs every case of the grid not yet in out/cases; returns the rows of
    the table (grid values then metrics), also written to out/sweep.csv."""
    rows = run_cases(base, expand(base, fixed, grid), out, jobs, ball_radius, progress)
    write_table(Path(out) / "sweep.csv", rows)
    return rows


def run_cases(
    base, cases, out, jobs: int = 0, ball_radius: float = 0.05, progress=None
) -> list[dict]:
    """Runs the cases ({'values', 'overrides'}) not yet finished in
    out/cases, in parallel processes; `progress(done, total, case)` is called
    as cases finish. Returns one row per case: its values, status, metrics."""
    out = Path(out)
    (out / "cases").mkdir(parents=True, exist_ok=True)
    todo = []
    for c in cases:
        c["path"] = out / "cases" / f"{case_id(base, c['overrides'])}.json"
        if not c["path"].exists():
            todo.append(c)
    total, done = len(cases), len(cases) - len(todo)
    if progress:
        progress(done, total, None)
    jobs = jobs or min(len(todo), os.cpu_count() or 1) or 1
    if todo:
        if jobs == 1:
            for c in todo:
                _worker((base, c["overrides"], ball_radius, c["path"]))
                done += 1
                if progress:
                    progress(done, total, c)
        else:
            ctx = multiprocessing.get_context("spawn")
            with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as ex:
                futs = {
                    ex.submit(
                        _worker, (base, c["overrides"], ball_radius, c["path"])
                    ): c
                    for c in todo
                }
                for f in cf.as_completed(futs):
                    f.result()
                    done += 1
                    if progress:
                        progress(done, total, futs[f])
    rows = []
    for c in cases:
        rec = json.loads(c["path"].read_text())
        row = dict(c["values"])
        row["status"] = rec["status"]
        row.update(
            {k: v for k, v in rec["metrics"].items() if not isinstance(v, (dict, list))}
        )
        rows.append(row)
    return rows


def write_table(path, rows: list[dict]) -> None:
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    tmp = Path(str(path) + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    os.replace(tmp, path)


def read_table(path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))
