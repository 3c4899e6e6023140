"""What the commands do before they run: the output folder opened and locked,
user code loaded in a child process first, the scenario validated, and the
options the commands share."""

import math
import sys
from pathlib import Path

from ..outdir import OutputFolder
from ..systems.plants import sets_plant
from ..systems.scenario import BUILTIN_SCENARIOS, delta_rule, load_scenario, sets_key
from .base import EXIT_USAGE, UsageError, nonneg_int, positive_float
from .scheduler import check_scheduler, scheduler_option


def output_dir(path, command: str, force: bool, stores=(), protect=()):
    """The output folder, checked and locked before anything runs (see
    `outdir.OutputFolder`); unlocked when the command returns."""
    folder = OutputFolder(path, command, force, stores=stores, protect=protect)
    OPEN_FOLDERS.append(folder)
    return folder


OPEN_FOLDERS: list = []


def staged(out, work):
    """Runs work(stage_dir) and swaps its files into `out` when complete."""
    return out.staged(work)


MAX_CASES = 100_000
"""Cases a study may have unless --allow-large (docs/limits.md)."""


def check_study_size(n: int, option: str, allow_large: bool) -> None:
    if n > MAX_CASES and not allow_large:
        raise UsageError(
            f"{option}: {n} cases, more than {MAX_CASES}; pass --allow-large to "
            "run a study this large"
        )


def protected(name_or_file, scenario, systems=()) -> list:
    """The files a study reads, which --force must never remove: the
    scenario file and the source of every user module its systems load
    (the scenario's, and `systems`: those its cases set)."""
    from ..sources import system_sources

    files = []
    if name_or_file not in BUILTIN_SCENARIOS and Path(str(name_or_file)).is_file():
        files.append(Path(str(name_or_file)))
    systems = set(scenario.user_systems()) | set(systems)
    for spec in sorted(systems):
        files += system_sources(spec)
    return files


def runs_user_code(name_or_file, overrides) -> bool:
    """Whether loading the scenario imports a module that is not the
    package's: a scenario file, or an override of `plant` or `model`."""
    if str(name_or_file) not in BUILTIN_SCENARIOS:
        return True
    return any(sets_plant(o) for o in overrides)


_CHECK_IN_CHILD = """
import sys
from drake_ofnmpc.systems.scenario import load_scenario
try:
    load_scenario(sys.argv[1], sys.argv[2:])
except ValueError as err:
    print(str(err), file=sys.stderr)
    sys.exit(2)
"""


def check_user_code(name_or_file, overrides, timeout=None) -> None:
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


def apply_delta_rule(args) -> None:
    """`--set controller.delta=…` without `controller.N`: N = Tp/δ is set
    and said on stderr (`scenario.delta_rule`, the sweep's rule too)."""
    overrides = getattr(args, "set", None)
    if not overrides or not hasattr(args, "scenario"):
        return
    if not sets_key(overrides, "controller.delta"):
        return
    if runs_user_code(args.scenario, overrides):
        # user code is loaded in a child process first, never here before it
        timeout = getattr(args, "timeout", None) or getattr(args, "case_timeout", None)
        check_user_code(args.scenario, overrides, timeout)
    try:
        args.set, note = delta_rule(args.scenario, overrides)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if note:
        print(f"ofnmpc {args.command}: {note}", file=sys.stderr)


def checked_scenario(name_or_file, overrides, timeout=None):
    """The validated scenario. A scenario that runs user code is loaded in a
    child process first (`check_user_code`)."""
    if runs_user_code(name_or_file, overrides):
        check_user_code(name_or_file, overrides, timeout)
    try:
        return load_scenario(name_or_file, overrides)
    except ValueError as err:
        raise UsageError(str(err)) from None


def checked_loop(name_or_file, overrides, timeout=None):
    """(the validated scenario, its closed loop built once: the terminal
    ingredients and the observer), so that nothing fails after staging and
    the run does not build it again."""
    scenario = checked_scenario(name_or_file, overrides, timeout)
    from ..systems.diagrams import check_buildable

    try:
        return scenario, check_buildable(scenario, validate=False)
    except ValueError as err:
        raise UsageError(str(err)) from None


def study_folder(args, command: str, stores, base, systems=()):
    """What every study command does before it runs: the scheduler checked,
    the output folder opened (its case stores kept, the files the scenario
    reads protected); returns (folder, the `Engine` of --jobs, --scheduler and
    --case-timeout)."""
    from ..studies.engine import Engine

    check_scheduler(args.scheduler, args.startup_timeout)
    folder = output_dir(
        args.out,
        command,
        args.force,
        stores=stores,
        protect=protected(args.scenario, base, systems),
    )
    limit = args.case_timeout if args.case_timeout is not None else math.inf
    return folder, Engine(args.jobs, args.scheduler, limit)


def study_options(p) -> None:
    """--jobs, --scheduler and --case-timeout, shared by the study commands."""
    p.add_argument(
        "--jobs", type=nonneg_int, default=0, help="processes (0: all cores)"
    )
    scheduler_option(p)
    p.add_argument(
        "--case-timeout",
        type=positive_float,
        default=None,
        help="wall-clock limit [s] of each simulation of a case (then failed), "
        "and of loading a user system",
    )
    p.add_argument(
        "--allow-large",
        action="store_true",
        help=f"run a study of more than {MAX_CASES} cases",
    )


def scenario_option(p, names: str, extra: str = "") -> None:
    p.add_argument(
        "--scenario",
        default="output_feedback",
        help=f"built-in name ({names}) or a YAML file{extra}",
    )


def set_option(p, help: str) -> None:
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=help,
    )


def force_option(p) -> None:
    """--force, on every command that writes a folder."""
    p.add_argument(
        "--force",
        action="store_true",
        help="write into a non-empty --out folder that is not a result of "
        "this command (removes only what ofnmpc wrote there)",
    )
