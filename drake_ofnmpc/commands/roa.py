"""`ofnmpc roa`: region-of-attraction maps over a 2-D slice of the state."""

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
    """The `roa` command's options."""
    ro = sub.add_parser(
        "roa",
        help="region-of-attraction maps over a 2-D slice of the state",
        description="Closed loops from a grid of initial states (two states "
        "over their bounds, the others zero), state and output feedback: "
        "convergence, ball entry time, cost and hard feasibility at t = 0 as "
        "heat maps and CSV.",
    )
    scenario_option(ro, names, extra=" (with an observer for --loop output)")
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
        "--duration", type=positive_float, default=None, help="simulated time [s]"
    )
    set_option(ro, "fixed override (repeatable)")
    ro.add_argument("--out", default="results/roa", help="output folder")
    study_options(ro)
    ro.add_argument(
        "--ball",
        type=positive_float,
        default=0.05,
        help="convergence: ‖X(T)‖ below this radius",
    )
    force_option(ro)
    ro.set_defaults(func=main)


def main(args) -> int:
    """Runs the command; returns its exit code."""
    from ..studies.cases import failed_count
    from ..studies.roa import roa_cases, run_roa, sentence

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
            check_study_size(args.n**2 * len(loops), "--n", args.allow_large)
        base = checked_scenario(args.scenario, fixed, timeout=args.case_timeout)
        planned = {  # every case validated before anything runs
            loop: roa_cases(
                args.scenario, fixed, axes, args.n, lo, hi, loop, args.initial_estimate
            )
            for loop in loops
        }
    except ValueError as err:
        raise UsageError(str(err)) from None
    # its cases set X(0) and the initial estimate: the scenario's systems
    folder, engine = study_folder(args, "roa", ("runs",), base)
    out = folder.path

    def progress(loop):
        return CaseProgress(f"roa, {loop} feedback")

    result = staged(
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
            engine=engine,
            ball_radius=args.ball,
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
