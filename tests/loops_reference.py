"""The closed loops a restructuring must not change: for each case, the
scenario and its overrides (the converged mode has no time budget unless
one is set; the rti case's is the largest allowed, 100·δ, so that no
sample depends on the machine's speed). `python
tests/loops_reference.py` writes tests/data/loops_reference/<fingerprint>.npz
(the sampled states, inputs and estimates of each), which
tests/test_assembly.py compares with to 1e-12 on a machine of that
fingerprint. Write one from the code before a change, for a machine whose
numerics have none yet; regenerate one only for a change that is meant to
change a closed loop, and say so in its commit.

The fingerprint names what changes the last bits of a run across x86-64
machines: numpy's widest SIMD target (its AVX-512 sin/cos round
differently from the AVX2 ones) and the OpenBLAS kernel set. Across
fingerprints the loops differ by their own amplification of round-off:
1e-13 for state feedback, up to 3e-2 for the noisy output feedback
(measured between an Intel AVX-512 and an AMD AVX2 machine)."""

import platform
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

FOLDER = Path(__file__).resolve().parent / "data" / "loops_reference"


def fingerprint() -> str:
    """The machine's numerics: architecture, numpy's widest SIMD target,
    the OpenBLAS kernel set."""
    import threadpoolctl
    from numpy._core._multiarray_umath import __cpu_features__ as cpu

    simd = next(
        (t for t in ("AVX512_SKX", "AVX512F", "AVX2", "SSE42") if cpu.get(t)), "base"
    )
    blas = [
        i.get("architecture", "?")
        for i in threadpoolctl.threadpool_info()
        if i.get("internal_api") == "openblas"
    ]
    return f"{platform.machine()}-{simd}-{blas[0] if blas else 'none'}"


def path(fp: str | None = None) -> Path:
    return FOLDER / f"{fp or fingerprint()}.npz"


def run(name: str, shift: float = 0.0) -> dict:
    """The case's sampled arrays; `shift` is added to every entry of X(0)."""
    import dataclasses

    from drake_ofnmpc import load_scenario, simulate

    scenario, overrides = CASES[name]
    sc = load_scenario(scenario, overrides)
    if shift:
        sc = dataclasses.replace(sc, X0=[x + shift for x in sc.X0])
    r = simulate(sc)
    out = {"X": r.X, "u": r.u_samples, "x_read": r.x_samples}
    if r.Xhat is not None:
        out["Xhat"] = r.Xhat
    return out


def main() -> int:
    data = {}
    for name in CASES:
        for k, v in run(name).items():
            data[f"{name}/{k}"] = v
    out = path()
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **data)
    print(f"wrote {out} ({out.stat().st_size // 1024} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
