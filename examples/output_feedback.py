"""Chapter 4.5: output-feedback NMPC with the extended high-gain observer.

    python examples/output_feedback.py [--out DIR] [--duration S] [--mode M]
                                       [--set KEY=VALUE ...]

Runs the output-feedback loop of Table 4.1 and the state-feedback loop with
the same Q, R and true X(0), and writes rotor_angle.png (cf. fig 4.1),
torque.png (fig 4.2), error_link_angle.png (fig 4.3), error_rotor_angle.png
(fig 4.4), estimation_error.png, feasibility.png, trajectory.csv,
summary.json and scenario.yaml to DIR (default results/output_feedback).
"""

import sys

from drake_ofnmpc.cli import example_main

if __name__ == "__main__":
    sys.exit(example_main("output_feedback", __doc__.splitlines()[0], 5.0))
