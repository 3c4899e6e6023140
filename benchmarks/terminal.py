"""The terminal level of each built-in scenario: certified, falsified,
sampled — and what each costs.

    python benchmarks/terminal.py [--repeats 3] [--out docs/benchmarks]

For the single link with Table 3.2's and Table 4.1's weights and the
two-link arm with its scenario's weights and with Q = I, R = I: α_lin (the
input and state bounds, closed form), α_cert (proved, docs/theory.md §3.1)
and what binds it, α_fals (the falsifier), α_sampled with seeds 0 and 1,
and their ratios to α_fals; the certificate's time over `--repeats`
fresh runs (median, max) and the falsifier's. Writes terminal.json,
terminal.md and docs/figures/terminal_margin.png: the largest
X'Pφ/X'PX found on the boundary of Ω_a against a, with κ, the
certificate's bound B(a) and the four levels.
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from drake_ofnmpc import load_scenario
from drake_ofnmpc.control import certificate as C
from drake_ofnmpc.control.terminal import compute_terminal_ingredients
from drake_ofnmpc.models.interface import PredictionModel
from drake_ofnmpc.provenance import header

CASES = [
    ("single link, Table 3.2 (Q = I, R = 1)", "state_feedback", []),
    ("single link, Table 4.1 (Q = 8I, R = 0.35)", "output_feedback", []),
    ("two-link arm (Q = 8I, R = 0.35I)", "two_link", []),
    (
        "two-link arm (Q = I, R = I)",
        "two_link",
        ["controller.Q=" + str(np.eye(8).tolist()), "controller.R=[[1,0],[0,1]]"],
    ),
]


def _model(s):
    sm = s.system_model()
    if sm is None:
        return PredictionModel.for_manipulator(s.model_params)
    return sm.prediction_model()


def run_case(label, name, overrides, repeats):
    s = load_scenario(name, overrides)
    c = s.controller
    model = _model(s)
    Q, R = np.asarray(c.Q, float), np.asarray(c.R, float)
    bounds = c.input_bounds(model.m)
    args = (model, Q, R, bounds, c.x_max, c.kappa_fraction)
    t0 = time.perf_counter()
    ti = compute_terminal_ingredients(*args, alpha="sampled", falsify=True)
    fals_s = ti.falsification.solve_time_s
    sampled = [ti.alpha_sampled]
    sampled.append(
        compute_terminal_ingredients(*args, alpha="sampled", seed=1).alpha_sampled
    )
    AK = ti.A - ti.B @ ti.K
    u_lo, u_hi = bounds
    rows, bnds, _ = C.linear_rows(ti.K, np.minimum(-np.asarray(u_lo), u_hi), c.x_max)
    a_lin = C.alpha_linear_closed_form(ti.P, rows, bnds)
    times, cert = [], None
    for _ in range(repeats):
        cert = C.certify(model, ti.K, ti.P, AK, ti.kappa, a_lin)
        times.append(cert.solve_time_s)
    check = C.recheck(cert, model.f, ti.K, ti.P, AK, ti.kappa, rows, bnds)
    # the margin curve: falsifier's worst ratio and B(a) on a log grid
    top = max(ti.alpha_falsified, a_lin) * 1.5
    levels = np.geomspace(cert.alpha / 30, top, 14)
    worst = [
        C.worst_on_level(model.f_batch, ti.K, ti.P, AK, a, 12, 0)[0] for a in levels
    ]
    B = C.bound_at_levels(model, ti.K, ti.P, AK, ti.kappa, levels, cert.order)
    print(f"{label}: cert {cert.alpha:.4g} fals {ti.alpha_falsified:.4g}", flush=True)
    return dict(
        label=label,
        scenario=name,
        overrides=overrides,
        n=model.n,
        kappa=float(ti.kappa),
        alpha_linear=float(a_lin),
        alpha_certified=float(cert.alpha),
        binding=cert.binding,
        bound_terms={k: float(v) for k, v in cert.bound.items()},
        alpha_falsified=float(ti.alpha_falsified),
        alpha_sampled=[float(a) for a in sampled],
        cert_over_fals=float(cert.alpha / ti.alpha_falsified),
        sampled_over_fals=[float(a / ti.alpha_falsified) for a in sampled],
        cert_s_median=float(statistics.median(times)),
        cert_s_max=float(max(times)),
        falsify_s=float(fals_s),
        recheck=check,
        wall_s=float(time.perf_counter() - t0),
        curve=dict(
            levels=levels.tolist(), worst_ratio=[float(w) for w in worst], bound=B
        ),
    )


def figure(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rows), figsize=(4.2 * len(rows), 3.6))
    for ax, r in zip(np.atleast_1d(axes), rows):
        cv = r["curve"]
        ax.loglog(
            cv["levels"],
            np.maximum(cv["worst_ratio"], 1e-6),
            "o-",
            label="falsifier: max X'Pφ/X'PX on X'PX = a",
        )
        ax.loglog(cv["levels"], cv["bound"], "s--", label="certificate bound B(a)")
        ax.axhline(r["kappa"], color="k", lw=1, label="κ")
        for key, style, name in (
            ("alpha_certified", "g-", "α_cert"),
            ("alpha_falsified", "r-", "α_fals"),
            ("alpha_linear", "k:", "α_lin (bounds)"),
        ):
            ax.axvline(r[key], color=style[0], ls=style[1:], lw=1.2, label=name)
        ax.axvline(
            r["alpha_sampled"][0],
            color="tab:purple",
            ls="-.",
            lw=1.2,
            label="α_sampled",
        )
        ax.set_ylim(
            max(1e-4, min(cv["worst_ratio"] + [r["kappa"]]) / 10), max(cv["bound"]) * 2
        )
        ax.set_xlabel("level a of Ω_a = {X'PX ≤ a}")
        ax.set_ylabel("X'Pφ / X'PX  (decrease holds below κ)")
        ax.set_title(r["label"], fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--repeats", type=int, default=3, help="fresh certificates timed per case"
    )
    p.add_argument(
        "--out", default="docs/benchmarks", help="folder of the .md/.json tables"
    )
    p.add_argument(
        "--figure", default="docs/figures/terminal_margin.png", help="the margin figure"
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [run_case(label, name, ov, args.repeats) for label, name, ov in CASES]
    Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
    figure(rows, args.figure)
    (out / "terminal.json").write_text(json.dumps(dict(rows=rows), indent=2))
    lines = [
        "Terminal level α of Ω_α = {X'PX ≤ α} (docs/theory.md §3.1). α_cert is "
        "proved; α_fals is where the falsifier first finds the decrease "
        "condition violated (an upper bound of the true level); α_sampled is "
        "the sampled estimate (seeds 0 and 1). Times: the certificate over "
        f"{args.repeats} fresh runs (median / max), the falsifier once.",
        "",
        "| case | n | α_lin | α_cert | binds | α_fals | α_sampled (seed 0, 1) "
        "| α_cert/α_fals | α_sampled/α_fals | re-check | certificate [s] | falsifier [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        s0, s1 = r["alpha_sampled"]
        q0, q1 = r["sampled_over_fals"]
        lines.append(
            f"| {r['label']} | {r['n']} | {r['alpha_linear']:.4g} | "
            f"{r['alpha_certified']:.4g} | {r['binding']} | "
            f"{r['alpha_falsified']:.4g} | {s0:.4g}, {s1:.4g} | "
            f"{r['cert_over_fals']:.3f} | {q0:.3f}, {q1:.3f} | "
            f"{'passes' if r['recheck']['ok'] else 'FAILS'} | "
            f"{r['cert_s_median']:.2f} / {r['cert_s_max']:.2f} | {r['falsify_s']:.2f} |"
        )
    lines += [
        "",
        "A ratio α_sampled/α_fals above 1 means the sampled level lies where "
        "the decrease condition fails. The terms of the certificate's bound "
        "at α_cert (their sum is at most κ):",
        "",
    ]
    for r in rows:
        t = ", ".join(f"{k} {v:.3g}" for k, v in r["bound_terms"].items())
        lines.append(f"- {r['label']}: {t}")
    lines += ["", f"![margin](../figures/{Path(args.figure).name})"]
    (out / "terminal.md").write_text(header() + "\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
