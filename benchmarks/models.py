"""The model interface's fast path: a user model (the cart-pole of
examples/custom_system.py) against the manipulator (itself defined through
the interface, `flexible_joint_model`), in the rti and converged modes
(controller samples on the nominal loop, after warm-up), and the one-off
derivation time.

    python benchmarks/models.py [--samples 200] [--out docs/benchmarks]
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
from custom_system import CART_POLE_CONTROLLER, cart_pole  # noqa: E402

from drake_ofnmpc import (  # noqa: E402
    ControllerConfig,
    ManipulatorParams,
    NmpcController,
    SystemModel,
    manipulator_dynamics,
)
from drake_ofnmpc.provenance import header  # noqa: E402

P = ManipulatorParams()


def models():
    t0 = time.perf_counter()
    cp = SystemModel(cart_pole, 4, 1, name="cart_pole")
    t_cp = time.perf_counter() - t0
    t0 = time.perf_counter()
    mi = SystemModel(
        lambda X, u: manipulator_dynamics(X, u[0], P), 4, 1, name="flexible_joint"
    )
    t_mi = time.perf_counter() - t0
    cp_cfg = CART_POLE_CONTROLLER
    mi_cfg = dict()  # Table 3.2
    return [
        (
            "cart_pole",
            cp.prediction_model(),
            cp_cfg,
            [0.5, 0.3, 0.0, 0.0],
            t_cp,
        ),
        (
            "manipulator",
            mi.prediction_model(),
            mi_cfg,
            [0.9, 0.0, 0.9, 0.0],
            t_mi,
        ),
    ]


def samples(model, cfg, x0, mode, n, warmup=5):
    c = NmpcController(ControllerConfig(mode=mode, **cfg), model)
    plan, meta = c.plan_and_meta(c.CreateDefaultContext())
    x = np.array(x0, float)
    walls = []
    for _ in range(n):
        _, plan, meta, _, wall, _ = c.compute(x, plan, meta)
        X, _ = c.ocp.split(plan)
        x = X[c.config.shift]  # the nominal loop: the model's own prediction
        walls.append(wall * 1e3)
    return np.array(walls[warmup:])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument(
        "--out", default="docs/benchmarks", help="folder of the .md/.json tables"
    )
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, model, cfg, x0, t_derive in models():
        for mode in ("rti", "converged"):
            w = samples(model, cfg, x0, mode, args.samples)
            rows.append(
                dict(
                    model=name,
                    mode=mode,
                    median_ms=float(np.median(w)),
                    p95_ms=float(np.percentile(w, 95)),
                    max_ms=float(w.max()),
                    derive_s=t_derive,
                )
            )
            print(rows[-1], flush=True)
    (out / "models.json").write_text(json.dumps(rows, indent=2))
    lines = [
        f"Controller samples on the nominal loop ({args.samples} samples, 5 warm-up), "
        "single thread. The cart-pole: N = 25, δ = 0.04 s, QIH ellipsoid; the "
        "manipulator: Table 3.2.",
        "",
        "| model | mode | median [ms] | p95 [ms] | max [ms] | derivation [s] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        d = "—" if r["derive_s"] is None else f"{r['derive_s']:.3f}"
        lines.append(
            f"| {r['model']} | {r['mode']} | {r['median_ms']:.2f} | "
            f"{r['p95_ms']:.2f} | {r['max_ms']:.2f} | {d} |"
        )
    (out / "models.md").write_text(header() + "\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
