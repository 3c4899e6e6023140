"""Integrator study for the stiff output-feedback loop.

    python benchmarks/integrators.py [--duration 5] [--out docs/benchmarks]

For each Drake integration scheme, accuracy, observer coordinates and
integrator restart (Scenario.restart_integrator), simulates the Table 4.1
closed loop (plant + observer + NMPC, converged and rti modes) and compares
X and X̂ at the sample instants with the independent scipy Radau reference
of tests/reference.py for the same mode (needs the `test` extra: scipy). Writes integrators.json
and integrators.md; prints the table.
"""

import argparse
import itertools
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from reference import reference_closed_loop  # noqa: E402

from drake_ofnmpc import load_scenario, simulate  # noqa: E402
from drake_ofnmpc.provenance import header  # noqa: E402

CASES = [
    # (scheme, accuracy, dynamics, restart the integrator at every sample)
    # symbolic: C++ equations, observer peaking states in asinh coordinates
    ("radau3", 1e-5, "symbolic", True),
    ("radau3", 5e-6, "symbolic", True),  # the scenario default
    ("radau3", 1e-6, "symbolic", True),
    ("radau3", 1e-5, "symbolic", False),
    ("radau3", 5e-6, "symbolic", False),
    # symbolic_raw: the same equations in the observer's own coordinates
    ("radau3", 5e-6, "symbolic_raw", True),
    ("radau3", 5e-6, "symbolic_raw", False),
    ("radau3", 5e-6, "python", True),
    ("implicit_euler", 1e-4, "symbolic", True),
    ("runge_kutta3", 1e-4, "symbolic", True),
]
MODES = ("converged", "rti")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument(
        "--out", default="docs/benchmarks", help="folder of the .md/.json tables"
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=120.0,
        help="skip a case whose first 0.1 s takes longer than this",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    refs = {}
    ref_wall = 0.0
    for mode in MODES:
        base = load_scenario("output_feedback", [f"controller.mode={mode}"])
        t0 = time.perf_counter()
        refs[mode] = reference_closed_loop(base, args.duration)
        ref_wall = max(ref_wall, time.perf_counter() - t0)
    rows = []
    for (scheme, acc, dyn, restart), mode in itertools.product(CASES, MODES):
        if mode != "converged" and scheme != "radau3":
            continue
        label = dict(
            scheme=scheme, accuracy=acc, dynamics=dyn, restart=restart, mode=mode
        )
        s = load_scenario(
            "output_feedback",
            [
                f"simulator.integration_scheme={scheme}",
                f"simulator.accuracy={acc}",
                f"dynamics={dyn}",
                f"restart_integrator={str(restart).lower()}",
                f"controller.mode={mode}",
            ],
        )
        probe = simulate(s, duration=0.1)
        if probe.sim_wall_s > args.timeout:
            rows.append(dict(label, note=f"first 0.1 s took {probe.sim_wall_s:.0f} s"))
            continue
        r = simulate(s, duration=args.duration)
        ts, Xr, Wr, Ur = refs[mode]
        idx = [int(np.argmin(np.abs(r.t - t))) for t in ts]
        eX = float(np.abs(r.X[idx] - Xr).max())
        eW = float(np.abs(r.observer_state[idx, :4] - Wr[:, :4]).max())
        eU = float(np.abs(r.u_samples[: len(Ur), 0] - Ur).max())
        rows.append(
            dict(
                label,
                sim_wall_s=r.sim_wall_s,
                solve_s=float(r.solve_wall_s.sum()),
                max_err_X=eX,
                max_err_Xhat=eW,
                max_err_u=eU,
            )
        )
        print(rows[-1], flush=True)
    meta = dict(
        machine=platform.processor() or platform.machine(),
        python=platform.python_version(),
        duration_s=args.duration,
        reference="scipy Radau rtol 1e-7 atol 1e-9, finite-difference Jacobian",
        reference_wall_s=ref_wall,
        date=time.strftime("%Y-%m-%d"),
    )
    (out / "integrators.json").write_text(
        json.dumps(dict(meta=meta, rows=rows), indent=2)
    )
    lines = [
        f"Output-feedback loop, {args.duration:g} s, against {meta['reference']}"
        f" ({ref_wall:.1f} s wall). {meta['date']}, {meta['machine']}.",
        "",
        "| scheme | accuracy | dynamics | restart | mode | sim wall [s] "
        "| of which NMPC [s] | max err X | max err X̂ | max err u |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        head = (
            f"| {r['scheme']} | {r['accuracy']:g} | {r['dynamics']} | "
            f"{'yes' if r['restart'] else 'no'} | {r['mode']} |"
        )
        if "note" in r:
            lines.append(f"{head} {r['note']} | | | | |")
        else:
            lines.append(
                f"{head} {r['sim_wall_s']:.2f} | {r['solve_s']:.2f} | "
                f"{r['max_err_X']:.1e} | {r['max_err_Xhat']:.1e} | "
                f"{r['max_err_u']:.1e} |"
            )
    (out / "integrators.md").write_text(header() + "\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
