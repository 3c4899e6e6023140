"""Wall time and accuracy of noisy output-feedback runs at sensor rates.

    python benchmarks/noise.py [--out docs/benchmarks] [--check-duration S] [--quick]

The output-feedback scenario with held white noise σ = 1e-5 every
h = 1e-4 s, at e = 0.01 (Table 4.1) and e = 0.02, with the observer's
noise response split off in closed form (docs/theory.md §6) or resolved by
the integrator (direct), under radau3 at 1e-5 (the scenario's), RK3 at
1e-4 and 1e-3 and Bogacki–Shampine 3 at 1e-3. Wall time of 5 s runs
(0.5 s for the configurations that need minutes, marked ×10), steps per
noise sample, and the agreement over --check-duration seconds (default
0.5; 5 takes ~45 min per e) with scipy's Radau at rtol 1e-7 of the test's
own plant and the observer reading the same noise (tests/reference.py).
Writes noise.json and noise.md.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from reference import reference_closed_loop  # noqa: E402

from drake_ofnmpc import load_scenario, simulate  # noqa: E402
from drake_ofnmpc.provenance import header  # noqa: E402

CONFIGS = [
    # (e, split, scheme, accuracy, duration of the timed run)
    (0.01, False, "radau3", 1e-5, 0.5),
    (0.01, True, "radau3", 1e-5, 0.5),
    (0.01, False, "runge_kutta3", 1e-4, 5.0),
    (0.01, True, "runge_kutta3", 1e-4, 5.0),
    (0.01, False, "runge_kutta3", 1e-3, 5.0),
    (0.01, True, "runge_kutta3", 1e-3, 5.0),
    (0.01, False, "bogacki_shampine3", 1e-3, 5.0),
    (0.01, True, "bogacki_shampine3", 1e-3, 5.0),
    (0.02, False, "radau3", 1e-5, 5.0),
    (0.02, True, "radau3", 1e-5, 5.0),
]


def scenario(e, split, scheme, acc, T):
    return load_scenario(
        "output_feedback",
        [
            f"duration={T}",
            f"observer.e={e}",
            "uncertainty.noise_std=1e-5",
            "uncertainty.noise_period=1e-4",
            f"uncertainty.split_noise_response={str(split).lower()}",
            f"simulator.integration_scheme={scheme}",
            f"simulator.accuracy={acc}",
        ],
    )


def cost(X, u, dt=0.01):
    """∫ X'QX + u'Ru on the sample instants (Q = 8 I, R = 0.35: Table 4.1),
    trapezoid in X, the held u exact: the same formula for every run."""
    X, u = np.asarray(X), np.asarray(u)
    q = 8.0 * np.sum(X**2, axis=1)
    return float(
        dt * (0.5 * (q[:-1] + q[1:])).sum() + dt * 0.35 * np.sum(u[: len(q) - 1] ** 2)
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/benchmarks")
    p.add_argument("--quick", action="store_true", help="0.05 s runs (a smoke test)")
    p.add_argument(
        "--check-duration",
        type=float,
        default=0.5,
        help="horizon of the comparison with scipy (5: ~45 min per e)",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_check = 0.05 if args.quick else args.check_duration
    # the timed runs first (on an otherwise idle machine), then the
    # references, then the comparisons
    timed = []
    for e, split, scheme, acc, T in CONFIGS:
        T = 0.05 if args.quick else T
        r = simulate(scenario(e, split, scheme, acc, T))
        print(
            f"e = {e}, split {split}, {scheme} {acc:g}: {r.sim_wall_s:.1f} s",
            flush=True,
        )
        timed.append((r, T))
    refs = {}
    for e in sorted({c[0] for c in CONFIGS}):
        t0 = time.perf_counter()
        _, X, _, U = reference_closed_loop(
            scenario(e, True, "radau3", 1e-5, t_check), t_check
        )
        refs[e] = (X, U)
        print(f"reference e = {e}: {time.perf_counter() - t0:.1f} s", flush=True)
    rows = []
    for (e, split, scheme, acc, _), (r, T) in zip(CONFIGS, timed):
        X, U = refs[e]
        c = r if T == t_check else simulate(scenario(e, split, scheme, acc, t_check))
        n, k = len(X), len(U)
        dx = np.abs(c.X[:n] - X).max(axis=1)
        apart = np.flatnonzero(dx > 1e-3)
        row = dict(
            e=e,
            split=split,
            scheme=scheme,
            accuracy=acc,
            timed_duration_s=T,
            sim_wall_s=r.sim_wall_s,
            wall_per_5s=r.sim_wall_s * 5.0 / T,
            steps_per_sample=r.integrator_steps / (T / 1e-4),
            status=r.status,
            max_X_error=float(np.abs(c.X[:n] - X).max()),
            max_u_error=float(np.abs(c.u_samples[:k, 0] - U).max()),
            # where the loops first differ by more than 1e-3 in X: at
            # e = 0.01 the input chatters between its bounds, and a tiny
            # difference in the estimate can flip one sample's input
            agree_until_s=float(apart[0] * 0.01) if apart.size else t_check,
            cost_rel_error=float(cost(c.X[:n], c.u_samples[:k, 0]) / cost(X, U) - 1.0),
        )
        rows.append(row)
        print(row, flush=True)
    (out / "noise.json").write_text(
        json.dumps(dict(check_duration_s=t_check, rows=rows), indent=2)
    )
    lines = [
        "Output feedback, held white noise σ = 1e-5 every 1e-4 s. Wall time of "
        "the simulation (5 s, or 0.5 s ×10 where marked); steps per noise "
        f"sample; over {t_check:g} s against scipy's Radau (rtol 1e-7) with the "
        "same noise: max |error|, how long |ΔX| stays ≤ 1e-3, and the error of "
        "the closed-loop cost ∫X'QX + u'Ru.",
        "",
        "| e | observer noise response | integration | wall for 5 s [s] | "
        "steps per sample | max \\|ΔX\\| | max \\|Δu\\| | \\|ΔX\\| ≤ 1e-3 until [s] | "
        "cost error |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        mark = "" if r["timed_duration_s"] == 5.0 else " (×10)"
        lines.append(
            f"| {r['e']:g} | {'split' if r['split'] else 'direct'} | "
            f"{r['scheme']} {r['accuracy']:g} | {r['wall_per_5s']:.1f}{mark} | "
            f"{r['steps_per_sample']:.1f} | {r['max_X_error']:.1e} | "
            f"{r['max_u_error']:.1e} | {r['agree_until_s']:g} | "
            f"{100 * r['cost_rel_error']:+.2f} % |"
        )
    (out / "noise.md").write_text(header() + "\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
