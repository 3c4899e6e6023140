"""Wall time of the output-feedback loop over the region-of-attraction grid,
with and without the per-sample integrator restart.

    python benchmarks/roa_walltime.py [--accuracy 1e-5] [--out docs/benchmarks]

A 4 × 4 grid of initial states (z1, x1 ∈ {0.3, 0.6, 0.9, 1.2}, zero
velocities; 6 s as in the report's maps, the output-feedback scenario in
its converged mode),
run serially in one process, once with `restart_integrator` true (the
default) and once false. Writes roa_walltime.json and roa_walltime.md:
per-case simulation wall time, total, min / median / max. Without the
restart single cases have taken over 100 s.
"""

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.provenance import header
from drake_ofnmpc.studies.report import FULL

GRID = (0.3, 0.6, 0.9, 1.2)
"""z1(0) and x1(0) of the 16 cases (the others zero)."""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--accuracy",
        type=float,
        default=None,
        help="integrator accuracy (default: the scenario's)",
    )
    p.add_argument(
        "--out", default="docs/benchmarks", help="folder of the .md/.json tables"
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    grid = [(z, x) for z in GRID for x in GRID]
    extra = [f"duration={FULL['roa_duration']}"]
    if args.accuracy is not None:
        extra.append(f"simulator.accuracy={args.accuracy}")
    rows = []
    for restart in (True, False):
        walls = []
        for z, x in grid:
            s = load_scenario(
                "output_feedback",
                [
                    *extra,
                    f"X0=[{z}, 0.0, {x}, 0.0]",
                    f"restart_integrator={str(restart).lower()}",
                ],
            )
            walls.append(simulate(s).sim_wall_s)
            print(
                f"restart={restart} X0=({z}, 0, {x}, 0): {walls[-1]:.2f} s", flush=True
            )
        w = np.array(walls)
        rows.append(
            dict(
                restart=restart,
                accuracy=s.simulator.accuracy,
                total_s=float(w.sum()),
                min_s=float(w.min()),
                median_s=float(np.median(w)),
                max_s=float(w.max()),
                cases=[dict(z1=z, x1=x, wall_s=float(v)) for (z, x), v in zip(grid, w)],
            )
        )
    meta = dict(
        machine=platform.processor() or platform.machine(),
        python=platform.python_version(),
        date=time.strftime("%Y-%m-%d"),
        duration_s=FULL["roa_duration"],
    )
    (out / "roa_walltime.json").write_text(
        json.dumps(dict(meta=meta, rows=rows), indent=2)
    )
    lines = [
        f"Region-of-attraction grid ({len(grid)} cases, {meta['duration_s']:g} s "
        f"each, output feedback, converged), {meta['date']}, {meta['machine']}.",
        "",
        "| restart | accuracy | total [s] | min [s] | median [s] | max [s] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {'yes' if r['restart'] else 'no'} | {r['accuracy']:g} | "
            f"{r['total_s']:.1f} | {r['min_s']:.2f} | {r['median_s']:.2f} | "
            f"{r['max_s']:.2f} |"
        )
    (out / "roa_walltime.md").write_text(header() + "\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
