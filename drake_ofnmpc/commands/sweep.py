"""`ofnmpc sweep`: a grid of overrides, in parallel, resumable."""

import math
import sys

from ..progress import CaseProgress
from .base import EXIT_RUN_FAILED, UsageError, positive_float
from .common import (
    check_study_size,
    checked_scenario,
    force_option,
    scenario_option,
    set_option,
    staged,
    study_folder,
    study_options,
)


def add_parser(sub, names: str) -> None:
    """The `sweep` command's options."""
    s = sub.add_parser(
        "sweep",
        help="a grid of overrides, in parallel, resumable",
        description="Run a grid of cases; finished cases are reused.",
    )
    scenario_option(s, names)
    s.add_argument(
        "--grid",
        action="append",
        default=[],
        required=True,
        metavar="KEY=V1,V2,...",
        help="a swept key (repeatable)",
    )
    set_option(s, "fixed override (repeatable)")
    s.add_argument("--out", default="results/sweep", help="output folder")
    study_options(s)
    s.add_argument(
        "--ball",
        type=positive_float,
        default=0.05,
        help="radius of the ball for the entry time (Theorem 4.2)",
    )
    force_option(s)
    s.set_defaults(func=main)


def main(args) -> int:
    """Runs the command; returns its exit code."""
    from ..studies.cases import failed_count
    from ..studies.sweep import expand, parse_grid, run_sweep

    try:
        grid = parse_grid(args.grid)
        check_study_size(
            math.prod(len(v) for v in grid.values()), "--grid", args.allow_large
        )
        base = checked_scenario(args.scenario, args.set, timeout=args.case_timeout)
        cases = expand(args.scenario, args.set, grid)
        cases.check(progress=CaseProgress("sweep: checking"))  # keeps none
    except ValueError as err:
        raise UsageError(str(err)) from None
    folder, engine = study_folder(args, "sweep", ("cases",), base, cases.systems())
    out = folder.path
    bar = CaseProgress("sweep")

    def work(stage):
        return run_sweep(
            args.scenario,
            args.set,
            grid,
            out,
            engine=engine,
            ball_radius=args.ball,
            progress=bar,
            cases=cases,
            table_dir=stage,
            maps=True,
        )

    rows = staged(folder, work)
    failed = failed_count(rows)
    print(
        f"ofnmpc sweep: {len(rows)} cases, {failed} failed, {bar.elapsed():.1f} s",
        file=sys.stderr,
    )
    print(f"table: {out / 'sweep.csv'} ({len(rows)} cases, {failed} failed)")
    return EXIT_RUN_FAILED if failed else 0
