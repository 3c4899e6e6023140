"""The terminal level of the built-in scenarios: certified, falsified,
sampled (docs/theory.md §3.1), as a table and a figure.

`terminal_levels()` computes, for the single link with Table 3.2's and
Table 4.1's weights and the two-link arm with its scenario's weights and
with Q = I, R = I: α_lin (the input and state bounds, closed form), α_cert
and what binds it, α_fals, α_sampled with seeds 0 and 1, their ratios to
α_fals, the independent re-check, and the curve of the largest
X'Pφ/X'PX the falsifier finds on the boundary of Ω_a against a, with the
certificate's bound B(a). `benchmarks/terminal.py` times it; `ofnmpc
reproduce` puts the table and the figure in the report.
"""

import time

import numpy as np

from ..control import certificate as C
from ..control.ocp import symmetric_state_bound
from ..control.terminal import compute_terminal_ingredients
from ..systems.scenario import load_scenario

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
"""(label, built-in scenario, overrides) of the table's rows."""


def _model(s):
    return s.system_model().prediction_model()


def terminal_level_case(label, name, overrides=(), repeats=1, curve_levels=14):
    """One row of the table (a dict); `repeats` fresh certificates are
    timed (median and max), the falsifier once."""
    s = load_scenario(name, list(overrides))
    c = s.controller
    model = _model(s)
    Q, R = c.weights(model.n, model.m)
    bounds = c.input_bounds(model.m)
    x_sym = symmetric_state_bound(*c.state_bounds(model.n))
    args = (model, Q, R, bounds, x_sym, c.kappa_fraction)
    t0 = time.perf_counter()
    ti = compute_terminal_ingredients(*args, alpha="sampled", falsify=True)
    sampled = [
        ti.alpha_sampled,
        compute_terminal_ingredients(*args, alpha="sampled", seed=1).alpha_sampled,
    ]
    AK = ti.A - ti.B @ ti.K
    u_lo, u_hi = bounds
    rows, bnds, _ = C.linear_rows(ti.K, np.minimum(-np.asarray(u_lo), u_hi), x_sym)
    a_lin = C.alpha_linear_closed_form(ti.P, rows, bnds)
    times, cert = [], None
    for _ in range(max(1, int(repeats))):
        cert = C.certify(model, ti.K, ti.P, AK, ti.kappa, a_lin)
        times.append(cert.solve_time_s)
    check = C.recheck(cert, model.f, ti.K, ti.P, AK, ti.kappa, rows, bnds)
    top = max(ti.alpha_falsified, a_lin) * 1.5
    levels = np.geomspace(cert.alpha / 30, top, curve_levels)
    worst = [
        C.worst_on_level(model.f_batch, ti.K, ti.P, AK, a, 12, 0)[0] for a in levels
    ]
    B = C.bound_at_levels(model, ti.K, ti.P, AK, ti.kappa, levels, cert.order)
    return dict(
        label=label,
        scenario=name,
        overrides=list(overrides),
        terminal_set=c.terminal_set,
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
        cert_s=[float(t) for t in times],
        cert_s_median=float(np.median(times)),
        cert_s_max=float(max(times)),
        falsify_s=float(ti.falsification.solve_time_s),
        recheck=check,
        wall_s=float(time.perf_counter() - t0),
        curve=dict(
            levels=levels.tolist(), worst_ratio=[float(w) for w in worst], bound=B
        ),
    )


def terminal_levels(repeats=1, say=None):
    """Every row of `CASES`."""
    out = []
    for label, name, ov in CASES:
        out.append(terminal_level_case(label, name, ov, repeats))
        if say:
            r = out[-1]
            say(
                f"terminal level, {label}: certified {r['alpha_certified']:.4g}, "
                f"falsified {r['alpha_falsified']:.4g}"
            )
    return out


def margin_figure(rows, path):
    """The largest X'Pφ/X'PX found on the boundary of Ω_a against a, with κ,
    the certificate's bound B(a) and the levels, one panel per row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rows), figsize=(4.2 * len(rows), 3.8))
    for ax, r in zip(np.atleast_1d(axes), rows):
        cv = r["curve"]
        worst = np.maximum(cv["worst_ratio"], 1e-6)
        ax.loglog(
            cv["levels"], worst, "o-", label="largest X'Pφ/X'PX found on X'PX = a"
        )
        ax.loglog(cv["levels"], cv["bound"], "s--", label="certificate's bound B(a)")
        ax.axhline(r["kappa"], color="k", lw=1, label="κ (the decrease holds below)")
        ax.axvline(r["alpha_certified"], color="g", lw=1.4, label="α_cert")
        ax.axvline(r["alpha_falsified"], color="r", lw=1.4, label="α_fals")
        ax.axvline(
            r["alpha_sampled"][0],
            color="tab:purple",
            ls="-.",
            lw=1.2,
            label="α_sampled",
        )
        ax.axvline(r["alpha_linear"], color="k", ls=":", lw=1.2, label="α_lin (bounds)")
        lo = max(1e-4, min(list(worst) + [r["kappa"]]) / 10)
        ax.set_ylim(lo, min(max(max(cv["bound"]), r["kappa"]) * 3, r["kappa"] * 1e4))
        ax.set_xlabel("level a of Ω_a = {X : X'PX ≤ a}")
        ax.set_ylabel("X'Pφ / X'PX  [1/s]")
        ax.set_title(r["label"], fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(rows, figure=None, timing=True) -> str:
    """The table, the bound's terms, and the figure's link."""
    head = (
        "| case | n | terminal set | α_lin | α_cert | binds | α_fals | "
        "α_sampled (seed 0, 1) | α_cert/α_fals | α_sampled/α_fals | re-check |"
    )
    sep = "|---|---|---|---|---|---|---|---|---|---|---|"
    if timing:
        head += " certificate [s] | falsifier [s] |"
        sep += "---|---|"
    lines = [head, sep]
    for r in rows:
        s0, s1 = r["alpha_sampled"]
        q0, q1 = r["sampled_over_fals"]
        line = (
            f"| {r['label']} | {r['n']} | {r['terminal_set']} | "
            f"{r['alpha_linear']:.4g} | {r['alpha_certified']:.4g} | {r['binding']} | "
            f"{r['alpha_falsified']:.4g} | {s0:.4g}, {s1:.4g} | "
            f"{r['cert_over_fals']:.3f} | {q0:.3f}, {q1:.3f} | "
            f"{'passes' if r['recheck']['ok'] else 'FAILS'} |"
        )
        if timing:
            line += f" {r['cert_s_median']:.2f} / {r['cert_s_max']:.2f} | {r['falsify_s']:.2f} |"
        lines.append(line)
    lines += [
        "",
        "α_cert is proved (the decrease condition and the bounds hold on Ω_α); "
        "α_fals is the smallest level at which the falsifier finds the "
        "decrease condition violated, an upper bound of the true level; "
        "α_sampled is the sampled estimate. A ratio α_sampled/α_fals above 1 "
        "means the sampled level lies where the condition fails. α_cert/α_fals "
        "below 1 is the certificate's conservatism. The terms of the bound at "
        "α_cert (their total is at most κ):",
        "",
    ]
    for r in rows:
        t = ", ".join(f"{k} {v:.3g}" for k, v in r["bound_terms"].items())
        lines.append(f"- {r['label']}: {t}")
    if figure:
        lines += ["", f"![decrease-condition margin]({figure})"]
    return "\n".join(lines) + "\n"
