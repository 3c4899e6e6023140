"""The closed loops the restructuring of the diagram assembly must not
change: for each case, the scenario and its overrides. `python
tests/loops_reference.py` writes tests/data/loops_reference.npz (the
sampled states, inputs and estimates of each), which
tests/test_assembly.py compares with to 1e-12. Regenerate it only for a
change that is meant to change a closed loop, and say so in its commit."""

import sys
from pathlib import Path

import numpy as np

CASES = {
    "state_feedback": ("state_feedback", ["duration=0.5"]),
    "output_feedback": ("output_feedback", ["duration=0.5"]),
    "output_feedback_rti": (
        "output_feedback",
        ["duration=0.5", "controller.mode=rti", "controller.time_budget=1.0"],
    ),
    "encoder_noise": ("encoder_noise", ["duration=0.2"]),
    "noise_direct": (
        "output_feedback",
        ["duration=0.3", "uncertainty.noise_std=1e-4", "uncertainty.noise_period=0.01"],
    ),
    "faults": (
        "output_feedback",
        [
            "duration=0.4",
            "faults.measurement_nan_start=0.1",
            "faults.measurement_nan_end=0.15",
            "faults.dropout_start=0.2",
            "faults.dropout_end=0.25",
            "faults.solver_failure_start=0.3",
            "faults.solver_failure_end=0.32",
        ],
    ),
    "disturbance": (
        "state_feedback",
        ["duration=0.3", "uncertainty.disturbance_offset=1"],
    ),
    "two_link": ("two_link", ["duration=0.2"]),
    "two_link_output_feedback": ("two_link_output_feedback", ["duration=0.2"]),
}

PATH = Path(__file__).resolve().parent / "data" / "loops_reference.npz"


def run(name: str) -> dict:
    from drake_ofnmpc import load_scenario, simulate

    scenario, overrides = CASES[name]
    r = simulate(load_scenario(scenario, overrides))
    out = {"X": r.X, "u": r.u_samples, "x_read": r.x_samples}
    if r.Xhat is not None:
        out["Xhat"] = r.Xhat
    return out


def main() -> int:
    data = {}
    for name in CASES:
        for k, v in run(name).items():
            data[f"{name}/{k}"] = v
    PATH.parent.mkdir(exist_ok=True)
    np.savez_compressed(PATH, **data)
    print(f"wrote {PATH} ({PATH.stat().st_size // 1024} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
