"""`ofnmpc run`: one closed loop and its files; and the examples' command line."""

import argparse
import math
import sys
import time
from pathlib import Path

from ..systems.scenario import BUILTIN_SCENARIOS, MODES
from .base import EXIT_RUN_FAILED, EXIT_USAGE, UsageError, positive_float, to_json
from .common import (
    checked_loop,
    force_option,
    output_dir,
    protected,
    scenario_option,
    set_option,
    staged,
)


def default_run_folder(name_or_file) -> str:
    """results/<scenario>: a built-in's name, or a scenario file's stem."""
    name = str(name_or_file)
    stem = name if name in BUILTIN_SCENARIOS else Path(name).stem or "run"
    return f"results/{stem}"


def add_parser(sub, names: str) -> None:
    """The `run` command's options."""
    r = sub.add_parser(
        "run",
        help="one closed loop: figures, CSV, NPZ, summary",
        description="Simulate one scenario and write its files.",
    )
    scenario_option(r, names)
    set_option(r, "override, e.g. observer.e=0.005 (repeatable)")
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
        type=positive_float,
        default=None,
        help="wall-clock limit [s] of each simulation (exit 3 past it)",
    )
    force_option(r)
    r.set_defaults(func=main)


def main(args) -> int:
    """Runs the command; returns its exit code."""
    from ..studies.experiments import run_experiment
    from ..systems.diagrams import fast_noise_note, has_geometry

    scenario, loop = checked_loop(args.scenario, args.set, timeout=args.timeout)
    folder = output_dir(
        args.out if args.out is not None else default_run_folder(args.scenario),
        "run",
        args.force,
        protect=protected(args.scenario, scenario),
    )
    out = folder.path
    limit = args.timeout if args.timeout is not None else math.inf
    note = fast_noise_note(scenario)
    if note:
        print(f"ofnmpc run: {note}", file=sys.stderr)
    meshcat = None
    if args.meshcat and not has_geometry(scenario):
        print(
            f"ofnmpc run: --meshcat: plant {scenario.plant.label} has no geometry "
            "to draw, so no Meshcat is started (give the scenario a `geometry:` "
            "with an SDF or URDF `model_file` and the `positions` map from X to "
            "its joints; docs/guide/visualisation.md)",
            file=sys.stderr,
        )
    elif args.meshcat:
        from ..studies.experiments import shared_meshcat

        meshcat = shared_meshcat()
        print(
            f"ofnmpc run: Meshcat at {meshcat.web_url()}", file=sys.stderr, flush=True
        )
        if not any(o.startswith("simulator.target_realtime_rate=") for o in args.set):
            scenario.simulator.target_realtime_rate = 1.0  # watchable live
    summary = staged(
        folder,
        lambda stage: run_experiment(
            scenario,
            stage,
            limit,
            animation=not args.no_animation,
            meshcat=meshcat,
            loop=loop if meshcat is None else None,  # (drawn live: built with it)
        ),
    )
    print(to_json(summary))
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


FASTEST_AGREEING_MODE = "rti"
"""Measured (benchmarks/nmpc.py, tests/test_modes.py): on both thesis
scenarios rti stays within max |Δx1| ≤ 1e-3 and max |Δu| ≤ 0.2 of the
converged mode and is the fastest mode."""


def example_main(
    scenario_name: str, description: str, default_duration: float, argv=None
) -> int:
    """The examples' command line: --out, --duration, --mode, --set."""
    from ..studies.experiments import run_experiment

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
    set_option(p, "scenario override, e.g. controller.N=10 (repeatable)")
    args = p.parse_args(argv)
    try:
        scenario, loop = checked_loop(
            scenario_name,
            [f"controller.mode={args.mode}", f"duration={args.duration}", *args.set],
        )
        out = output_dir(args.out, "run", True)
    except UsageError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_USAGE
    summary = staged(out, lambda stage: run_experiment(scenario, stage, loop=loop))
    print(to_json(summary))
    return 0 if summary.get("status") == "ok" else EXIT_RUN_FAILED
