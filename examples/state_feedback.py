"""Chapter 3.6: state-feedback QIH-NMPC of the flexible-joint manipulator.

    python examples/state_feedback.py [--out DIR] [--duration S] [--mode M]
                                      [--set KEY=VALUE ...]

Writes rotor_angle.png (cf. fig 3.3), torque.png (cf. fig 3.4),
link_angle.png, feasibility.png, trajectory.csv, summary.json and the
scenario used (scenario.yaml) to DIR (default results/state_feedback).
"""

import sys

from drake_ofnmpc.cli import example_main

if __name__ == "__main__":
    sys.exit(example_main("state_feedback", __doc__.splitlines()[0], 10.0))
