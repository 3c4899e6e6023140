"""The `ofnmpc` command line (also `python -m drake_ofnmpc`).

    ofnmpc run [--scenario NAME|FILE] [--set key=value ...] [--out DIR]
    ofnmpc reproduce [--out DIR] [--quick] [--jobs N]
    ofnmpc sweep [--scenario NAME|FILE] --grid key=v1,v2,... [--grid ...]
                 [--set key=value ...] [--out DIR] [--jobs N]
    ofnmpc montecarlo [--scenario NAME|FILE] [--n N] [--seed S] [--noise-std σ]
                 [--disturbance D] [--mismatch f] [--x0-spread r] [--out DIR]

Bad arguments (unknown scenario, bad --set/--grid keys or values, an
unwritable output folder) print one line and exit with code 2, before
anything is simulated. Results are written into a hidden staging folder and
moved into place only when complete.
"""

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

from .scenarios import BUILTIN_SCENARIOS, MODES, load_scenario


class UsageError(Exception):
    pass


def _writable_dir(path) -> Path:
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".ofnmpc-probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise UsageError(f"output folder {str(out)!r} is not writable ({err.strerror})")
    return out


def _staged(out: Path, work):
    """Runs work(stage_dir) and moves its files into `out` only on success."""
    stage = out / f".partial-{os.getpid()}"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir()
    result = work(stage)
    for item in stage.iterdir():
        target = out / item.name
        if target.is_dir():
            shutil.rmtree(target)
        os.replace(item, target)
    stage.rmdir()
    return result


def _scenario(name_or_file, overrides):
    try:
        return load_scenario(name_or_file, overrides)
    except ValueError as err:
        raise UsageError(str(err)) from None


def cmd_run(args) -> int:
    from .experiments import run_experiment

    scenario = _scenario(args.scenario, args.set)
    out = _writable_dir(args.out)
    summary = _staged(out, lambda stage: run_experiment(scenario, stage))
    print(json.dumps(summary, indent=2))
    return 0


def cmd_reproduce(args) -> int:
    from .report import reproduce

    out = _writable_dir(args.out)
    verdicts = _staged(
        out,
        lambda stage: reproduce(
            stage,
            quick=args.quick,
            jobs=args.jobs,
            progress=lambda msg: print(msg, file=sys.stderr, flush=True),
        ),
    )
    print(f"report: {out / 'report.md'} ({verdicts['wall_s']:.0f} s)")
    return 0


def _bar(done, total, _case):
    w = 30
    k = int(w * done / max(total, 1))
    print(
        f"\r[{'#' * k}{'.' * (w - k)}] {done}/{total}",
        end="" if done < total else "\n",
        file=sys.stderr,
        flush=True,
    )


def cmd_sweep(args) -> int:
    from .plots import heatmap
    from .sweep import expand, parse_grid, run_sweep

    try:
        grid = parse_grid(args.grid)
        _scenario(args.scenario, args.set)
        expand(args.scenario, args.set, grid)
    except ValueError as err:
        raise UsageError(str(err)) from None
    out = _writable_dir(args.out)
    rows = run_sweep(
        args.scenario,
        args.set,
        grid,
        out,
        jobs=args.jobs,
        ball_radius=args.ball,
        progress=_bar,
    )
    keys = list(grid)
    if len(keys) == 2 and all(
        isinstance(v, (int, float)) for k in keys for v in grid[k]
    ):
        for metric in (
            "cost",
            "settling_time_s",
            "ball_entry_time_s",
            "max_state_err_vs_sf",
            "max_abs_u",
        ):
            if any(metric in r for r in rows):
                heatmap(out / f"{metric}.png", rows, keys[0], keys[1], metric)
    print(f"table: {out / 'sweep.csv'} ({len(rows)} cases)")
    return 0


def cmd_montecarlo(args) -> int:
    from .montecarlo import make_cases, run_montecarlo

    kw = dict(
        n=args.n,
        seed=args.seed,
        noise_std=args.noise_std,
        disturbance=args.disturbance,
        mismatch=args.mismatch,
        x0_spread=args.x0_spread,
    )
    try:
        _scenario(args.scenario, args.set)
        make_cases(args.scenario, args.set, **kw)
    except ValueError as err:
        raise UsageError(str(err)) from None
    out = _writable_dir(args.out)
    summary = run_montecarlo(
        args.scenario, args.set, out, jobs=args.jobs, progress=_bar, **kw
    )
    print(json.dumps(summary, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ofnmpc",
        description="Output-feedback NMPC with high-gain observers on Drake.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    names = ", ".join(BUILTIN_SCENARIOS)
    r = sub.add_parser(
        "run",
        help="one closed loop: figures, CSV, NPZ, summary",
        description="Simulate one scenario and write its files.",
    )
    r.add_argument(
        "--scenario",
        default="output_feedback",
        help=f"built-in name ({names}) or a YAML file",
    )
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override, e.g. observer.e=0.005 (repeatable)",
    )
    r.add_argument("--out", default="results/run", help="output folder")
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
    q.add_argument("--jobs", type=int, default=0, help="processes (0: all cores)")
    q.set_defaults(func=cmd_reproduce)
    s = sub.add_parser(
        "sweep",
        help="a grid of overrides, in parallel, resumable",
        description="Run a grid of cases; finished cases are reused.",
    )
    s.add_argument(
        "--scenario",
        default="output_feedback",
        help=f"built-in name ({names}) or a YAML file",
    )
    s.add_argument(
        "--grid",
        action="append",
        default=[],
        required=True,
        metavar="KEY=V1,V2,...",
        help="a swept key (repeatable)",
    )
    s.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="fixed override (repeatable)",
    )
    s.add_argument("--out", default="results/sweep", help="output folder")
    s.add_argument("--jobs", type=int, default=0, help="processes (0: all cores)")
    s.add_argument(
        "--ball",
        type=float,
        default=0.05,
        help="radius of the ball for the entry time (Theorem 4.2)",
    )
    s.set_defaults(func=cmd_sweep)
    mc = sub.add_parser(
        "montecarlo",
        help="seeded random cases: noise, disturbance, model mismatch, initial states",
        description="N seeded cases in parallel; distributions of "
        "settling time, cost, max |u|, constraint violation, failures.",
    )
    mc.add_argument(
        "--scenario",
        default="output_feedback",
        help=f"built-in name ({names}) or a YAML file",
    )
    mc.add_argument("--n", type=int, default=20, help="number of cases")
    mc.add_argument("--seed", type=int, default=0, help="seed of the study")
    mc.add_argument(
        "--noise-std", type=float, default=0.0, help="measurement noise std [rad]"
    )
    mc.add_argument(
        "--disturbance",
        type=float,
        default=0.0,
        help="constant torque disturbance, uniform in ±D [N·m]",
    )
    mc.add_argument(
        "--mismatch",
        type=float,
        default=0.0,
        help="relative model error, each of J_l, J_r, Mgl, k in ±f",
    )
    mc.add_argument(
        "--x0-spread",
        type=float,
        default=0.0,
        help="z1(0), x1(0) shifted uniformly in ±r [rad]",
    )
    mc.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="fixed override (repeatable)",
    )
    mc.add_argument("--out", default="results/montecarlo", help="output folder")
    mc.add_argument("--jobs", type=int, default=0, help="processes (0: all cores)")
    mc.set_defaults(func=cmd_montecarlo)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except UsageError as err:
        print(f"ofnmpc {args.command}: error: {err}", file=sys.stderr)
        return 2


FASTEST_AGREEING_MODE = "rti"
"""Measured (benchmarks/nmpc.py, tests/test_modes.py): on both thesis
scenarios rti stays within max |Δx1| ≤ 1e-3 and max |Δu| ≤ 0.2 of the
converged mode and is the fastest mode."""


def example_main(
    scenario_name: str, description: str, default_duration: float, argv=None
) -> int:
    """The examples' command line: --out, --duration, --mode, --set."""
    from .experiments import run_experiment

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
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override, e.g. controller.N=10 (repeatable)",
    )
    args = p.parse_args(argv)
    try:
        scenario = _scenario(
            scenario_name,
            [f"controller.mode={args.mode}", f"duration={args.duration}", *args.set],
        )
        out = _writable_dir(args.out)
    except UsageError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(run_experiment(scenario, out), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
