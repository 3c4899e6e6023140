"""The study engine: the same cases on a Dask cluster (an in-process
LocalCluster with 2 workers), a process pool and serially give the same
results; the client alone writes the case files; failed cases are recorded
and the study goes on; the CLI takes --scheduler."""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("distributed")
from distributed import Client  # noqa: E402

from drake_ofnmpc.cli import main  # noqa: E402
from drake_ofnmpc.studies.cases import case_yaml, run_cases  # noqa: E402
from drake_ofnmpc.studies.engine import (  # noqa: E402
    WORKER_CONFIG,
    Engine,
    Lost,
    local_cluster,
    run_tasks,
    worker_environment,
)
from drake_ofnmpc.studies.sweep import expand  # noqa: E402
from drake_ofnmpc.systems.scenario import scenario_from_yaml  # noqa: E402

# deterministic metrics (timings excluded)
SAME = ("cost", "final_state_norm", "settling_time_s", "max_abs_u", "ball_entry_time_s")


@pytest.fixture(scope="module")
def cluster():
    with local_cluster(2, processes=False) as c:
        yield c


def _worker_loop(dask_worker):
    cbs = dask_worker.periodic_callbacks
    return sorted(cbs), cbs["tick"].callback_time, cbs["monitor"].callback_time


def test_local_cluster_workers_run_without_the_profiler_and_slow_ticks(cluster):
    """WORKER_CONFIG reaches the workers: no profiler callback, the event
    loop's self-timing every 1 s (Dask's default 20 ms), the system monitor
    every 5 s (default 0.5 s); periods in ms as tornado holds them."""
    with Client(cluster) as client:
        got = client.run(_worker_loop)
    assert len(got) == 2
    for names, tick_ms, monitor_ms in got.values():
        assert "profile" not in names and "profile-cycle" not in names
        assert tick_ms == 1000.0 and monitor_ms == 5000.0


def _listening(cluster) -> list:
    return [
        s.getsockname()[:2] for s in cluster.scheduler.http_server._sockets.values()
    ]


def test_local_cluster_serves_http_on_the_loopback_only(cluster):
    """Dask's scheduler always starts an HTTP server (health and metrics
    routes); Dask's default puts it on every interface at port 8787. Here it
    is on 127.0.0.1 at a free port, and no dashboard is served."""
    (host, port), *more = _listening(cluster)
    assert not more and host == "127.0.0.1" and port != 8787
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=0, processes=False, dashboard_address=None
    ) as dask_default:  # what local_cluster keeps clear of
        assert ("0.0.0.0", 8787) in _listening(dask_default) or any(
            h in ("0.0.0.0", "::") for h, _ in _listening(dask_default)
        )


def test_worker_environment_is_what_dask_reads_and_what_the_readme_exports():
    env = worker_environment()
    code = (
        "import json, dask, distributed; "
        f"print(json.dumps([dask.config.get(k) for k in {list(WORKER_CONFIG)!r}]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert json.loads(out.splitlines()[-1]) == list(WORKER_CONFIG.values())
    readme = (Path(__file__).parents[1] / "docs" / "guide" / "cli.md").read_text()
    exported = dict(re.findall(r"\b(DASK_[A-Z_]+)=(\S+)", readme))
    assert exported == env


def _square(x, y):
    return x * x + y


def test_run_tasks_returns_every_result_on_every_engine(cluster):
    tasks = [(i, 1) for i in range(6)]
    want = {i: i * i + 1 for i in range(6)}
    with Client(cluster) as client:
        for kw in (
            {"jobs": 1},
            {"scheduler": client},
            {"scheduler": cluster.scheduler_address},
        ):
            got = dict(run_tasks(_square, tasks, **kw))
            assert got == want, kw


def test_cluster_sweep_equals_serial_and_resumes(cluster, tmp_path):
    cases = expand(
        "state_feedback", ["duration=0.3"], {"X0": [[0.9, 0, 0.9, 0], [0.3, 0, 0.6, 0]]}
    )
    serial = run_cases(
        "state_feedback", [dict(c) for c in cases], tmp_path / "a", Engine(jobs=1)
    )
    dask_rows = run_cases(
        "state_feedback",
        [dict(c) for c in cases],
        tmp_path / "b",
        Engine(scheduler=cluster.scheduler_address),
    )
    assert [r["status"] for r in dask_rows] == ["ok", "ok"]
    for a, b in zip(serial, dask_rows):
        for k in SAME:
            assert a[k] == b[k], k  # the same computation, bit for bit
    # the client wrote one complete file per case, and a rerun reuses them
    files = sorted((tmp_path / "b" / "cases").glob("*.json"))
    assert len(files) == 2 and all(
        json.loads(f.read_text())["status"] == "ok" for f in files
    )
    calls = []
    again = run_cases(
        "state_feedback",
        [dict(c) for c in cases],
        tmp_path / "b",
        Engine(scheduler=cluster.scheduler_address),
        progress=lambda done, total, case: calls.append((done, total, case)),
    )
    assert calls == [(2, 2, None)]  # nothing ran again
    assert [r["cost"] for r in again] == [r["cost"] for r in dask_rows]


def test_a_case_over_its_timeout_is_recorded_failed_and_the_study_goes_on(
    cluster, tmp_path
):
    cases = expand("output_feedback", ["duration=2.0"], {"observer.e": [0.01, 0.02]})
    rows = run_cases(
        "output_feedback",
        cases,
        tmp_path / "t",
        Engine(scheduler=cluster.scheduler_address, case_timeout=0.05),
    )
    assert [r["status"] for r in rows] == ["failed: timeout", "failed: timeout"]
    assert all(r["run_status"] == "timeout" for r in rows)


def test_cli_sweep_on_a_scheduler(cluster, tmp_path, capsys):
    out = tmp_path / "cli"
    argv = [
        "sweep",
        "--scenario",
        "state_feedback",
        "--set",
        "duration=0.2",
        "--grid",
        "controller.N=20,40",
        "--scheduler",
        cluster.scheduler_address,
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    text = (out / "sweep.csv").read_text().splitlines()
    assert len(text) == 3 and text[0].startswith("controller.N,")


def test_cli_refuses_a_bad_or_unreachable_scheduler(tmp_path, capsys):
    out = tmp_path / "x"
    base = ["sweep", "--grid", "observer.e=0.01", "--out", str(out)]
    assert main([*base, "--scheduler", "not an address"]) == 2
    assert "--scheduler = 'not an address'" in capsys.readouterr().err
    assert main([*base, "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err
    assert not out.exists()  # nothing written


def _die_on_two(i):
    import os
    import time

    if i == 2:
        time.sleep(0.5)  # the others finish first
        os._exit(1)  # the worker process dies
    return i


def test_a_dead_worker_loses_only_what_it_held():
    """Process pool: the case whose worker dies comes back as Lost (the
    caller records it `failed: worker died`, and a rerun recomputes it);
    the cases finished before are kept."""
    got = dict(run_tasks(_die_on_two, [(0,), (1,), (2,)], jobs=2))
    assert got[2] == Lost("worker died")
    assert got[0] == 0 and got[1] == 1


def test_expand_sets_n_from_delta_and_reports_progress():
    """A δ grid without N gets N = Tp/δ (the horizon kept); progress is
    called once per validated case."""
    calls = []
    cases = expand(
        "state_feedback",
        ["controller.Tp=0.2"],
        {"controller.delta": [0.01, 0.02, 0.04]},
        progress=lambda done, total, case: calls.append((done, total)),
    )
    scenarios = [scenario_from_yaml(case_yaml(c)) for c in cases]
    assert [s.controller.N for s in scenarios] == [20, 10, 5]
    assert all(s.controller.Tp == 0.2 for s in scenarios)
    assert calls == [(1, 3), (2, 3), (3, 3)]


def _sweep_on(out, scheduler) -> list[str]:
    """A one-case sweep's command line on the given scheduler."""
    return [
        "sweep",
        "--grid",
        "observer.e=0.01",
        "--out",
        str(out),
        "--scheduler",
        scheduler,
    ]


def test_cli_refuses_a_listener_that_is_not_dask_without_hanging(tmp_path, capsys):
    """A TCP listener that accepts and never speaks (once: a hang), and one
    that speaks something else."""
    import socket
    import threading

    import drake_ofnmpc.commands.scheduler as scheduler

    def serve(sock, reply):
        while True:
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            if reply:
                conn.sendall(reply)
            conns.append(conn)

    conns = []
    out = tmp_path / "x"
    for reply, needle in (
        (b"", "no Dask handshake within 0.5 s"),
        (b"HTTP/1.1 200 OK\r\n\r\n", "answers, but not as a Dask scheduler"),
    ):
        sock = socket.socket()
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        threading.Thread(target=serve, args=(sock, reply), daemon=True).start()
        old = scheduler.HANDSHAKE_TIMEOUT
        scheduler.HANDSHAKE_TIMEOUT = 0.5  # the bound is the subject, not its size
        try:
            rc = main(_sweep_on(out, f"127.0.0.1:{port}"))
        finally:
            scheduler.HANDSHAKE_TIMEOUT = old
            sock.close()
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and needle in err[0], err
    assert not out.exists()


def test_cli_refuses_other_schemes_in_one_line(tmp_path, capsys):
    rc = main(["sweep", "--grid", "observer.e=0.01", "--scheduler", "ucx://h:1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "other schemes are not supported" in err[0]


def test_cli_gives_up_on_a_scheduler_without_workers(tmp_path, capsys):
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as c:
        out = tmp_path / "x"
        rc = main([*_sweep_on(out, c.scheduler_address), "--startup-timeout", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "no worker joined within 1 s (--startup-timeout)" in err[-1]
    assert not out.exists()


def test_engine_settings_are_checked_at_construction(tmp_path):
    assert Engine() == Engine(jobs=0, scheduler=None, case_timeout=math.inf)
    with pytest.raises(ValueError, match=r"^Engine\.jobs = -1: must be an integer"):
        Engine(jobs=-1)
    with pytest.raises(ValueError, match=r"^Engine\.jobs = 1\.0: must be an integer"):
        Engine(jobs=1.0)
    with pytest.raises(ValueError, match=r"^Engine\.case_timeout = 0\.0:"):
        Engine(case_timeout=0.0)
    with pytest.raises(ValueError, match=r"^Engine\.case_timeout = nan:"):
        Engine(case_timeout=math.nan)
    with pytest.raises(
        ValueError, match="run_cases: engine must be an Engine, got int"
    ):
        run_cases("state_feedback", [], tmp_path, 2)
