"""The case engine of every study: a case's key, its record in the
study's store (`out/cases/<key>.json`), its computation, and `run_cases`,
which runs the cases not yet finished on an `Engine` and resumes an
interrupted study (`sweep.py` makes the cases of a grid; `montecarlo.py`
and `roa.py` their own).

A case is a base scenario (built-in name or YAML file) plus overrides; its
result is one JSON file named by a hash of what determines it: the resolved
scenario (every field, after the file and the overrides are applied), the
ball radius and the package version. A study run again skips the cases
finished with status "ok"; an edited scenario file or another `--ball`
gives new keys, so nothing stale is reused; failed cases and case files that
do not parse or carry another key are run again.
"""

import contextlib
import hashlib
import json
import math
import os
import time
import zlib
from pathlib import Path

import numpy as np

from .. import __version__
from .. import validation as V
from ..sources import sources_digest
from ..systems.diagrams import simulate, simulate_state_feedback_twin
from ..systems.scenario import (
    ScenarioResolver,
    load_scenario,
    scenario_from_yaml,
    scenario_to_yaml,
)
from .analysis import error_vs_reference, summary
from .engine import Engine, Lost, run_tasks
from .verdicts import ball_entry_time, max_error_after


def case_entry(values: dict, overrides: list, scenario) -> dict:
    """A planned case as a study keeps it: its grid values, its overrides,
    and its resolved scenario's YAML (compressed; `case_yaml` reads it) with
    the user systems it loads — under 1 kB, where the Scenario object takes
    ~5 kB: the set-up of a 100 000-case study stays bounded (docs/limits.md)."""
    return {
        "values": values,
        "overrides": overrides,
        # zlib: a scenario's YAML is ~2 kB of text, ~0.5 kB compressed
        "scenario_yaml": zlib.compress(scenario_to_yaml(scenario).encode(), 6),
        "systems": scenario.user_systems(),
    }


def case_yaml(case: dict) -> str:
    """The resolved scenario's YAML of a `case_entry`."""
    return _yaml_text(case["scenario_yaml"])


def _yaml_text(v) -> str:
    return zlib.decompress(v).decode() if isinstance(v, bytes) else v


def case_key(scenario, ball_radius: float, twin: bool = True, system=None) -> str:
    """The content key of a case: hash of the resolved scenario (its YAML;
    `scenario` may be that text, then `system` lists the 'module:function'
    specs of the user systems it loads, `Scenario.user_systems`), the
    source of the user modules its system loads (`sources.sources_digest`),
    the ball radius, the package and Drake versions and the case format
    (and whether the state-feedback twin is run, when it is not)."""
    if isinstance(scenario, str):
        text = scenario
    else:
        text, system = scenario_to_yaml(scenario), scenario.user_systems()
    parts = [text, float(ball_radius), __version__, _drake_version(), CASE_FORMAT]
    for spec in system if isinstance(system, (list, tuple)) else [system]:
        digest = sources_digest(spec) if spec else ""
        if digest:
            parts.append(digest)
    if not twin:
        parts.append("no state-feedback twin")
    text = json.dumps(parts)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _drake_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("drake")
    except PackageNotFoundError:  # pragma: no cover - a source build
        return "unknown"


CASE_FORMAT = 2
"""Version of what run_case computes; bump when it changes."""


def run_case(
    base: str,
    overrides: list[str],
    ball_radius: float = 0.05,
    wall_limit: float = math.inf,
) -> dict:
    """One closed loop (and, for output feedback, its state-feedback twin),
    with the same simulation as `ofnmpc run` (`simulate` logs at the
    samples only, so nothing about logging can differ). Convergence here is
    entering and ending in the ball ‖X‖₂ < ball_radius ("converged" below
    names that criterion)."""
    return scenario_case(load_scenario(base, overrides), ball_radius, wall_limit)


def scenario_case(
    s, ball_radius: float = 0.05, wall_limit: float = math.inf, twin: bool = True
) -> dict:
    """`run_case` on a resolved scenario (twin=False: without the
    state-feedback twin of an output-feedback case)."""
    r = simulate(s, wall_limit=wall_limit)
    m = summary(r)
    m["ball_radius"] = ball_radius
    m["ball_entry_time_s"] = ball_entry_time(r.t, r.X, ball_radius)
    m["hard_feasible_at_0"] = bool(
        len(r.diagnostics) and r.diag("hard_feasible")[0] > 0.5
    )
    m["converged"] = bool(r.ok and m["final_state_norm"] < ball_radius)
    m["convergence_criterion"] = f"run completed and ||X(T)||_2 < {ball_radius:g}"
    x_lo, x_hi = s.controller.state_bounds(np.shape(r.X)[1])
    if x_lo is None:
        m["max_state_violation"] = 0.0
    else:
        over = np.maximum(r.X - x_hi, x_lo - r.X)
        m["max_state_violation"] = float(np.max(np.maximum(over, 0.0)))
    if s.observer is not None and r.ok and twin:
        ref = simulate_state_feedback_twin(s, wall_limit)
        m.update(error_vs_reference(r, ref))
        m["max_state_err_vs_sf"] = max_error_after(r.t, r.X, ref.X, 0.0)
        m["max_state_err_vs_sf_after_0.5s"] = max_error_after(r.t, r.X, ref.X, 0.5)
        m["sf_converged"] = bool(ref.ok and np.linalg.norm(ref.X[-1]) < ball_radius)
        if not ref.ok:
            m["status"] = f"state-feedback twin: {ref.status}"
    return m


def compute_case(
    scenario_yaml, base, overrides, ball, key, wall_limit, twin=True
) -> dict:
    """The record of one case (never raises: a failing case carries its
    error): what the client stores as the case's file. The case comes as
    its resolved scenario's YAML (`scenario_to_yaml`, or that text
    compressed by `case_entry`), so a worker needs none of
    the client's files (a user system's module must be importable there)."""
    t0 = time.perf_counter()
    try:
        scenario = scenario_from_yaml(_yaml_text(scenario_yaml))
        metrics = scenario_case(scenario, ball, wall_limit, twin)
        metrics["case_wall_s"] = time.perf_counter() - t0
        status = metrics.get("status", "ok")
        if status != "ok":
            status = f"failed: {status}"
    except Exception as err:  # a failing case is recorded, not fatal
        msg = str(err).splitlines()[0][:300] if str(err) else ""
        metrics, status = {"error": f"{type(err).__name__}: {msg}"}, "failed: error"
    return clean_json(
        {
            "key": key,
            "base": str(base),
            "overrides": overrides,
            "status": "ok" if status == "ok" else status,
            "metrics": metrics,
        }
    )


def write_record(path, record) -> None:
    """The case file, written whole or not at all (a file exists only when
    complete, so a kill mid-write leaves no partial case)."""
    tmp = Path(str(path) + f".tmp-{os.getpid()}")
    try:
        tmp.write_text(json.dumps(record, indent=1))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def read_record(path, key):
    """The stored record if it parses, carries `key`, finished "ok" and its
    metrics have the shape `compute_case` writes (`valid_metrics`); else
    None (the case is run again)."""
    try:
        rec = json.loads(Path(path).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(rec, dict) or rec.get("key") != key:
        return None
    if rec.get("status") != "ok" or not valid_metrics(rec.get("metrics")):
        return None
    return rec


_NUMBER, _NUMBER_OR_NULL, _FLAG, _TEXT = "number", "number or null", "flag", "text"
METRIC_TYPES = {
    "duration_s": _NUMBER,
    "final_state_norm": _NUMBER,
    "max_abs_u": _NUMBER,
    "cost": _NUMBER_OR_NULL,
    "settling_time_s": _NUMBER_OR_NULL,
    "ball_entry_time_s": _NUMBER_OR_NULL,
    "ball_radius": _NUMBER,
    "case_wall_s": _NUMBER,
    "max_state_violation": _NUMBER,
    "converged": _FLAG,
    "hard_feasible_at_0": _FLAG,
    "status": _TEXT,
}
"""What every finished case's metrics hold, by type (JSON null stands for
a value that is not finite or not defined, e.g. a settling time never
reached)."""


def valid_metrics(m) -> bool:
    """Whether `m` has every key of `METRIC_TYPES` with its type (numbers
    not booleans), and only JSON scalars, lists and mappings besides."""
    if not isinstance(m, dict):
        return False
    for k, kind in METRIC_TYPES.items():
        v = m.get(k, ...)
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        ok = {
            _NUMBER: number,
            _NUMBER_OR_NULL: number or v is None,
            _FLAG: isinstance(v, bool),
            _TEXT: isinstance(v, str),
        }[kind]
        if not ok:
            return False
    return all(
        isinstance(v, (int, float, str, bool, list, dict)) or v is None
        for v in m.values()
    )


def clean_json(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: clean_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [clean_json(x) for x in v]
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v


def _plan_pass(base, cases, store, ball_radius, twin):
    """One pass over the cases: each resolved, validated and keyed. Returns
    (slots: (values, record path) of every case, in order; todo: (values,
    overrides, key, path, compressed scenario) of those with no finished
    record)."""
    resolve = None
    slots, todo = [], []
    for c in cases:
        if "scenario_yaml" not in c:
            if resolve is None:
                resolve = ScenarioResolver(base)
            c = case_entry(c["values"], c["overrides"], resolve(c["overrides"]))
        systems = c["systems"]
        key = case_key(case_yaml(c), ball_radius, twin, systems)
        path = store / f"{key}.json"
        slots.append((c["values"], path))
        if read_record(path, key) is None:
            todo.append((c["values"], c["overrides"], key, path, c["scenario_yaml"]))
    return slots, todo


def run_cases(
    base,
    cases,
    out,
    engine: Engine | None = None,
    ball_radius: float = 0.05,
    progress=None,
    twin: bool = True,
) -> list[dict]:
    """Runs the cases not yet finished in out/cases on the engine.

    `engine.run_tasks` runs them serially, in ``engine.jobs`` processes, or
    on the Dask cluster at ``engine.scheduler``; the client writes each case file as its
    result comes back. Every case is resolved, validated and keyed before
    the first one runs, in one pass that keeps only what running needs: a
    finished case its grid values and file, a case to run its compressed
    scenario. A `CasePlan` is made one case at a time during that pass.

    Parameters
    ----------
    base : str or pathlib.Path
        The scenario: a built-in name or a YAML file.
    cases : iterable of dict
        {'values', 'overrides'} (the case's overrides, all of them) or a
        `case_entry`; a `CasePlan`.
    out : str or pathlib.Path
        The study's folder; the case files go to out/cases.
    engine : Engine or None
        Where the cases run and their time limit; None: ``Engine()``.
    ball_radius : float
        The radius r of the ball ‖X‖₂ ≤ r whose entry the metrics time.
    progress : callable or None
        ``progress(done, total, case)``, called as cases finish.
    twin : bool
        Also run an output-feedback case's state-feedback twin.

    Returns
    -------
    list of dict
        One row per case, in order: its values, status and metrics.

    Raises
    ------
    ValueError
        A case refused, before any case runs.
    """
    V.positive("run_cases", "ball_radius", ball_radius)
    engine = Engine() if engine is None else engine
    if not isinstance(engine, Engine):
        raise ValueError(
            f"run_cases: engine must be an Engine, got {type(engine).__name__}"
        )
    out = Path(out)
    store = out / "cases"
    slots, todo = _plan_pass(base, cases, store, ball_radius, twin)
    store.mkdir(parents=True, exist_ok=True)
    total, done = len(slots), len(slots) - len(todo)
    if progress:
        progress(done, total, None)
    tasks = [
        (yaml_z, str(base), overrides, ball_radius, key, engine.case_timeout, twin)
        for _, overrides, key, _, yaml_z in todo
    ]
    for i, record in run_tasks(compute_case, tasks, engine.jobs, engine.scheduler):
        values, overrides, key, path, _ = todo[i]
        if isinstance(record, Lost):
            record = {
                "key": key,
                "base": str(base),
                "overrides": overrides,
                "status": f"failed: {record.reason}",
                "metrics": {},
            }
        write_record(path, record)
        done += 1
        if progress:
            progress(
                done, total, {"values": values, "overrides": overrides, "key": key}
            )
    return [_row(values, path) for values, path in slots]


def _row(values: dict, path: Path) -> dict:
    """The table row of a case: its grid values, then its record's scalar
    metrics and status."""
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        rec = {"status": "failed: worker died", "metrics": {}}
    row = dict(values)
    row.update(
        {
            ("run_status" if k == "status" else k): v
            for k, v in rec["metrics"].items()
            if not isinstance(v, (dict, list))
        }
    )
    row["status"] = rec["status"]
    return row


def failed_count(rows) -> int:
    return sum(r.get("status") != "ok" for r in rows)
