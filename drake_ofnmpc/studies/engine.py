"""Where a study's cases run: in this process, in a local process pool, or
on a Dask cluster.

Every engine runs the same pure function on every case and hands each
result back to the client as it finishes; only the client writes the
output folder, so workers need no shared disk. The function never raises
(a failing case returns its error as its record); a worker that dies, or a
case lost with its worker, comes back as None and is recorded failed by
the caller.

- `jobs = 1` and no scheduler: serial, in this process.
- `jobs = N` (0: one per core) and no scheduler: N spawned processes
  (concurrent.futures), Ctrl-C stops them and they die with the client
  (kill -9 included); a worker that dies costs only the task it held
  (`LOST_ATTEMPTS`).
- `scheduler`: the address of a running `dask.distributed` scheduler
  (`tcp://host:8786`, as `dask scheduler` prints it), or a
  `distributed.Client`; the cases go to its workers (`dask worker ADDRESS`
  on each machine), each a task of its own.

Dask workers run a task in a thread beside their event loop, which by
default wakes every 10 ms to sample the task's stack (the profiler), every
20 ms to time itself and every 0.5 s to read the system's counters. Each
wake-up takes the GIL from the case. `WORKER_CONFIG` turns the profiler
off and slows the other two to 1 s and 5 s (only the dashboard loses by
it: no profile page, slower live plots). One case on one worker took
1.15× its process-pool time with Dask's defaults and 1.07× with
`WORKER_CONFIG` (`python benchmarks/studies.py`, the engines taking
turns). `local_cluster` starts workers with it; for workers started by
hand, `worker_environment()` gives the same settings as environment
variables (the cluster commands of docs/guide/cli.md export them).
"""

import concurrent.futures as cf
import contextlib
import dataclasses
import math
import multiprocessing
import os
import typing
from concurrent.futures import CancelledError

from .. import validation as V


@dataclasses.dataclass(frozen=True)
class Engine:
    """Where a study's cases run, and how long each may take: the settings
    every study shares (`run_cases`, `run_sweep`, `run_montecarlo`,
    `run_roa`; the command line's --jobs, --scheduler and --case-timeout).

    Raises
    ------
    ValueError
        A field out of range, named, at construction.
    """

    jobs: int = 0
    """Local processes (0: one per core, 1: serially in this process)."""
    scheduler: typing.Any = None
    """A Dask scheduler's address (tcp://host:8786) or a `distributed.Client`
    to run the cases on instead; None: local."""
    case_timeout: float = math.inf
    """Wall seconds per simulation of a case; past it the simulation stops
    itself and the case is recorded failed: timeout (inf: no limit)."""

    def __post_init__(self):
        V.integer("Engine", "jobs", self.jobs, 0, 4096)
        V.positive(
            "Engine", "case_timeout", self.case_timeout, hi=math.inf, allow_inf=True
        )


_STARTED = None
"""In a pool worker: the queue on which it says which task it starts."""


def _worker_init(parent_pid: int, started) -> None:
    """A pool worker leaves Ctrl-C to the client, which stops it, and dies
    with its parent, kill -9 included (Linux's parent-death signal; where
    there is none, the worker checks its parent at every task)."""
    import signal

    global _STARTED
    _STARTED = started
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent_pid)


def _die_with_parent(parent_pid: int) -> None:
    import signal

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent_pid:  # the parent died before the call
        os._exit(1)


def _tracked(index: int, parent_pid: int, fn, *args):
    """Runs fn(*args) in a pool worker, first telling the client that this
    task started (so a worker's death is charged to the task it held)."""
    if os.getppid() != parent_pid:  # pragma: no cover - orphaned
        os._exit(1)
    if _STARTED is not None:
        _STARTED.put(index)
    return fn(*args)


WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


def worker_environment() -> dict[str, str]:
    """`WORKER_CONFIG` as the environment variables Dask reads at start
    (`DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`, ...)."""
    return {
        "DASK_" + "__".join(k.replace("-", "_").upper().split(".")): str(v)
        for k, v in WORKER_CONFIG.items()
    }


@contextlib.contextmanager
def local_cluster(n_workers: int = 2, processes: bool = True, **kwargs):
    """A Dask `distributed.LocalCluster` of one-thread workers.

    The workers use `WORKER_CONFIG` (BLAS pinned to one thread). There is no
    dashboard unless `dashboard_address` is given; without it, the HTTP
    server Dask's scheduler always starts listens on the loopback only, at
    a free port (Dask's own default is port 8787 on every interface).

    Parameters
    ----------
    n_workers : int
        The number of workers.
    processes : bool
        Workers in processes (False: threads of this process).
    **kwargs
        Passed on to `distributed.LocalCluster`.

    Returns
    -------
    distributed.LocalCluster
        The running cluster; close it (or use it as a context manager).
    """
    import dask
    from distributed import LocalCluster

    from .. import validation as V

    n_workers = V.integer("local_cluster", "n_workers", n_workers, 1, 4096)
    if "dashboard_address" not in kwargs:
        # Dask's scheduler serves HTTP (health and metrics routes) even
        # without a dashboard, by default on every interface at port 8787:
        # here on the loopback only, at a free port, with no dashboard
        kwargs["dashboard_address"] = "127.0.0.1:0"
        kwargs["scheduler_kwargs"] = {
            "dashboard": False,
            **kwargs.get("scheduler_kwargs", {}),
        }
    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=processes, **kwargs
        )
    with cluster:
        yield cluster


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded_children():
    """Processes spawned inside see one BLAS/OpenMP thread (unless the user
    set these variables); this process's environment is restored after."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_tasks(
    fn: typing.Callable,
    tasks: list[tuple],
    jobs: int = 0,
    scheduler=None,
) -> typing.Iterator[tuple[int, typing.Any]]:
    """Yields (index, fn(*tasks[index])) as the calls finish, in any order;
    the result is a `Lost` when the call was lost (its worker died, the
    cluster lost the task), saying why; raises `SchedulerLost` when the Dask
    scheduler goes away."""
    if not tasks:
        return
    if scheduler is not None:
        yield from _dask(fn, tasks, scheduler)
        return
    jobs = jobs or min(len(tasks), os.cpu_count() or 1) or 1
    if jobs == 1:
        for i, t in enumerate(tasks):
            yield i, fn(*t)
        return
    yield from _pool(fn, tasks, jobs)


LOST_ATTEMPTS = 2
"""A task whose worker dies this many times is given up (returned None):
a case that kills its worker every time (a crash in native code, memory)
costs only itself; the others in flight with it are run again."""


def _pool(fn, tasks, jobs):
    """`run_tasks` on a pool of `jobs` spawned processes. When a worker
    dies, the pool is restarted on the tasks not yet done; only the tasks
    that had started when it died are charged an attempt."""
    ctx = multiprocessing.get_context("spawn")
    pending = dict(enumerate(tasks))
    lost = dict.fromkeys(pending, 0)
    while pending:
        started = ctx.SimpleQueue()
        ex = cf.ProcessPoolExecutor(
            max_workers=min(jobs, len(pending)),
            mp_context=ctx,
            initializer=_worker_init,
            initargs=(os.getpid(), started),
        )
        broken = []
        try:
            # one BLAS thread per worker (as Dask's workers have): with a
            # thread pool each, N workers oversubscribe the cores (measured:
            # a 2-process pool 1.77× → 1.87× serial, benchmarks/studies.py)
            with _single_threaded_children():
                futs = {
                    ex.submit(_tracked, i, os.getpid(), fn, *t): i
                    for i, t in pending.items()
                }
            for f in cf.as_completed(futs):
                i = futs[f]
                try:
                    res = f.result()
                except cf.process.BrokenProcessPool:
                    broken.append(i)
                    continue
                del pending[i]
                yield i, res
        except BaseException:  # Ctrl-C: stop the workers, keep what finished
            for proc in list(getattr(ex, "_processes", {}).values()):
                proc.terminate()
            ex.shutdown(wait=False, cancel_futures=True)
            raise
        ex.shutdown(wait=True)
        held = set()
        while not started.empty():
            held.add(started.get())
        if not held.intersection(broken):  # died before any task started
            held = set(broken)
        for i in broken:
            if i in held:
                lost[i] += 1
                if lost[i] >= LOST_ATTEMPTS:
                    del pending[i]
                    yield i, Lost("worker died")


class Lost(typing.NamedTuple):
    """What `run_tasks` yields for a call whose result never came back."""

    reason: str
    """e.g. 'worker died', 'KilledWorker: ...' (recorded as the case's
    status: 'failed: <reason>')."""


class SchedulerLost(RuntimeError):
    """The Dask scheduler went away mid-study (the results that came back
    are kept; running the study again resumes it)."""


def _dask(fn, tasks, scheduler):
    import logging

    from distributed import Client, as_completed

    own = not isinstance(scheduler, Client)
    # the client's own log lines (reconnection attempts, shutdown) would
    # repeat what the study reports in one line
    quiet = logging.getLogger("distributed.client")
    level = quiet.level
    if own:
        quiet.setLevel(logging.CRITICAL)
    client = Client(scheduler, set_as_default=False) if own else scheduler
    address = getattr(client.scheduler, "address", str(scheduler))
    try:
        # pure=False: a case is one task even if its arguments repeat
        futs = [client.submit(fn, *t, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futs)}
        try:
            for f in as_completed(futs, loop=client.loop):
                try:
                    res = f.result()
                except Exception as err:
                    cancelled = isinstance(err, CancelledError)  # never by us
                    if cancelled or client.status not in ("running", "connecting"):
                        raise SchedulerLost(
                            f"the Dask scheduler at {address} went away "
                            f"({type(err).__name__}); the results that came "
                            "back are kept: run the command again to resume"
                        ) from None
                    msg = str(err).splitlines()[0][:200] if str(err) else ""
                    res = Lost(f"{type(err).__name__}: {msg}".rstrip(": "))
                yield index[f.key], res
        except BaseException:
            with contextlib.suppress(Exception):
                client.cancel(futs)
            raise
    finally:
        if own:
            with contextlib.suppress(Exception):
                client.close()
            quiet.setLevel(level)
