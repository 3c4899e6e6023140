"""The `ofnmpc` command line (also `python -m drake_ofnmpc`).

    ofnmpc run [--scenario NAME|FILE] [--set key=value ...] [--out DIR]
               [--timeout S] [--force]
    ofnmpc reproduce [--out DIR] [--quick] [--jobs N] [--scheduler ADDRESS]
                 [--force]
    ofnmpc sweep [--scenario NAME|FILE] --grid key=v1,v2,... [--grid ...]
                 [--set key=value ...] [--out DIR] [--jobs N] [--ball R]
                 [--scheduler ADDRESS] [--case-timeout S] [--force]
    ofnmpc roa [--scenario NAME|FILE] [--axes A,B] [--n N] [--range LO:HI]
                 [--loop state|output|both] [--initial-estimate offset|measured]
                 [--duration S] [--set key=value ...] [--out DIR] [--jobs N]
                 [--scheduler ADDRESS] [--ball R] [--case-timeout S] [--force]
    ofnmpc montecarlo [--scenario NAME|FILE] [--n N] [--seed S] [--noise-std σ]
                 [--disturbance D] [--mismatch f] [--x0-spread r] [--out DIR]
                 [--jobs N] [--scheduler ADDRESS] [--case-timeout S] [--force]

Exit codes: 0 done; 2 bad arguments (one line naming the field, before
anything is simulated or written); 3 a run that could not finish (its
status is in summary.json: timeout, state_diverged, integration_failed)
or, for sweep and montecarlo, at least one failed case (the rest are
written); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 129 hung
up (SIGHUP): the partial output is removed in all three.

Output folders (--out): results are staged in a hidden folder and swapped
in only when complete. A folder that is not empty must be an earlier result
of the same command (marked by a `.ofnmpc` file listing what it wrote):
`run` and `reproduce` then replace those files, `sweep`, `montecarlo` and
`roa` resume from their case stores. Any other non-empty folder is refused
unless `--force`, which writes into it and removes only the files an
earlier ofnmpc result there lists, never anything else (`outdir.py`). A
folder that is or contains the working folder, the home folder or the root
is always refused, and nothing the scenario reads is ever removed.
"""

import argparse
import contextlib
import json
import math
import sys
import time
from pathlib import Path

from .outdir import OutputError, OutputFolder
from .progress import CaseProgress
from .studies.engine import SchedulerLost
from .systems.scenario import (
    BUILTIN_SCENARIOS,
    MODES,
    delta_rule,
    load_scenario,
    sets_key,
)

EXIT_USAGE, EXIT_RUN_FAILED, EXIT_INTERRUPTED = 2, 3, 130


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block), exit code 2."""

    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _output_dir(path, command: str, force: bool, stores=(), protect=()):
    """The output folder, checked and locked before anything runs (see
    `outdir.OutputFolder`); unlocked when the command returns."""
    folder = OutputFolder(path, command, force, stores=stores, protect=protect)
    _OPEN_FOLDERS.append(folder)
    return folder


_OPEN_FOLDERS: list = []


def _staged(out, work):
    """Runs work(stage_dir) and swaps its files into `out` when complete."""
    return out.staged(work)


MAX_CASES = 100_000
"""Cases a study may have unless --allow-large (docs/limits.md)."""


def _check_study_size(n: int, option: str, allow_large: bool) -> None:
    if n > MAX_CASES and not allow_large:
        raise UsageError(
            f"{option}: {n} cases, more than {MAX_CASES}; pass --allow-large to "
            "run a study this large"
        )


def _protected(name_or_file, scenario, systems=()) -> list:
    """The files a study reads, which --force must never remove: the
    scenario file and the source of every user module its systems load
    (the scenario's, and `systems`: those its cases set)."""
    from .sources import system_sources

    files = []
    if name_or_file not in BUILTIN_SCENARIOS and Path(str(name_or_file)).is_file():
        files.append(Path(str(name_or_file)))
    systems = set(scenario.user_systems()) | set(systems)
    for spec in sorted(systems):
        files += system_sources(spec)
    return files


def _runs_user_code(name_or_file, overrides) -> bool:
    """Whether loading the scenario imports a module that is not the
    package's: a scenario file, or an override of `system`."""
    if str(name_or_file) not in BUILTIN_SCENARIOS:
        return True
    return any(
        str(o).split("=", 1)[0].strip() in ("system", "plant_system") for o in overrides
    )


_CHECK_IN_CHILD = """
import sys
from drake_ofnmpc.systems.scenario import load_scenario
try:
    load_scenario(sys.argv[1], sys.argv[2:])
except ValueError as err:
    print(str(err), file=sys.stderr)
    sys.exit(2)
"""


def _check_user_code(name_or_file, overrides, timeout=None) -> None:
    """Loads the scenario once in a short-lived child process first, so that
    user code that aborts, crashes, exits or never returns is reported in
    one line instead of ending (or hanging) this process."""
    import signal
    import subprocess

    try:
        p = subprocess.run(
            [sys.executable, "-X", "faulthandler", "-c", _CHECK_IN_CHILD]
            + [str(name_or_file), *map(str, overrides)],
            capture_output=True,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        raise UsageError(
            f"scenario {name_or_file!r}: loading its system did not finish "
            f"within {timeout:g} s (the timeout)"
        ) from None
    if p.returncode == 0:
        return
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
    if p.returncode == EXIT_USAGE and lines:
        raise UsageError(lines[-1])
    if p.returncode < 0:
        try:
            what = f"was killed by {signal.Signals(-p.returncode).name}"
        except ValueError:
            what = f"was killed by signal {-p.returncode}"
    else:
        what = f"ended the interpreter with exit status {p.returncode}"
    raise UsageError(
        f"scenario {name_or_file!r}: loading its system {what} (user code: "
        "run its make() in Python to see why)"
    )


def _apply_delta_rule(args) -> None:
    """`--set controller.delta=…` without `controller.N`: N = Tp/δ is set
    and said on stderr (`scenario.delta_rule`, the sweep's rule too)."""
    overrides = getattr(args, "set", None)
    if not overrides or not hasattr(args, "scenario"):
        return
    if not sets_key(overrides, "controller.delta"):
        return
    if _runs_user_code(args.scenario, overrides):
        # user code is loaded in a child process first, never here before it
        timeout = getattr(args, "timeout", None) or getattr(args, "case_timeout", None)
        _check_user_code(args.scenario, overrides, timeout)
    try:
        args.set, note = delta_rule(args.scenario, overrides)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if note:
        print(f"ofnmpc {args.command}: {note}", file=sys.stderr)


def _scenario(name_or_file, overrides, build=False, timeout=None):
    """The validated scenario; build: also build its closed loop once (the
    terminal ingredients and the observer), so that nothing fails after
    staging. A scenario that runs user code is loaded in a child process
    first (`_check_user_code`)."""
    if _runs_user_code(name_or_file, overrides):
        _check_user_code(name_or_file, overrides, timeout)
    try:
        scenario = load_scenario(name_or_file, overrides)
        if build:
            from .systems.diagrams import check_buildable

            check_buildable(scenario)
        return scenario
    except ValueError as err:
        raise UsageError(str(err)) from None


def _json(data) -> str:
    """JSON with NaN/inf as null (strict JSON)."""
    from .studies.sweep import clean_json

    return json.dumps(clean_json(data), indent=2, allow_nan=False)


def _nonneg_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: must be an integer >= 0") from None
    if v < 0 or v > 4096:
        raise argparse.ArgumentTypeError(f"{v}: must be an integer in [0, 4096]")
    return v


def _finite_float(strict: bool):
    """argparse type: a finite number > 0 (strict) or >= 0."""
    bound = "> 0" if strict else ">= 0"

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r}: must be a number {bound}"
            ) from None
        if not (math.isfinite(v) and (v > 0 if strict else v >= 0)):
            raise argparse.ArgumentTypeError(
                f"{text!r}: must be a finite number {bound}"
            )
        return v

    return parse


_positive_float = _finite_float(strict=True)
_nonneg_float = _finite_float(strict=False)


def _default_run_folder(name_or_file) -> str:
    """results/<scenario>: a built-in's name, or a scenario file's stem."""
    name = str(name_or_file)
    stem = name if name in BUILTIN_SCENARIOS else Path(name).stem or "run"
    return f"results/{stem}"


def cmd_run(args) -> int:
    from .studies.experiments import run_experiment
    from .systems.diagrams import fast_noise_note

    scenario = _scenario(args.scenario, args.set, build=True, timeout=args.timeout)
    folder = _output_dir(
        args.out if args.out is not None else _default_run_folder(args.scenario),
        "run",
        args.force,
        protect=_protected(args.scenario, scenario),
    )
    out = folder.path
    limit = args.timeout if args.timeout is not None else math.inf
    note = fast_noise_note(scenario)
    if note:
        print(f"ofnmpc run: {note}", file=sys.stderr)
    meshcat = None
    if args.meshcat and scenario.system not in ("flexible_joint", "two_link"):
        print(
            f"ofnmpc run: --meshcat: system {scenario.system!r} has no geometry "
            "to draw (the built-in flexible joint and two-link arm have one; a "
            "user system's is not supported), so no Meshcat is started",
            file=sys.stderr,
        )
    elif args.meshcat:
        from .studies.experiments import shared_meshcat

        meshcat = shared_meshcat()
        print(
            f"ofnmpc run: Meshcat at {meshcat.web_url()}", file=sys.stderr, flush=True
        )
        if not any(o.startswith("simulator.target_realtime_rate=") for o in args.set):
            scenario.simulator.target_realtime_rate = 1.0  # watchable live
    summary = _staged(
        folder,
        lambda stage: run_experiment(
            scenario, stage, limit, animation=not args.no_animation, meshcat=meshcat
        ),
    )
    print(_json(summary))
    print(f"ofnmpc run: wrote {out}", file=sys.stderr)
    if meshcat is not None and sys.stdin.isatty():
        print(
            f"ofnmpc run: serving {meshcat.web_url()} (the recording can be "
            "replayed there); Ctrl-C to exit",
            file=sys.stderr,
            flush=True,
        )
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    if summary.get("status") != "ok":
        print(
            f"ofnmpc run: the run stopped early: {summary.get('status')} "
            f"(results in {out})",
            file=sys.stderr,
        )
        return EXIT_RUN_FAILED
    return 0


def cmd_reproduce(args) -> int:
    from .studies.report import publish, reproduce

    if args.quick and args.full:
        raise UsageError("reproduce: --quick and --full exclude each other")
    _check_scheduler(args.scheduler, args.startup_timeout)
    folder = _output_dir(args.out, "reproduce", args.force)
    out = folder.path
    command = "ofnmpc reproduce" + (" --quick" if args.quick else "")
    command += " --full" if args.full else ""
    command += f" --jobs {args.jobs}" if args.jobs else ""
    if args.publish:
        command += f" --publish {args.publish}"
    verdicts = _staged(
        folder,
        lambda stage: reproduce(
            stage,
            quick=args.quick,
            full=args.full,
            jobs=args.jobs,
            scheduler=args.scheduler,
            progress=lambda msg: print(msg, file=sys.stderr, flush=True),
            command=command,
            case_progress=CaseProgress,
        ),
    )
    if args.publish:
        publish(out, args.publish, full=args.full)
    print(f"report: {out / 'report.md'} ({verdicts['wall_s']:.0f} s)")
    failed, missing = verdicts["failed_cases"]["count"], verdicts["missing_sections"]
    if failed or missing:
        print(
            f"ofnmpc reproduce: {failed} case(s) failed, "
            f"{len(missing)} section(s) not made (the report says which)",
            file=sys.stderr,
        )
        return EXIT_RUN_FAILED
    return 0


def _study_folder(args, command: str, stores, base, systems=()):
    """What every study command does before it runs: the scheduler checked,
    the output folder opened (its case stores kept, the files the scenario
    reads protected); returns (folder, the per-case wall-clock limit)."""
    _check_scheduler(args.scheduler, args.startup_timeout)
    folder = _output_dir(
        args.out,
        command,
        args.force,
        stores=stores,
        protect=_protected(args.scenario, base, systems),
    )
    limit = args.case_timeout if args.case_timeout is not None else math.inf
    return folder, limit


def cmd_sweep(args) -> int:
    from .studies.plots import heatmap
    from .studies.sweep import expand, failed_count, parse_grid, run_sweep

    try:
        grid = parse_grid(args.grid)
        _check_study_size(
            math.prod(len(v) for v in grid.values()), "--grid", args.allow_large
        )
        base = _scenario(args.scenario, args.set, timeout=args.case_timeout)
        cases = expand(args.scenario, args.set, grid)
        cases.check(progress=CaseProgress("sweep: checking"))  # keeps none
    except ValueError as err:
        raise UsageError(str(err)) from None
    folder, limit = _study_folder(args, "sweep", ("cases",), base, cases.systems())
    out = folder.path
    bar = CaseProgress("sweep")

    def work(stage):
        rows = run_sweep(
            args.scenario,
            args.set,
            grid,
            out,
            jobs=args.jobs,
            ball_radius=args.ball,
            progress=bar,
            case_timeout=limit,
            scheduler=args.scheduler,
            cases=cases,
            table_dir=stage,
        )
        keys = list(grid)
        if len(keys) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool)
            for k in keys
            for v in grid[k]
        ):
            for metric in (
                "cost",
                "settling_time_s",
                "ball_entry_time_s",
                "max_state_err_vs_sf",
                "max_abs_u",
            ):
                if any(metric in r for r in rows):
                    heatmap(stage / f"{metric}.png", rows, keys[0], keys[1], metric)
        return rows

    rows = _staged(folder, work)
    failed = failed_count(rows)
    print(
        f"ofnmpc sweep: {len(rows)} cases, {failed} failed, {bar.elapsed():.1f} s",
        file=sys.stderr,
    )
    print(f"table: {out / 'sweep.csv'} ({len(rows)} cases, {failed} failed)")
    return EXIT_RUN_FAILED if failed else 0


def cmd_montecarlo(args) -> int:
    from .studies.montecarlo import make_cases, run_montecarlo

    kw = dict(
        n=args.n,
        seed=args.seed,
        noise_std=args.noise_std,
        disturbance=args.disturbance,
        mismatch=args.mismatch,
        x0_spread=args.x0_spread,
    )
    try:
        _check_study_size(args.n, "--n", args.allow_large)
        base = _scenario(args.scenario, args.set, timeout=args.case_timeout)
        cases = make_cases(args.scenario, args.set, **kw)
        cases.check(progress=CaseProgress("montecarlo: checking"))  # keeps none
    except ValueError as err:
        raise UsageError(str(err)) from None
    # its cases draw noise, parameters and X(0): they load the scenario's systems
    folder, limit = _study_folder(args, "montecarlo", ("cases",), base)
    out = folder.path
    bar = CaseProgress("montecarlo")
    summary = _staged(
        folder,
        lambda stage: run_montecarlo(
            args.scenario,
            args.set,
            out,
            jobs=args.jobs,
            scheduler=args.scheduler,
            progress=bar,
            case_timeout=limit,
            stage=stage,
            cases=cases,
            **kw,
        ),
    )
    print(_json(summary))
    print(f"ofnmpc montecarlo: wrote {out}", file=sys.stderr)
    c = summary["counts"]
    print(
        f"ofnmpc montecarlo: {c['cases']} cases, {c['errors']} failed, "
        f"{bar.elapsed():.1f} s",
        file=sys.stderr,
    )
    return EXIT_RUN_FAILED if c["errors"] else 0


def cmd_roa(args) -> int:
    from .studies.roa import roa_cases, run_roa, sentence
    from .studies.sweep import failed_count

    axes = None
    if args.axes:
        axes = [a.strip() for a in args.axes.split(",")]
    lo = hi = None
    if args.range:
        try:
            lo, hi = (float(v) for v in args.range.split(":"))
        except ValueError:
            raise UsageError(
                f"--range = {args.range!r}: must be LO:HI, e.g. -1.5:1.5"
            ) from None
    loops = ("state", "output") if args.loop == "both" else (args.loop,)
    fixed = list(args.set)
    if args.duration is not None:
        fixed.append(f"duration={args.duration!r}")
    try:
        if isinstance(args.n, int):
            _check_study_size(args.n**2 * len(loops), "--n", args.allow_large)
        base = _scenario(args.scenario, fixed, timeout=args.case_timeout)
        planned = {  # every case validated before anything runs
            loop: roa_cases(
                args.scenario, fixed, axes, args.n, lo, hi, loop, args.initial_estimate
            )
            for loop in loops
        }
    except ValueError as err:
        raise UsageError(str(err)) from None
    # its cases set X(0) and the initial estimate: the scenario's systems
    folder, limit = _study_folder(args, "roa", ("runs",), base)
    out = folder.path

    def progress(loop):
        return CaseProgress(f"roa, {loop} feedback")

    result = _staged(
        folder,
        lambda stage: run_roa(
            args.scenario,
            fixed,
            out,
            axes,
            args.n,
            lo,
            hi,
            loops,
            args.initial_estimate,
            jobs=args.jobs,
            scheduler=args.scheduler,
            ball_radius=args.ball,
            case_timeout=limit,
            progress=progress,
            stage=stage,
            planned=planned,
        ),
    )
    failed = 0
    for loop, r in result.items():
        f = failed_count(r["rows"])
        failed += f
        print(
            f"ofnmpc roa: {loop} feedback, {len(r['rows'])} cases, {f} failed, "
            f"{r['wall_s']:.1f} s",
            file=sys.stderr,
        )
        print(sentence(r["verdict"], r["axes"], loop))
    print(f"maps: {out}/<loop>/*.png, tables: {out}/<loop>/roa.csv")
    return EXIT_RUN_FAILED if failed else 0


def _scheduler_option(p) -> None:
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        type=_scheduler_address,
        default=None,
        help="run the cases on the Dask cluster of this scheduler "
        "(e.g. tcp://10.0.0.5:8786, as `dask scheduler` prints it); "
        "without it: --jobs local processes",
    )
    p.add_argument(
        "--startup-timeout",
        type=_positive_float,
        default=60.0,
        help="with --scheduler: seconds to wait for a first worker (default 60)",
    )


def _scheduler_address(text: str) -> str:
    import re

    t = text.strip()
    if not re.fullmatch(r"(tcp://[\w.\-\[\]:]+:\d+|inproc://\S+)", t) and not (
        re.fullmatch(r"[\w.\-]+:\d+", t)
    ):
        raise argparse.ArgumentTypeError(
            f"--scheduler = {text!r}: must be a Dask scheduler's TCP address such "
            "as tcp://host:8786 or host:8786 (other schemes are not supported, "
            "but inproc:// within one process)"
        )
    return t if "://" in t else f"tcp://{t}"


HANDSHAKE_TIMEOUT = 10.0
"""Seconds for a scheduler to accept the connection and greet (a Dask
scheduler sends its handshake at once)."""


def _probe_dask(address: str) -> None:
    """UsageError unless something at `address` answers like a Dask
    scheduler: connects and waits for its handshake, which names its
    `compression` settings (anything else would make the client wait
    forever)."""
    import socket

    host, port = address.removeprefix("tcp://").rsplit(":", 1)
    host = host.strip("[]")
    try:
        with socket.create_connection(
            (host, int(port)), timeout=HANDSHAKE_TIMEOUT
        ) as sock:
            sock.settimeout(HANDSHAKE_TIMEOUT)
            greeting = b""
            try:
                while len(greeting) < 4096 and b"compression" not in greeting:
                    chunk = sock.recv(4096)
                    if not chunk:
                        break
                    greeting += chunk
            except TimeoutError:
                if not greeting:
                    raise
    except TimeoutError:
        raise UsageError(
            f"--scheduler = {address!r}: no Dask handshake within "
            f"{HANDSHAKE_TIMEOUT:g} s (is it a Dask scheduler?)"
        ) from None
    except OSError as err:
        raise UsageError(
            f"--scheduler = {address!r}: cannot reach the Dask scheduler "
            f"({err.strerror or err})"
        ) from None
    if b"compression" not in greeting:
        raise UsageError(
            f"--scheduler = {address!r}: answers, but not as a Dask scheduler"
        )


def _check_scheduler(address, startup_timeout: float = 60.0) -> None:
    """Connects once before anything is written: an unreachable scheduler,
    something that is not one, or one that has no worker within
    `startup_timeout` is a usage error (exit 2), not a study of failed
    cases."""
    if address is None:
        return
    if address.startswith("tcp://"):
        _probe_dask(address)
    from distributed import Client

    try:
        client = Client(address, timeout=HANDSHAKE_TIMEOUT, set_as_default=False)
    except Exception as err:
        msg = str(err).splitlines()[0][:160] if str(err) else type(err).__name__
        raise UsageError(
            f"--scheduler = {address!r}: cannot reach the Dask scheduler ({msg})"
        ) from None
    try:
        if not client.scheduler_info().get("workers"):
            print(
                f"ofnmpc: waiting up to {startup_timeout:g} s for a worker to join "
                f"{address} (`dask worker {address}`)",
                file=sys.stderr,
            )
            try:
                client.wait_for_workers(1, timeout=startup_timeout)
            except Exception:  # distributed's TimeoutError
                raise UsageError(
                    f"--scheduler = {address!r}: no worker joined within "
                    f"{startup_timeout:g} s (--startup-timeout)"
                ) from None
    finally:
        client.close()


def _study_options(p) -> None:
    """--jobs, --scheduler and --case-timeout, shared by the study commands."""
    p.add_argument(
        "--jobs", type=_nonneg_int, default=0, help="processes (0: all cores)"
    )
    _scheduler_option(p)
    p.add_argument(
        "--case-timeout",
        type=_positive_float,
        default=None,
        help="wall-clock limit [s] of each simulation of a case (then failed), "
        "and of loading a user system",
    )
    p.add_argument(
        "--allow-large",
        action="store_true",
        help=f"run a study of more than {MAX_CASES} cases",
    )


def _scenario_option(p, names: str, extra: str = "") -> None:
    p.add_argument(
        "--scenario",
        default="output_feedback",
        help=f"built-in name ({names}) or a YAML file{extra}",
    )


def _set_option(p, help: str) -> None:
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=help,
    )


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Help with each option's default, where it has one worth showing."""

    def _get_help_string(self, action):
        if action.default in (None, False, [], argparse.SUPPRESS):
            return action.help
        return super()._get_help_string(action)


def _versions() -> str:
    from importlib.metadata import PackageNotFoundError, version

    from . import __version__

    try:
        drake = version("drake")
    except PackageNotFoundError:  # pragma: no cover - a source build of Drake
        drake = "unknown"
    return f"{__version__} (drake {drake})"


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="ofnmpc",
        description="Output-feedback NMPC with high-gain observers on Drake.",
    )
    p.add_argument(
        "--version",
        action="version",
        version=f"ofnmpc {_versions()}",
        help="print the versions of ofnmpc and Drake and exit",
    )
    sub = p.add_subparsers(
        dest="command",
        required=True,
        parser_class=lambda **kw: _Parser(formatter_class=_Help, **kw),
    )
    names = ", ".join(BUILTIN_SCENARIOS)
    r = sub.add_parser(
        "run",
        help="one closed loop: figures, CSV, NPZ, summary",
        description="Simulate one scenario and write its files.",
    )
    _scenario_option(r, names)
    _set_option(r, "override, e.g. observer.e=0.005 (repeatable)")
    r.add_argument(
        "--out",
        default=None,
        help="output folder (default: results/<scenario>, the scenario's name "
        "or its file's stem)",
    )
    r.add_argument(
        "--meshcat",
        action="store_true",
        help="draw the run live in Meshcat (prints the URL; real time)",
    )
    r.add_argument(
        "--no-animation",
        action="store_true",
        help="do not write animation.html",
    )
    r.add_argument(
        "--timeout",
        type=_positive_float,
        default=None,
        help="wall-clock limit [s] of each simulation (exit 3 past it)",
    )
    r.set_defaults(func=cmd_run)
    q = sub.add_parser(
        "reproduce",
        help="the thesis's figures, tables and verdicts",
        description="Both thesis scenarios, sweeps and report.md.",
    )
    q.add_argument("--out", default="results/reproduce", help="output folder")
    q.add_argument(
        "--quick",
        action="store_true",
        help="tiny grids and 0.05 s horizons (a smoke test, not a result)",
    )
    q.add_argument(
        "--full",
        action="store_true",
        help="the complete noise-rate grid (e = 0.005 and σ = 1e-4 too; "
        "longer than the default's 8 minutes)",
    )
    q.add_argument(
        "--jobs", type=_nonneg_int, default=0, help="processes (0: all cores)"
    )
    _scheduler_option(q)
    q.add_argument(
        "--publish",
        metavar="DOCS",
        default=None,
        help="also copy report.md and the README's figures into DOCS (e.g. docs); "
        "with --full, only its wall time (DOCS/reproduce_full_time.md)",
    )
    q.set_defaults(func=cmd_reproduce)
    s = sub.add_parser(
        "sweep",
        help="a grid of overrides, in parallel, resumable",
        description="Run a grid of cases; finished cases are reused.",
    )
    _scenario_option(s, names)
    s.add_argument(
        "--grid",
        action="append",
        default=[],
        required=True,
        metavar="KEY=V1,V2,...",
        help="a swept key (repeatable)",
    )
    _set_option(s, "fixed override (repeatable)")
    s.add_argument("--out", default="results/sweep", help="output folder")
    _study_options(s)
    s.add_argument(
        "--ball",
        type=_positive_float,
        default=0.05,
        help="radius of the ball for the entry time (Theorem 4.2)",
    )
    s.set_defaults(func=cmd_sweep)
    ro = sub.add_parser(
        "roa",
        help="region-of-attraction maps over a 2-D slice of the state",
        description="Closed loops from a grid of initial states (two states "
        "over their bounds, the others zero), state and output feedback: "
        "convergence, ball entry time, cost and hard feasibility at t = 0 as "
        "heat maps and CSV.",
    )
    _scenario_option(ro, names, extra=" (with an observer for --loop output)")
    ro.add_argument(
        "--axes",
        default=None,
        metavar="A,B",
        help="the two states of the slice (default: z1,x1 for the manipulator)",
    )
    ro.add_argument("--n", type=int, default=21, help="points per axis (default 21)")
    ro.add_argument(
        "--range",
        default=None,
        metavar="LO:HI",
        help="range of both axes, e.g. --range=-1:1 (default: each state's "
        "bound ±x_max)",
    )
    ro.add_argument("--loop", choices=("state", "output", "both"), default="both")
    ro.add_argument(
        "--initial-estimate",
        choices=("offset", "measured"),
        default="offset",
        help="output feedback: X̂(0) = X(0) + the scenario's own initial "
        "estimation error (offset), or x̂1(0) = y(0) and the rest 0 (measured)",
    )
    ro.add_argument(
        "--duration", type=_positive_float, default=None, help="simulated time [s]"
    )
    _set_option(ro, "fixed override (repeatable)")
    ro.add_argument("--out", default="results/roa", help="output folder")
    _study_options(ro)
    ro.add_argument(
        "--ball",
        type=_positive_float,
        default=0.05,
        help="convergence: ‖X(T)‖ below this radius",
    )
    ro.set_defaults(func=cmd_roa)
    mc = sub.add_parser(
        "montecarlo",
        help="seeded random cases: noise, disturbance, model mismatch, initial states",
        description="N seeded cases in parallel; distributions of "
        "settling time, cost, max |u|, constraint violation, failures.",
    )
    _scenario_option(mc, names)
    mc.add_argument("--n", type=int, default=20, help="number of cases")
    mc.add_argument("--seed", type=_nonneg_int, default=0, help="seed of the study")
    mc.add_argument(
        "--noise-std",
        type=_nonneg_float,
        default=0.0,
        help="measurement noise std [rad]",
    )
    mc.add_argument(
        "--disturbance",
        type=_nonneg_float,
        default=0.0,
        help="constant torque disturbance, uniform in ±D [N·m]",
    )
    mc.add_argument(
        "--mismatch",
        type=_nonneg_float,
        default=0.0,
        help="relative model error, each of J_l, J_r, Mgl, k in ±f",
    )
    mc.add_argument(
        "--x0-spread",
        type=_nonneg_float,
        default=0.0,
        help="z1(0), x1(0) shifted uniformly in ±r [rad]",
    )
    _set_option(mc, "fixed override (repeatable)")
    mc.add_argument("--out", default="results/montecarlo", help="output folder")
    _study_options(mc)
    mc.set_defaults(func=cmd_montecarlo)
    for cmd in (r, q, s, ro, mc):
        cmd.add_argument(
            "--force",
            action="store_true",
            help="write into a non-empty --out folder that is not a result of "
            "this command (removes only what ofnmpc wrote there)",
        )
    return p


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, handled as Ctrl-C is (the stage is removed)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _raise_terminated(signum, frame):
    raise Terminated(signum)


@contextlib.contextmanager
def _terminate_like_ctrl_c():
    """SIGTERM and SIGHUP raise `Terminated` in the main thread while the
    command runs (a no-op off the main thread)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        saved[sig] = signal.signal(sig, _raise_terminated)
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _os_error_line(err: OSError) -> str:
    where = f": {err.filename}" if getattr(err, "filename", None) else ""
    return f"{err.strerror or err}{where}"


def main(argv=None) -> int:
    """The command line; returns the exit code (see the module docstring)."""
    import signal

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse: --help (0) or a bad option (2)
        return int(exit_.code or 0)
    try:
        _apply_delta_rule(args)
        with _terminate_like_ctrl_c():
            return args.func(args)
    except UsageError as err:
        print(f"ofnmpc {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except OutputError as err:
        print(f"ofnmpc {args.command}: error: {err}", file=sys.stderr)
        return EXIT_RUN_FAILED if err.ran else EXIT_USAGE
    except Terminated as sig:
        name = signal.Signals(sig.signum).name
        print(
            f"ofnmpc {args.command}: terminated ({name}); partial output removed",
            file=sys.stderr,
        )
        return 128 + sig.signum
    except KeyboardInterrupt:
        print(
            f"ofnmpc {args.command}: interrupted; partial output removed",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except SchedulerLost as err:
        print(f"ofnmpc {args.command}: error: {err}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except OSError as err:  # disk full, name too long, no permission, ...
        print(f"ofnmpc {args.command}: error: {_os_error_line(err)}", file=sys.stderr)
        return EXIT_RUN_FAILED
    finally:
        while _OPEN_FOLDERS:  # the locks of this command's --out folders
            _OPEN_FOLDERS.pop().close()


FASTEST_AGREEING_MODE = "rti"
"""Measured (benchmarks/nmpc.py, tests/test_modes.py): on both thesis
scenarios rti stays within max |Δx1| ≤ 1e-3 and max |Δu| ≤ 0.2 of the
converged mode and is the fastest mode."""


def example_main(
    scenario_name: str, description: str, default_duration: float, argv=None
) -> int:
    """The examples' command line: --out, --duration, --mode, --set."""
    from .studies.experiments import run_experiment

    p = argparse.ArgumentParser(description=description)
    p.add_argument("--out", default=f"results/{scenario_name}", help="output folder")
    p.add_argument(
        "--duration", type=float, default=default_duration, help="simulated time [s]"
    )
    p.add_argument(
        "--mode",
        default=FASTEST_AGREEING_MODE,
        choices=list(MODES),
        help=f"NMPC solve mode (default {FASTEST_AGREEING_MODE}: the fastest that "
        "meets the agreement target with converged, tests/test_modes.py)",
    )
    _set_option(p, "scenario override, e.g. controller.N=10 (repeatable)")
    args = p.parse_args(argv)
    try:
        scenario = _scenario(
            scenario_name,
            [f"controller.mode={args.mode}", f"duration={args.duration}", *args.set],
            build=True,
        )
        out = _output_dir(args.out, "run", True)
    except UsageError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    summary = _staged(out, lambda stage: run_experiment(scenario, stage))
    print(_json(summary))
    return 0 if summary.get("status") == "ok" else EXIT_RUN_FAILED


if __name__ == "__main__":
    sys.exit(main())
