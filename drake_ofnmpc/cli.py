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
import sys

from .commands import montecarlo, reproduce, roa, run, sweep
from .commands.base import EXIT_INTERRUPTED, EXIT_RUN_FAILED, EXIT_USAGE, UsageError
from .commands.common import OPEN_FOLDERS, apply_delta_rule
from .commands.run import example_main
from .outdir import OutputError
from .studies.engine import SchedulerLost
from .systems.scenario import BUILTIN_SCENARIOS

__all__ = ["build_parser", "example_main", "main"]

COMMANDS = (run, reproduce, sweep, roa, montecarlo)
"""The commands' modules, in the order `--help` lists them."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block), exit code 2."""

    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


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
    """The `ofnmpc` parser: each command's options from its module.

    Returns
    -------
    argparse.ArgumentParser
        The parser; a parsed command's ``func`` runs it.
    """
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
    for command in COMMANDS:
        command.add_parser(sub, names)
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
        apply_delta_rule(args)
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
        while OPEN_FOLDERS:  # the locks of this command's --out folders
            OPEN_FOLDERS.pop().close()


if __name__ == "__main__":
    sys.exit(main())
