"""Command-line layer: run one closed loop, write its files, print a summary.

`run_experiment` is what both examples (and later the `ofnmpc` command) call:
the closed loop of the scenario — for output feedback also the
state-feedback comparison with the same Q, R and true X(0) — then figures,
`trajectory.csv`, `summary.json` and the `scenario.yaml` actually used.
"""

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from .analysis import error_vs_reference, summary, write_json, write_trajectory_csv
from .diagrams import simulate
from .plots import output_feedback_figures, state_feedback_figures
from .scenarios import MODES, Scenario, load_scenario, save_scenario


def run_experiment(scenario: Scenario, out: Path, log_substeps: int = 10) -> dict:
    """Simulates `scenario`, writes its files to `out`, returns the summary."""
    out = Path(out)
    result = simulate(scenario, log_substeps=log_substeps)
    s = summary(result)
    if scenario.observer is None:
        state_feedback_figures(result, out)
        write_trajectory_csv(out / "trajectory.csv", result)
    else:
        sf = dataclasses.replace(
            scenario, name="state_feedback_reference", observer=None
        )
        ref = simulate(sf, log_substeps=log_substeps)
        s.update(error_vs_reference(result, ref))
        output_feedback_figures(result, ref, out)
        write_trajectory_csv(out / "trajectory.csv", result, ref)
    save_scenario(scenario, out / "scenario.yaml")
    write_json(out / "summary.json", s)
    return s


def example_main(
    scenario_name: str, description: str, default_duration: float, argv=None
) -> int:
    """The examples' command line: --out, --duration, --mode, --set."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--out", default=f"results/{scenario_name}", help="output folder")
    p.add_argument(
        "--duration", type=float, default=default_duration, help="simulated time [s]"
    )
    p.add_argument("--mode", default="converged", choices=list(MODES))
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override, e.g. controller.N=10 (repeatable)",
    )
    args = p.parse_args(argv)
    try:
        scenario = load_scenario(
            scenario_name, [f"controller.mode={args.mode}", *args.set]
        )
        scenario.duration = args.duration
        scenario.validate()
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(run_experiment(scenario, out), indent=2))
    return 0
