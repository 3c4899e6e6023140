"""Chapter 4.5: output-feedback NMPC with the extended high-gain observer.

    python examples/output_feedback.py [--out DIR] [--duration S] [--mode M]

Runs the output-feedback loop of Table 4.1 and the state-feedback loop with
the same Q, R and true X(0), and writes rotor_angle.png (cf. fig 4.1),
torque.png (fig 4.2), error_link_angle.png (fig 4.3), error_rotor_angle.png
(fig 4.4), estimation_error.png, feasibility.png, trajectory.csv,
summary.json and scenario.yaml to DIR (default results/output_feedback).
"""

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from drake_ofnmpc import load_scenario, save_scenario, simulate
from drake_ofnmpc.analysis import (
    error_vs_reference,
    summary,
    write_json,
    write_trajectory_csv,
)
from drake_ofnmpc.plots import output_feedback_figures


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="results/output_feedback", help="output folder")
    p.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    p.add_argument("--mode", default="converged", choices=["converged", "rti", "sqp"])
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override, e.g. observer.e=0.005 (repeatable)",
    )
    args = p.parse_args(argv)
    try:
        scenario = load_scenario(
            "output_feedback", [f"controller.mode={args.mode}", *args.set]
        )
        scenario.duration = args.duration
        scenario.validate()
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    result = simulate(scenario, log_substeps=10)
    # The state-feedback comparison: same Q, R, true X(0), no observer.
    sf = dataclasses.replace(scenario, name="state_feedback_reference", observer=None)
    ref = simulate(sf, log_substeps=10)
    s = summary(result)
    s.update(error_vs_reference(result, ref))
    output_feedback_figures(result, ref, out)
    write_trajectory_csv(out / "trajectory.csv", result, ref)
    save_scenario(scenario, out / "scenario.yaml")
    write_json(out / "summary.json", s)
    print(json.dumps(s, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
