"""`ofnmpc reproduce`: the thesis's figures, tables and verdicts in one report."""

import sys

from ..progress import CaseProgress
from .base import EXIT_RUN_FAILED, UsageError, nonneg_int
from .common import force_option, output_dir, staged
from .scheduler import check_scheduler, scheduler_option


def add_parser(sub, names: str) -> None:
    """The `reproduce` command's options."""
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
        "--jobs", type=nonneg_int, default=0, help="processes (0: all cores)"
    )
    scheduler_option(q)
    q.add_argument(
        "--publish",
        metavar="DOCS",
        default=None,
        help="also copy report.md and the README's figures into DOCS (e.g. docs); "
        "with --full, only its wall time (DOCS/reproduce_full_time.md)",
    )
    force_option(q)
    q.set_defaults(func=main)


def main(args) -> int:
    """Runs the command; returns its exit code."""
    from ..studies.report import publish, reproduce

    if args.quick and args.full:
        raise UsageError("reproduce: --quick and --full exclude each other")
    check_scheduler(args.scheduler, args.startup_timeout)
    folder = output_dir(args.out, "reproduce", args.force)
    out = folder.path
    command = "ofnmpc reproduce" + (" --quick" if args.quick else "")
    command += " --full" if args.full else ""
    command += f" --jobs {args.jobs}" if args.jobs else ""
    if args.publish:
        command += f" --publish {args.publish}"
    verdicts = staged(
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
