"""NMPC speed: every solve mode on the thesis scenarios and the two-link arm's, and the CasADi peer.

    pip install -e ".[bench]" && python benchmarks/nmpc.py [--out docs/benchmarks]

For each scenario (state_feedback 10 s, output_feedback 5 s, and the
two-link arm's two_link and two_link_output_feedback, 5 s each) and mode
(converged, sqp, rti) the closed loop is simulated once; per-sample
controller times (the whole `NmpcController.compute`: warm-start shift,
linearisation, QP, fallbacks, and in rti the preparation of the next
sample) over every sample, the cold start included, with the count of
deadline misses (time > δ) and iteration caps; the latency
columns are the feedback phase alone (from reading X̂ to u: in rti the
condensed solve at the new state, otherwise the whole sample).
Agreement is against the converged mode of the same scenario: max |Δ| of
the link and rotor angles over the trajectory, max |Δu| over the samples,
closed-loop cost difference.
The peer (benchmarks/casadi_peer.py: CasADi + Ipopt, exact Hessian,
warm-started; for the arm built from the model's own symbolic f) solves
the same OCP at the states the converged loop visited,
so its per-sample times are directly comparable. Writes nmpc.json and
nmpc.md.
"""

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from drake_ofnmpc import SAMPLE_STATUS, load_scenario, simulate
from drake_ofnmpc.provenance import header, info
from drake_ofnmpc.studies.analysis import closed_loop_cost, position_columns
from drake_ofnmpc.systems.diagrams import make_controller

sys.path.insert(0, str(Path(__file__).resolve().parent))


SCENARIOS = [
    "state_feedback",
    "output_feedback",
    "two_link",
    "two_link_output_feedback",
]


def stats(ms):
    ms = np.asarray(ms)
    return dict(
        median_ms=float(np.median(ms)),
        p95_ms=float(np.percentile(ms, 95)),
        max_ms=float(ms.max()),
    )


def peer_times(scenario, states, warmup):
    try:
        from casadi_peer import CasadiModelOcp
    except ImportError:
        return None
    c = scenario.controller
    ctrl = make_controller(scenario)
    model = scenario.system_model()
    # the thesis's terminal box, or the QIH ellipsoid
    box = c.terminal_box if c.terminal_set == "box" else None
    ocp = CasadiModelOcp(
        model,
        c.Q,
        c.R,
        c.Tp,
        c.N,
        c.u_max,
        c.x_max,
        ctrl.terminal.P,
        ctrl.terminal.alpha,
        c.rk4_substeps,
        c.slack_weight,
        terminal_box=box,
    )
    out = [ocp.solve(x) for x in states]
    walls = [o[1] * 1e3 for o in out]  # every sample, as ours
    return dict(
        **stats(walls),
        iterations_median=float(np.median([o[2] for o in out])),
        failures=int(sum(not o[3] for o in out)),
        u=[o[0] for o in out],
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--out", default="docs/benchmarks", help="folder of the .md/.json tables"
    )
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument(
        "--duration-scale",
        type=float,
        default=1.0,
        help="fraction of each scenario's duration to simulate",
    )
    p.add_argument(
        "--scenarios",
        nargs="+",
        default=SCENARIOS,
        help="built-in scenarios to measure",
    )
    p.add_argument(
        "--acados-python",
        default=os.environ.get("OFNMPC_ACADOS_PYTHON"),
        help="python of an environment with comma-deps-acados: adds acados' "
        "SQP_RTI as a second peer (benchmarks/acados_peer.py)",
    )
    p.add_argument(
        "--no-caps",
        action="store_true",
        help="skip the table of iteration caps at e = 0.02, 0.01, 0.005",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = dict(
        meta=dict(
            machine=f"{platform.machine()}, {platform.processor()}",
            python=platform.python_version(),
            date=time.strftime("%Y-%m-%d"),
            provenance=info(" ".join(["python", *sys.argv])),
        ),
        rows=[],
    )
    for name in args.scenarios:
        runs = {}
        for mode in ("converged", "sqp", "rti"):
            s = load_scenario(name, [f"controller.mode={mode}"])
            s.duration *= args.duration_scale
            r = simulate(s)
            runs[mode] = r
            ref = runs["converged"]
            n = min(len(r.t), len(ref.t))
            cols = position_columns(s)
            wall_ms = r.solve_wall_s * 1e3
            status = r.diag("status").astype(int)
            row = dict(
                scenario=name,
                mode=mode,
                # over every sample, the cold first one included
                **stats(wall_ms),
                first_ms=float(wall_ms[0]),
                warm_max_ms=float(wall_ms[args.warmup :].max()),
                # a sample whose controller time exceeded δ: its input came
                # late on a real-time loop (the simulation waits for it)
                deadline_misses=int(np.sum(wall_ms > 1e3 * s.controller.delta)),
                iteration_caps=int(
                    np.sum(status == SAMPLE_STATUS.index("iteration_cap"))
                ),
                **{
                    f"latency_{k}": v
                    for k, v in stats(
                        r.diag("feedback_time")[args.warmup :] * 1e3
                    ).items()
                },
                iterations_median=float(np.median(r.diag("iterations"))),
                # samples whose QPs all went the condensed way (no Clarabel)
                condensed_fraction=float(np.mean(r.diag("qp_solver_calls") == 0)),
                sim_wall_s=r.sim_wall_s,
                max_dangle=float(np.abs(r.X[:n, cols] - ref.X[:n, cols]).max()),
                max_du=float(np.abs(r.u_samples - ref.u_samples).max()),
                cost_diff=closed_loop_cost(r) - closed_loop_cost(ref),
                failures=int(np.sum(r.diag("fallback") > 0)),
                not_converged=int(np.sum(r.diag("success") < 0.5)),
            )
            report["rows"].append(row)
            print(row, flush=True)
        ref = runs["converged"]
        s = load_scenario(name)
        s.duration *= args.duration_scale
        peer = peer_times(s, ref.x_samples, args.warmup)
        if peer is not None:
            u = np.array(peer.pop("u"))
            peer_row = dict(
                scenario=name,
                mode="casadi+ipopt (peer)",
                **peer,
                max_du_same_state=float(
                    np.abs(u.reshape(len(u), -1) - ref.u_samples[: len(u)]).max()
                ),
            )
            report["rows"].append(peer_row)
            print(peer_row, flush=True)
        if args.acados_python:
            row = acados_row(name, args, ref)
            if row is not None:
                report["rows"].append(row)
                print(row, flush=True)
    if not args.no_caps:
        report["caps"] = caps_table(args.duration_scale)
    (out / "nmpc.json").write_text(json.dumps(report, indent=2))
    md = _markdown(report)
    (out / "nmpc.md").write_text(header() + "\n" + md)
    print(md)
    return 0


def acados_row(name, args, ref):
    """acados' SQP_RTI on the rti controller's OCP at the states the
    converged loop visited: its C timer `time_tot` and the wall time of a
    call, QP failures (acados status ≠ 0), max |Δu| against the converged
    loop at the same states."""
    from acados_peer import acados_times

    s = load_scenario(name, ["controller.mode=rti"])
    ctrl = make_controller(s)
    out = acados_times(ctrl, ref.x_samples, args.acados_python)
    if out is None:
        return None
    u = np.array([o["u"] for o in out]).reshape(len(out), -1)
    du = np.abs(u - ref.u_samples[: len(u)]).max(axis=1)
    bad = np.array([o["status"] != 0 for o in out])
    first_bad = int(np.argmax(bad)) if bad.any() else None
    return dict(
        scenario=name,
        mode="acados SQP_RTI (peer)",
        **stats([o["time_tot_ms"] for o in out]),
        wall_median_ms=float(np.median([o["wall_ms"] for o in out])),
        failures=int(bad.sum()),
        first_failure=first_bad,
        iterations_median=1.0,
        max_du_same_state=float(du.max()),
        max_du_before_failure=float(du[: first_bad if first_bad else len(du)].max())
        if (first_bad is None or first_bad > 0)
        else float("nan"),
    )


CAPS_E = (0.02, 0.01, 0.005)
OUTPUT_FEEDBACK = ("output_feedback", "two_link_output_feedback")


def caps_table(duration_scale):
    """The converged mode of both output-feedback scenarios at each e of
    CAPS_E, with the merit line search (the default) and with full steps:
    samples per status, deadline misses, the most iterations of a sample."""
    rows = []
    for name in OUTPUT_FEEDBACK:
        for e in CAPS_E:
            for ls in (True, False):
                s = load_scenario(
                    name,
                    [
                        "controller.mode=converged",
                        f"observer.e={e}",
                        f"controller.sqp_line_search={str(ls).lower()}",
                    ],
                )
                s.duration *= duration_scale
                r = simulate(s)
                status = r.diag("status").astype(int)
                wall_ms = r.solve_wall_s * 1e3
                row = dict(
                    scenario=name,
                    e=e,
                    line_search=ls,
                    samples=len(status),
                    iteration_caps=int(
                        np.sum(status == SAMPLE_STATUS.index("iteration_cap"))
                    ),
                    no_descent=int(np.sum(status == SAMPLE_STATUS.index("no_descent"))),
                    failures=int(np.sum(r.diag("fallback") > 0)),
                    max_iterations=int(r.diag("iterations").max()),
                    deadline_misses=int(np.sum(wall_ms > 1e3 * s.controller.delta)),
                    **stats(wall_ms),
                    cost=closed_loop_cost(r),
                )
                rows.append(row)
                print(row, flush=True)
    return rows


def _caps_markdown(rows):
    lines = [
        "",
        "Iteration caps (converged mode, cap 200; the output-feedback "
        "scenarios at three e, 5 s): the SQP with its merit line search "
        "(`controller.sqp_line_search: true`, the default) against full "
        "steps. No time budget in this mode, so deadline misses count "
        "samples over δ that a real-time loop would have late.",
        "",
        "| scenario | e | line search | samples | iteration caps | no descent "
        "| fallbacks | most iterations | deadline misses | median / p95 / max [ms] "
        "| closed-loop cost |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['e']:g} | {'yes' if r['line_search'] else 'no'} "
            f"| {r['samples']} | {r['iteration_caps']} | {r['no_descent']} "
            f"| {r['failures']} | {r['max_iterations']} | {r['deadline_misses']} "
            f"| {r['median_ms']:.2f} / {r['p95_ms']:.2f} / {r['max_ms']:.1f} "
            f"| {r['cost']:.4g} |"
        )
    return "\n".join(lines) + "\n"


def _markdown(report):
    lines = [
        "Per-sample controller time over every sample, the cold first one "
        "included (first: that sample alone; max after warm-up: without the "
        "first `--warmup` samples); deadline misses: samples whose time "
        "exceeded δ; iteration caps: converged-mode samples that stopped at "
        "the SQP's iteration cap. One BLAS thread inside every sample.",
        "",
        "| scenario | mode | median [ms] | p95 [ms] | max [ms] | first [ms] "
        "| max after warm-up [ms] | deadline misses | iteration caps "
        "| latency median / p95 [ms] | iterations "
        "| condensed only | sim wall [s] | max Δangle | max Δu | Δcost | failures "
        "| peer median / ours |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    peers = {r["scenario"]: r for r in report["rows"] if "casadi" in r["mode"]}
    for r in report["rows"]:
        peer = peers.get(r["scenario"])
        ratio = (
            f"{peer['median_ms'] / r['median_ms']:.2f}"
            if peer and "peer" not in r["mode"]
            else ""
        )
        if "acados" in r["mode"]:
            ours = next(
                (
                    x
                    for x in report["rows"]
                    if x["scenario"] == r["scenario"] and x["mode"] == "rti"
                ),
                None,
            )
            lines.append(
                f"| {r['scenario']} | {r['mode']}: C timer `time_tot` "
                f"(wall of a call {r['wall_median_ms']:.2f}) | {r['median_ms']:.2f} | "
                f"{r['p95_ms']:.2f} | {r['max_ms']:.2f} | | | | | | 1 "
                f"| | | | {r['max_du_same_state']:.1e} (same states) | | "
                f"{r['failures']} QP failures | "
                + (
                    f"{r['median_ms'] / ours['median_ms']:.2f} (time_tot / our rti)"
                    if ours
                    else ""
                )
                + " |"
            )
        elif "peer" in r["mode"]:
            lines.append(
                f"| {r['scenario']} | {r['mode']} | {r['median_ms']:.2f} | "
                f"{r['p95_ms']:.2f} | {r['max_ms']:.2f} | | | | "
                f"| {r['iterations_median']:.0f} "
                f"| | | | {r['max_du_same_state']:.1e} (same states) | | "
                f"{r['failures']} | |"
            )
        else:
            lines.append(
                f"| {r['scenario']} | {r['mode']} | {r['median_ms']:.2f} | "
                f"{r['p95_ms']:.2f} | {r['max_ms']:.2f} | {r['first_ms']:.1f} | "
                f"{r['warm_max_ms']:.2f} | {r['deadline_misses']} | "
                f"{r['iteration_caps']} | "
                f"{r['latency_median_ms']:.2f} / {r['latency_p95_ms']:.2f} | "
                f"{r['iterations_median']:.0f} "
                f"| {r['condensed_fraction']:.1%} "
                f"| {r['sim_wall_s']:.2f} | {r['max_dangle']:.1e} | {r['max_du']:.1e} | "
                f"{r['cost_diff']:.1e} | {r['failures']} | {ratio} |"
            )
    text = "\n".join(lines) + "\n"
    if report.get("caps"):
        text += _caps_markdown(report["caps"])
    return text


if __name__ == "__main__":
    sys.exit(main())
