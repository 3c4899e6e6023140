"""Studies at scale: the engine's throughput and the case store.

    python benchmarks/studies.py [--cases 40] [--rounds 3] [--store-cases 10000]
                                 [--pair-rounds 20] [--out docs/benchmarks]

1. Throughput: one 40-case sweep (the output-feedback scenario in rti
   mode, 2 s, with its state-feedback twin, over X(0)) run serially
   (`jobs=1`), in a fresh 2-process pool (`jobs=2`), and on 2-worker Dask
   LocalClusters (one thread per worker process): one with Dask's default
   worker settings, one from `engine.local_cluster` (`WORKER_CONFIG`:
   profiler off, quieter event loop). Each cluster runs the sweep twice:
   its first study (the workers import and build everything once) and the
   next one (the workers stay up between a session's studies, as in
   `reproduce`). Every run goes into a fresh folder and its results are
   checked equal to the serial ones. The engines take turns, `--rounds`
   times, and the table gives the median over the rounds: wall time,
   cases per minute, speed-up (median serial wall / median wall, with the
   range of the per-round ratios), the case time inside the workers
   against the serial case time, and the engine overhead per case: the
   workers' time not spent inside the cases, (workers · wall − Σ case
   time) / Σ case time, case time measured in the worker.
2. One case's time on one worker: the same case (output feedback, rti,
   5 s) on a 1-process pool, on a 1-worker Dask LocalCluster with Dask's
   default settings and on a 1-worker `local_cluster`, the three taking
   turns `--pair-rounds` times (one core busy at a time, so the machine's
   own two-at-a-time slowdown is out of it): median, p95 and max of the
   case time, and the median of the per-round ratio to the pool's.
3. A 10 000-case study's set-up: `expand` (a lazy plan, each grid value
   checked once), `CasePlan.check` (every case resolved and validated,
   none kept, as `sweep` does before anything runs) and `run_cases` on a
   store where every case is already done (each case made again, keyed,
   its record found and read, the table rebuilt; nothing runs).
4. The case store at 10 000 cases: the package's one-JSON-file-per-case
   store (`sweep.write_record`, `sweep.read_record`: atomic replace)
   against one SQLite table (WAL, one transaction per case) written here:
   time per case written, and the time to resume (look every key up) and
   rebuild the table (read every record).
"""

import argparse
import contextlib
import hashlib
import json
import math
import os
import platform
import shutil
import sqlite3
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from drake_ofnmpc.provenance import header
from drake_ofnmpc.studies.cases import case_yaml, compute_case, run_cases, write_record
from drake_ofnmpc.studies.engine import Engine, local_cluster
from drake_ofnmpc.studies.sweep import expand

SAME = ("cost", "final_state_norm", "max_abs_u", "max_state_err_vs_sf")
SERIAL = "serial"
DEFAULT = "dask LocalCluster, Dask's default worker settings"
QUIET = "dask `local_cluster` (WORKER_CONFIG)"


@contextlib.contextmanager
def _dask_defaults():
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield cluster


def throughput(n_cases: int, rounds: int, tmp: Path) -> list[dict]:
    xs = [round(0.2 + 1.0 * i / max(1, n_cases - 1), 6) for i in range(n_cases)]
    grid = {"X0": [[x, 0.0, x, 0.0] for x in xs]}
    fixed = ["duration=2.0", "controller.mode=rti"]
    cases = expand("output_feedback", fixed, grid)
    runs: dict[str, list[tuple[float, float]]] = {}
    workers = {}
    ref = []

    def one(label, n_workers, r, **kw):
        t0 = time.perf_counter()
        out = run_cases(
            "output_feedback",
            [dict(c) for c in cases],
            tmp / f"{label}-{r}",
            Engine(**kw),
        )
        wall = time.perf_counter() - t0
        assert all(o["status"] == "ok" for o in out), label
        if not ref:
            ref.append(out)
        for a, b in zip(ref[0], out):
            assert all(a[k] == b[k] for k in SAME), label
        busy = sum(float(o["case_wall_s"]) for o in out)
        runs.setdefault(label, []).append((wall, busy))
        workers[label] = n_workers
        print(
            f"round {r}: {label}: wall {wall:.2f} s, case time {busy:.2f} s", flush=True
        )

    for r in range(rounds):
        one(SERIAL, 1, r, jobs=1)
        one("process pool (fresh)", 2, r, jobs=2)
        for name, start in ((DEFAULT, _dask_defaults), (QUIET, local_cluster)):
            with start() as cluster:
                one(f"{name}, first study", 2, r, scheduler=cluster.scheduler_address)
                one(f"{name}, next study", 2, r, scheduler=cluster.scheduler_address)
    serial_wall = [w for w, _ in runs[SERIAL]]
    serial_busy = statistics.median(b for _, b in runs[SERIAL])
    rows = []
    for label, v in runs.items():
        wall = statistics.median(w for w, _ in v)
        busy = statistics.median(b for _, b in v)
        ratios = [s / w for s, (w, _) in zip(serial_wall, v)]
        n = workers[label]
        rows.append(
            dict(
                engine=label,
                workers=n,
                rounds=len(v),
                wall_s=wall,
                cases_per_min=60.0 * len(cases) / wall,
                speedup=statistics.median(serial_wall) / wall,
                speedup_min=min(ratios),
                speedup_max=max(ratios),
                case_time_vs_serial=busy / serial_busy,
                # the workers' time not spent inside the cases
                overhead=statistics.median((n * w - b) / b for w, b in v),
            )
        )
    return rows


def one_worker(rounds: int) -> list[dict]:
    import concurrent.futures as cf
    import multiprocessing

    from distributed import Client, LocalCluster

    from drake_ofnmpc.studies import engine
    from drake_ofnmpc.studies.cases import compute_case
    from drake_ofnmpc.systems.scenario import load_scenario, scenario_to_yaml

    sc = load_scenario(
        "output_feedback", ["duration=5.0", "controller.mode=rti", "X0=[0.7,0,0.7,0]"]
    )
    task = (scenario_to_yaml(sc), "output_feedback", [], 0.05, "k", math.inf, True)
    with contextlib.ExitStack() as stack:
        with engine._single_threaded_children():
            pool = stack.enter_context(
                cf.ProcessPoolExecutor(
                    1, mp_context=multiprocessing.get_context("spawn")
                )
            )
            pool.submit(int).result()  # started while the variables are set
        plain = stack.enter_context(
            LocalCluster(
                n_workers=1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
        )
        quiet = stack.enter_context(engine.local_cluster(1))
        clients = [
            stack.enter_context(Client(c, set_as_default=False)) for c in (plain, quiet)
        ]
        runs = {
            "process pool": lambda: pool.submit(compute_case, *task).result(),
            "Dask worker, Dask's default settings": lambda: (
                clients[0].submit(compute_case, *task, pure=False).result()
            ),
            "Dask worker, WORKER_CONFIG": lambda: (
                clients[1].submit(compute_case, *task, pure=False).result()
            ),
        }
        for run in runs.values():
            run()  # imports and first builds
        times = {k: [] for k in runs}
        for _ in range(rounds):
            for k, run in runs.items():
                rec = run()
                assert rec["status"] == "ok", rec
                times[k].append(rec["metrics"]["case_wall_s"])
    base = times["process pool"]
    rows = []
    for k, v in times.items():
        rows.append(
            dict(
                worker=k,
                rounds=rounds,
                median_s=statistics.median(v),
                p95_s=float(np.percentile(v, 95)),
                max_s=max(v),
                vs_pool=statistics.median(a / b for a, b in zip(v, base)),
            )
        )
        print(rows[-1], flush=True)
    return rows


def study_setup(n: int, tmp: Path) -> dict:
    from drake_ofnmpc.studies.cases import case_key

    xs = [round(-1.0 + 2.0 * i / max(1, n - 1), 9) for i in range(n)]
    t0 = time.perf_counter()
    # two keys, so that `expand` checks each value once and `check` the
    # product (with one key they are the same cases)
    grid = {"X0": [[x, 0, x, 0] for x in xs[: n // 2]], "duration": [1.0, 1.1]}
    cases = expand("state_feedback", [], grid)
    n = len(cases)
    t_expand = time.perf_counter() - t0
    t0 = time.perf_counter()
    cases.check()
    t_check = time.perf_counter() - t0
    (tmp / "cases").mkdir(parents=True)
    # the metrics of one real case, in every record (they pass the
    # store's schema check as any finished case does)
    metrics = compute_case(
        case_yaml(cases[0]), "state_feedback", [], 0.05, "k", math.inf
    )["metrics"]
    for c in cases:  # every case done: a record under its key
        key = case_key(case_yaml(c), 0.05, True, c["systems"])
        rec = {"key": key, "base": "state_feedback", "overrides": c["overrides"]}
        write_record(
            tmp / "cases" / f"{key}.json",
            {**rec, "status": "ok", "metrics": metrics},
        )
    calls = []
    t0 = time.perf_counter()
    rows = run_cases(
        "state_feedback",
        cases,
        tmp,
        Engine(jobs=1),
        progress=lambda d, t, c: calls.append(d),
    )
    t_resume = time.perf_counter() - t0
    assert calls == [n] and len(rows) == n  # nothing ran
    out = dict(
        cases=n,
        expand_s=t_expand,
        expand_ms_per_case=1e3 * t_expand / n,
        check_s=t_check,
        check_ms_per_case=1e3 * t_check / n,
        resume_s=t_resume,
        resume_ms_per_case=1e3 * t_resume / n,
    )
    print(out, flush=True)
    return out


def _record(i):
    key = hashlib.sha256(str(i).encode()).hexdigest()[:24]
    return {
        "key": key,
        "base": "output_feedback",
        "overrides": [f"X0=[{i}, 0, 0, 0]"],
        "status": "ok",
        # the fields every finished case has (sweep.METRIC_TYPES), and more
        "metrics": {
            **{f"m{j}": j * 0.1 + i for j in range(28)},
            **{k: 1.0 for k in ("duration_s", "final_state_norm", "max_abs_u")},
            **{k: 1.0 for k in ("cost", "settling_time_s", "ball_entry_time_s")},
            **{k: 1.0 for k in ("ball_radius", "case_wall_s", "max_state_violation")},
            "converged": True,
            "hard_feasible_at_0": True,
            "status": "ok",
        },
    }


def case_store(n: int, tmp: Path) -> list[dict]:
    from drake_ofnmpc.studies.cases import read_record

    recs = [_record(i) for i in range(n)]
    d = tmp / "files"
    d.mkdir(parents=True)
    t0 = time.perf_counter()
    for r in recs:
        write_record(d / f"{r['key']}.json", r)
    t_write = time.perf_counter() - t0
    t0 = time.perf_counter()
    got = [read_record(d / f"{r['key']}.json", r["key"]) for r in recs]
    t_read = time.perf_counter() - t0
    assert all(g is not None for g in got)
    size = sum(p.stat().st_size for p in d.iterdir())
    rows = [
        dict(
            store="one JSON file per case (the package's)",
            write_ms_per_case=1e3 * t_write / n,
            resume_and_rebuild_s=t_read,
            size_mb=size / 1e6,
        )
    ]
    db = tmp / "cases.sqlite"
    con = sqlite3.connect(db)
    con.execute("pragma journal_mode=wal")
    con.execute("pragma synchronous=normal")
    con.execute("create table cases (key text primary key, status text, record text)")
    t0 = time.perf_counter()
    for r in recs:
        with con:  # one transaction per case: a kill loses at most that case
            con.execute(
                "insert or replace into cases values (?, ?, ?)",
                (r["key"], r["status"], json.dumps(r)),
            )
    t_write = time.perf_counter() - t0
    t0 = time.perf_counter()
    table = {
        k: json.loads(v)
        for k, v in con.execute("select key, record from cases where status = 'ok'")
    }
    got = [table.get(r["key"]) for r in recs]
    t_read = time.perf_counter() - t0
    assert all(g is not None for g in got)
    con.close()
    size = sum(p.stat().st_size for p in tmp.glob("cases.sqlite*"))
    rows.append(
        dict(
            store="SQLite (WAL, a transaction per case)",
            write_ms_per_case=1e3 * t_write / n,
            resume_and_rebuild_s=t_read,
            size_mb=size / 1e6,
        )
    )
    for r in rows:
        print(r, flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--pair-rounds", type=int, default=20)
    ap.add_argument("--store-cases", type=int, default=10000)
    ap.add_argument("--out", default="docs/benchmarks")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="ofnmpc_studies_"))
    try:
        tp = throughput(args.cases, args.rounds, tmp / "throughput")
        ow = one_worker(args.pair_rounds)
        su = study_setup(args.store_cases, tmp / "setup")
        st = case_store(args.store_cases, tmp / "store")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    report = dict(
        machine=f"{platform.machine()}, {os.cpu_count()} cores",
        throughput=tp,
        one_worker=ow,
        study_setup=su,
        store=st,
    )
    (out / "studies.json").write_text(json.dumps(report, indent=2))
    lines = [
        f"Throughput: a {args.cases}-case sweep (output feedback, rti, 2 s each, "
        "with its state-feedback twin), "
        f"{os.cpu_count()} cores; medians over {args.rounds} rounds, the engines "
        "taking turns (speed-up: median serial wall / median wall, the range "
        "is that of the per-round ratios).",
        "",
        "| engine | workers | wall [s] | cases / min | speed-up (range) "
        "| case time vs serial | overhead per case |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in tp:
        lines.append(
            f"| {r['engine']} | {r['workers']} | {r['wall_s']:.1f} | "
            f"{r['cases_per_min']:.0f} | {r['speedup']:.2f} "
            f"({r['speedup_min']:.2f}–{r['speedup_max']:.2f}) | "
            f"{r['case_time_vs_serial']:.2f} | {r['overhead']:.1%} |"
        )
    lines += [
        "",
        "One case (output feedback, rti, 5 s) on one worker, "
        f"{args.pair_rounds} rounds taking turns:",
        "",
        "| worker | median [s] | p95 [s] | max [s] | vs the pool's (median ratio) |",
        "|---|---|---|---|---|",
    ]
    for r in ow:
        lines.append(
            f"| {r['worker']} | {r['median_s']:.3f} | {r['p95_s']:.3f} | "
            f"{r['max_s']:.3f} | {r['vs_pool']:.2f} |"
        )
    lines += [
        "",
        f"A {su['cases']}-case study's set-up: `expand` (a lazy plan, each grid "
        f"value checked once) {su['expand_s']:.2f} s; checking every case "
        f"(resolved and validated, none kept) {su['check_s']:.1f} s "
        f"({su['check_ms_per_case']:.2f} ms per case); resuming it with every case "
        f"done (made again, keyed, found, read, the table rebuilt) "
        f"{su['resume_s']:.1f} s ({su['resume_ms_per_case']:.2f} ms per case).",
        "",
        f"Case store at {args.store_cases} cases:",
        "",
        "| store | write [ms/case] | resume + rebuild [s] | size [MB] |",
        "|---|---|---|---|",
    ]
    for r in st:
        lines.append(
            f"| {r['store']} | {r['write_ms_per_case']:.3f} | "
            f"{r['resume_and_rebuild_s']:.2f} | {r['size_mb']:.1f} |"
        )
    (out / "studies.md").write_text(header() + "\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
