"""Studies at scale: the engine's throughput and the case store.

    python benchmarks/studies.py [--cases 40] [--store-cases 10000] [--out docs/benchmarks]

1. Throughput: one 40-case sweep (the output-feedback scenario in rti
   mode, 2 s, with its state-feedback twin, over X(0)) run serially
   (`jobs=1`), in a fresh 2-process pool (`jobs=2`) and on a 2-worker Dask
   LocalCluster (one thread per worker process) twice: its first study
   (the workers import and build everything once) and the next one (the
   workers stay up between a session's studies, as in `reproduce`). Each
   into a fresh folder; results checked equal to the serial ones. Cases per
   minute, speed-up over serial, and the engine overhead per case: the
   workers' time not spent inside the cases, (workers · wall − Σ case
   time) / Σ case time, case time measured in the worker.
2. The case store at 10 000 cases: the package's one-JSON-file-per-case
   store (`sweep.write_record`, `sweep.read_record`: atomic replace)
   against one SQLite table (WAL, one transaction per case) written here:
   time per case written, and the time to resume (look every key up) and
   rebuild the table (read every record).
"""

import argparse
import hashlib
import json
import os
import platform
import shutil
import sqlite3
import sys
import tempfile
import time
from pathlib import Path

from drake_ofnmpc.provenance import header
from drake_ofnmpc.studies.sweep import expand, run_cases, write_record

SAME = ("cost", "final_state_norm", "max_abs_u", "max_state_err_vs_sf")


def throughput(n_cases: int, tmp: Path) -> list[dict]:
    from distributed import Client, LocalCluster

    xs = [round(0.2 + 1.0 * i / max(1, n_cases - 1), 6) for i in range(n_cases)]
    grid = {"X0": [[x, 0.0, x, 0.0] for x in xs]}
    fixed = ["duration=2.0", "controller.mode=rti"]
    cases = expand("output_feedback", fixed, grid)
    rows = []
    ref = None

    def one(label, workers, **kw):
        nonlocal ref
        t0 = time.perf_counter()
        out = run_cases("output_feedback", [dict(c) for c in cases], tmp / label, **kw)
        wall = time.perf_counter() - t0
        assert all(r["status"] == "ok" for r in out), label
        busy = sum(float(r["case_wall_s"]) for r in out)
        if ref is None:
            ref = (wall, out)
        else:
            for a, b in zip(ref[1], out):
                assert all(a[k] == b[k] for k in SAME), label
        speedup = ref[0] / wall
        rows.append(
            dict(
                engine=label,
                workers=workers,
                wall_s=wall,
                cases_per_min=60.0 * len(cases) / wall,
                speedup=speedup,
                # the workers' time not spent inside the cases
                overhead=(workers * wall - busy) / busy,
            )
        )
        print(rows[-1], flush=True)

    one("serial", 1, jobs=1)
    one("process pool (fresh)", 2, jobs=2)
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        one("dask LocalCluster, first study", 2, scheduler=cluster.scheduler_address)
        with Client(cluster) as client:
            client.run(lambda: None)  # the workers stay up between studies
        one("dask LocalCluster, next study", 2, scheduler=cluster.scheduler_address)
    return rows


def _record(i):
    key = hashlib.sha256(str(i).encode()).hexdigest()[:24]
    return {
        "key": key,
        "base": "output_feedback",
        "overrides": [f"X0=[{i}, 0, 0, 0]"],
        "status": "ok",
        "metrics": {f"m{j}": j * 0.1 + i for j in range(40)},
    }


def case_store(n: int, tmp: Path) -> list[dict]:
    from drake_ofnmpc.studies.sweep import read_record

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
    ap.add_argument("--store-cases", type=int, default=10000)
    ap.add_argument("--out", default="docs/benchmarks")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="ofnmpc_studies_"))
    try:
        tp = throughput(args.cases, tmp / "throughput")
        st = case_store(args.store_cases, tmp / "store")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    report = dict(
        machine=f"{platform.machine()}, {os.cpu_count()} cores",
        throughput=tp,
        store=st,
    )
    (out / "studies.json").write_text(json.dumps(report, indent=2))
    lines = [
        f"Throughput: a {args.cases}-case sweep (output feedback, rti, 2 s each, "
        "with its state-feedback twin), "
        f"{os.cpu_count()} cores.",
        "",
        "| engine | workers | wall [s] | cases / min | speed-up | overhead per case |",
        "|---|---|---|---|---|---|",
    ]
    for r in tp:
        lines.append(
            f"| {r['engine']} | {r['workers']} | {r['wall_s']:.1f} | "
            f"{r['cases_per_min']:.0f} | {r['speedup']:.2f} | {r['overhead']:.1%} |"
        )
    lines += [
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
