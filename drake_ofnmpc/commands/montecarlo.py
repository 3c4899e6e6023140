"""`ofnmpc montecarlo`: seeded random cases (noise, disturbance, mismatch, initial states)."""

import sys

from ..progress import CaseProgress
from .base import EXIT_RUN_FAILED, UsageError, nonneg_float, nonneg_int, to_json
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
    """The `montecarlo` command's options."""
    mc = sub.add_parser(
        "montecarlo",
        help="seeded random cases: noise, disturbance, model mismatch, initial states",
        description="N seeded cases in parallel; distributions of "
        "settling time, cost, max |u|, constraint violation, failures.",
    )
    scenario_option(mc, names)
    mc.add_argument("--n", type=int, default=20, help="number of cases")
    mc.add_argument("--seed", type=nonneg_int, default=0, help="seed of the study")
    mc.add_argument(
        "--noise-std",
        type=nonneg_float,
        default=0.0,
        help="measurement noise std [rad]",
    )
    mc.add_argument(
        "--disturbance",
        type=nonneg_float,
        default=0.0,
        help="constant torque disturbance, uniform in ±D [N·m]",
    )
    mc.add_argument(
        "--mismatch",
        type=nonneg_float,
        default=0.0,
        help="relative model error, each of J_l, J_r, Mgl, k in ±f",
    )
    mc.add_argument(
        "--x0-spread",
        type=nonneg_float,
        default=0.0,
        help="z1(0), x1(0) shifted uniformly in ±r [rad]",
    )
    set_option(mc, "fixed override (repeatable)")
    mc.add_argument("--out", default="results/montecarlo", help="output folder")
    study_options(mc)
    force_option(mc)
    mc.set_defaults(func=main)


def main(args) -> int:
    """Runs the command; returns its exit code."""
    from ..studies.montecarlo import make_cases, run_montecarlo

    kw = dict(
        n=args.n,
        seed=args.seed,
        noise_std=args.noise_std,
        disturbance=args.disturbance,
        mismatch=args.mismatch,
        x0_spread=args.x0_spread,
    )
    try:
        check_study_size(args.n, "--n", args.allow_large)
        base = checked_scenario(args.scenario, args.set, timeout=args.case_timeout)
        cases = make_cases(args.scenario, args.set, **kw)
        cases.check(progress=CaseProgress("montecarlo: checking"))  # keeps none
    except ValueError as err:
        raise UsageError(str(err)) from None
    # its cases draw noise, parameters and X(0): they load the scenario's systems
    folder, engine = study_folder(args, "montecarlo", ("cases",), base)
    out = folder.path
    bar = CaseProgress("montecarlo")
    summary = staged(
        folder,
        lambda stage: run_montecarlo(
            args.scenario,
            args.set,
            out,
            engine=engine,
            progress=bar,
            stage=stage,
            cases=cases,
            **kw,
        ),
    )
    print(to_json(summary))
    print(f"ofnmpc montecarlo: wrote {out}", file=sys.stderr)
    c = summary["counts"]
    print(
        f"ofnmpc montecarlo: {c['cases']} cases, {c['errors']} failed, "
        f"{bar.elapsed():.1f} s",
        file=sys.stderr,
    )
    return EXIT_RUN_FAILED if c["errors"] else 0
