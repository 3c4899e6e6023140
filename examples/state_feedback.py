"""Chapter 3.6: state-feedback QIH-NMPC of the flexible-joint manipulator.

    python examples/state_feedback.py [--out DIR] [--duration S] [--mode M]

Writes rotor_angle.png (cf. fig 3.3), torque.png (cf. fig 3.4),
link_angle.png, feasibility.png, trajectory.csv, summary.json and the
scenario used (scenario.yaml) to DIR (default results/state_feedback).
"""

import argparse
import json
import sys
from pathlib import Path

from drake_ofnmpc import load_scenario, save_scenario, simulate
from drake_ofnmpc.analysis import summary, write_json, write_trajectory_csv
from drake_ofnmpc.plots import state_feedback_figures


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="results/state_feedback", help="output folder")
    p.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    p.add_argument("--mode", default="converged", choices=["converged", "rti", "sqp"])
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
            "state_feedback", [f"controller.mode={args.mode}", *args.set]
        )
        scenario.duration = args.duration
        scenario.validate()
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    result = simulate(scenario, log_substeps=10)
    s = summary(result)
    state_feedback_figures(result, out)
    write_trajectory_csv(out / "trajectory.csv", result)
    save_scenario(scenario, out / "scenario.yaml")
    write_json(out / "summary.json", s)
    print(json.dumps(s, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
