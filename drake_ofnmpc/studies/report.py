"""`ofnmpc reproduce`: the thesis's scenarios, figures, tables and verdicts.

Writes, under OUT:
  state_feedback/, output_feedback/  the two runs (figures like 3.3, 3.4,
                                     4.1-4.4, CSV, summary.json, scenario.yaml)
  value_function.png                 Lemma 3.1
  sweep_e_delta/                     Theorems 4.2, 4.3 (grid of e and δ)
  roa/state/, roa/output/            region-of-attraction maps (z1, x1), chapter 4
  roa/chapter3/state/                the state-feedback map at chapter 3's settings
  robustness/                        noise × e, model mismatch, delay
  two_link/, two_link_output_feedback/, two_link_sweep_e/
                                     the MIMO arm: runs and the e sweep
  terminal/                          the terminal levels (§3.1): table, figure
  report.md                          tables and verdicts
`report.md` is written last: a folder without it is not a finished report.
"""

import math
import time
from pathlib import Path

import numpy as np

from ..control.config import PENALTIES
from ..provenance import header
from ..systems.diagrams import simulate
from ..systems.scenario import load_scenario
from .analysis import summary, write_json
from .engine import Engine
from .experiments import run_experiment_result
from .plots import heatmap, value_function_figure
from .roa import run_roa
from .roa import sentence as roa_sentence
from .robustness import robustness_study
from .sweep import run_sweep
from .verdicts import (
    LEMMA_ABS_TOL,
    LEMMA_REL_TOL,
    ball_verdict,
    classify_trend,
    fit_order,
    lemma_tolerance,
    recovery_verdict,
    stage_integrals,
    value_decrease,
)

FULL = dict(
    e=[0.04, 0.02, 0.01, 0.005],
    delta=[0.02, 0.01, 0.005],
    sweep_duration=3.0,
    roa_n=11,
    roa_duration=5.0,
    roa3_duration=10.0,
    sf_duration=10.0,
    of_duration=5.0,
    mimo_e=[0.02, 0.01, 0.005],
    mimo_duration=5.0,
)
QUICK = dict(
    e=[0.02, 0.01],
    delta=[0.02, 0.01],
    sweep_duration=0.05,
    roa_n=3,
    roa_duration=0.05,
    roa3_duration=0.05,
    sf_duration=0.05,
    of_duration=0.05,
    mimo_e=[0.02, 0.01],
    mimo_duration=0.05,
)


def _fmt(v, spec=".3g"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return format(v, spec) if isinstance(v, (int, float)) else str(v)


PUBLISHED_FIGURES = {
    "sf_rotor_angle.png": "state_feedback/rotor_angle.png",
    "sf_torque.png": "state_feedback/torque.png",
    "of_rotor_angle.png": "output_feedback/rotor_angle.png",
    "of_torque.png": "output_feedback/torque.png",
    "of_error_link_angle.png": "output_feedback/error_link_angle.png",
    "of_error_rotor_angle.png": "output_feedback/error_rotor_angle.png",
    "value_function.png": "value_function.png",
    "noise_e_cost.png": "robustness/noise_e/cost.png",
    "roa_chapter3_converged.png": "roa/chapter3/state/converged.png",
    "roa_state_converged.png": "roa/state/converged.png",
    "roa_output_converged.png": "roa/output/converged.png",
    "roa_output_entry_time.png": "roa/output/ball_entry_time_s.png",
    "two_link_link_angles.png": "two_link_output_feedback/link_angles.png",
    "two_link_torques.png": "two_link_output_feedback/torques.png",
    "two_link_estimation_error.png": "two_link_output_feedback/estimation_error.png",
    "two_link_feasibility.png": "two_link_output_feedback/feasibility.png",
    "terminal_margin.png": "terminal/margin.png",
}
"""docs/figures/<name> ← <report folder>/<path>, for `publish`."""


def published_links(text: str) -> str:
    """report.md for docs/: its links to files that stay in the report's
    folder (the animations) become the file's name in code, so that the
    published copy links to nothing that is not there."""
    import re

    return re.sub(r"\[([^\]]+)\]\(([^)\s]+\.html)\)", r"\1 (`\2`)", text)


def publish(report_dir, docs_dir, full: bool = False) -> None:
    """Publishes a finished report folder into a documentation folder.

    The default report: report.md and the README's figures are copied into
    docs_dir (docs/report.md, docs/figures/), and docs_dir/reproduce_time.md
    gets the report's provenance line and its wall time, which the README
    quotes. A ``--full`` report: only its provenance and wall time, in
    docs_dir/reproduce_full_time.md (the published report stays the
    default one).

    Parameters
    ----------
    report_dir : str or pathlib.Path
        The folder `reproduce` wrote.
    docs_dir : str or pathlib.Path
        Where to publish (e.g. docs).
    full : bool
        The report was made with ``--full``.
    """
    import json
    import shutil

    report_dir, docs_dir = Path(report_dir), Path(docs_dir)
    head = (report_dir / "report.md").read_text().splitlines()[0]
    wall = json.loads((report_dir / "verdicts.json").read_text())["wall_s"]
    what = "The report with `--full`" if full else "The whole report"
    docs_dir.mkdir(parents=True, exist_ok=True)
    (docs_dir / ("reproduce_full_time.md" if full else "reproduce_time.md")).write_text(
        head
        + "\n\n"
        + f"{what} took {wall:.0f} s ({wall / 60:.1f} min) of wall time.\n"
    )
    if full:
        return
    (docs_dir / "figures").mkdir(parents=True, exist_ok=True)
    text = (report_dir / "report.md").read_text()
    (docs_dir / "report.md").write_text(published_links(text))
    for name, rel in PUBLISHED_FIGURES.items():
        if (report_dir / rel).exists():
            shutil.copyfile(report_dir / rel, docs_dir / "figures" / name)


def _softenings(sf, sf_res, sf_sum, cfg) -> dict:
    """Chapter 3's loop with each softening: {penalty: summary, first_u}."""
    penalties = [sf.controller.penalty] + [
        x for x in PENALTIES if x != sf.controller.penalty
    ]
    softenings = {sf.controller.penalty: sf_sum}
    for pen in penalties[1:]:
        alt = load_scenario(
            "state_feedback",
            [f"duration={cfg['sf_duration']}", f"controller.penalty={pen}"],
        )
        r_alt = simulate(alt)
        softenings[pen] = dict(summary(r_alt), first_u=float(r_alt.u_samples[0, 0]))
    softenings[sf.controller.penalty]["first_u"] = float(sf_res.u_samples[0, 0])
    return softenings


def _lemma_section(out, cfg, sf, sf_res, say) -> dict:
    """Lemma 3.1 on the state-feedback loop (and with the QIH ellipsoid),
    with its figure."""
    c = sf.controller
    Q, R = c.weights(4, 1)  # the single link
    S_int = stage_integrals(
        sf_res.t, sf_res.X, sf_res.t_samples, sf_res.u_samples, Q, R
    )
    V = sf_res.diag("cost")
    feas = sf_res.diag("hard_feasible") > 0.5
    tol = lemma_tolerance(V, feas)
    lemma = value_decrease(V, S_int, feas, tol)
    margin = V[1 : len(S_int) + 1] - V[: len(S_int)] + S_int
    value_function_figure(
        out / "value_function.png",
        sf_res.t_samples,
        V,
        margin,
        feas,
        tol,
        _terminal_text(sf.controller),
    )
    lemma["violations_at_s"] = _violation_times(sf_res.t_samples, margin, feas, tol)
    # The lemma's hypothesis is a QIH terminal region; the thesis's box is
    # not one. The same loop with the QIH ellipsoid Ω_α:
    say("Lemma 3.1 with the QIH terminal ellipsoid")
    sfe = load_scenario(
        "state_feedback",
        [f"duration={cfg['sf_duration']}", "controller.terminal_set=ellipsoid"],
    )

    re_ = simulate(sfe)
    S_e = stage_integrals(re_.t, re_.X, re_.t_samples, re_.u_samples, Q, R)
    V_e, feas_e = re_.diag("cost"), re_.diag("hard_feasible") > 0.5
    tol_e = lemma_tolerance(V_e, feas_e)
    lemma_e = value_decrease(V_e, S_e, feas_e, tol_e)
    n_e = len(S_e)
    lemma_e["violations_at_s"] = _violation_times(
        re_.t_samples, V_e[1 : n_e + 1] - V_e[:n_e] + S_e, feas_e, tol_e
    )
    lemma["with_ellipsoid"] = lemma_e
    return lemma


def _theorem_section(out, cfg, jobs, scheduler, case_progress, say):
    """Theorems 4.2 and 4.3: the sweep over e and δ, its maps and the fitted
    orders: (rows, order in e, order in δ, the middle δ, the middle e)."""
    say("sweep over e and δ (Theorems 4.2, 4.3)")
    grid = {"observer.e": cfg["e"], "controller.delta": cfg["delta"]}
    rows = run_sweep(
        "output_feedback",
        [f"duration={cfg['sweep_duration']}"],
        grid,
        out / "sweep_e_delta",
        engine=Engine(jobs, scheduler),
        progress=case_progress("e/δ sweep") if case_progress else None,
    )
    for metric in (
        "max_state_err_vs_sf",
        "max_state_err_vs_sf_after_0.5s",
        "ball_entry_time_s",
    ):
        heatmap(
            out / "sweep_e_delta" / f"{metric}.png",
            rows,
            "observer.e",
            "controller.delta",
            metric,
            log=metric.startswith("max"),
        )
    d_mid = cfg["delta"][len(cfg["delta"]) // 2]
    e_mid = cfg["e"][len(cfg["e"]) // 2]
    by_e = [r for r in rows if float(r["controller.delta"]) == d_mid]
    by_d = [r for r in rows if float(r["observer.e"]) == e_mid]
    order_e = fit_order(
        [r["observer.e"] for r in by_e],
        [_num(r.get("max_state_err_vs_sf")) for r in by_e],
    )
    order_d = fit_order(
        [r["controller.delta"] for r in by_d],
        [_num(r.get("max_state_err_vs_sf")) for r in by_d],
    )
    return rows, order_e, order_d, d_mid, e_mid


def _roa_section(out, cfg, jobs, scheduler, case_progress, say):
    """The region-of-attraction maps: (chapter 3's, both loops at chapter 4's)."""
    # 4. Region of attraction: a symmetric map over the whole state box on
    # (z1, x1), the velocities zero. At chapter 3's own settings (Table 3.2,
    # the state-feedback scenario, 10 s), and both loops at chapter 4's
    # (Q = 8 I, R = 0.35, the output-feedback scenario's 5 s), so that those
    # two differ only by the observer.
    say(f"region of attraction, {cfg['roa_n']}×{cfg['roa_n']} maps")
    roa3 = run_roa(
        "state_feedback",
        [f"duration={cfg['roa3_duration']}"],
        out / "roa" / "chapter3",
        n=cfg["roa_n"],
        loops=("state",),
        engine=Engine(jobs, scheduler),
        progress=(lambda loop: case_progress("ROA, chapter 3's settings"))
        if case_progress
        else None,
    )
    roa = run_roa(
        "output_feedback",
        [f"duration={cfg['roa_duration']}"],
        out / "roa",
        n=cfg["roa_n"],
        engine=Engine(jobs, scheduler),
        progress=(lambda loop: case_progress(f"ROA, {loop} feedback"))
        if case_progress
        else None,
    )
    return roa3, roa


def _standalone_sections(out, cfg, quick, full, jobs, scheduler, case_progress, say):
    """The robustness, MIMO and terminal-level sections (markdown each), and
    the titles of those that could not be made."""
    # 5-7: sections that stand alone; one that cannot be made says so in
    # the report, and the others are still made.
    missing = []
    # 5. Beyond the thesis: robustness to noise, mismatch, delay.
    robustness_md = _guarded(
        "Robustness (beyond the thesis)",
        lambda: robustness_study(
            out / "robustness", quick, jobs, say, scheduler, complete=full
        ),
        say,
        missing,
    )
    # 6. Beyond the thesis: MIMO, the two-link arm (docs/theory.md §9).
    mimo_md = _guarded(
        "Beyond the thesis: MIMO, the two-link flexible-joint arm",
        lambda: mimo_study(out, cfg, jobs, say, case_progress, scheduler),
        say,
        missing,
    )
    # 7. The terminal level: certified, falsified, sampled (§3.1).
    say("terminal levels: certificate, falsifier, samples")
    terminal_md = _guarded(
        "The terminal region: certified, falsified, sampled",
        lambda: terminal_study(out / "terminal", quick, say),
        say,
        missing,
    )
    return robustness_md, mimo_md, terminal_md, missing


def _thesis_runs(out, cfg, say):
    """The two thesis runs (chapter 3 with each softening; chapter 4 and its
    state-feedback twin): (sf, its result, its summary, {penalty: summary},
    of, its summary, the twin's summary)."""
    say("state-feedback run (chapter 3)")
    sf = load_scenario("state_feedback", [f"duration={cfg['sf_duration']}"])
    sf_res, sf_sum = run_experiment_result(sf, out / "state_feedback")
    say("chapter 3 with the other softening")
    softenings = _softenings(sf, sf_res, sf_sum, cfg)
    say("output-feedback run (chapter 4) and its state-feedback twin")
    of = load_scenario("output_feedback", [f"duration={cfg['of_duration']}"])
    _, of_sum = run_experiment_result(of, out / "output_feedback")
    twin_sum = of_sum.get("state_feedback_twin", {})

    return sf, sf_res, sf_sum, softenings, of, of_sum, twin_sum


def reproduce(
    out,
    quick: bool = False,
    jobs: int = 0,
    progress=None,
    scheduler=None,
    command=None,
    case_progress=None,
    full: bool = False,
) -> dict:
    """The whole reproduction into `out`. full: the complete noise-rate
    grid (`robustness.COMPLETE`). progress(msg): stage messages;
    case_progress(label): a progress(done, total, case) callback per study
    (e.g. progress.CaseProgress: a bar on a terminal, silent otherwise)."""
    cfg = QUICK if quick else FULL
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    say = progress or (lambda msg: None)

    sf, sf_res, sf_sum, softenings, of, of_sum, twin_sum = _thesis_runs(out, cfg, say)

    lemma = _lemma_section(out, cfg, sf, sf_res, say)

    rows, order_e, order_d, d_mid, e_mid = _theorem_section(
        out, cfg, jobs, scheduler, case_progress, say
    )

    roa3, roa = _roa_section(out, cfg, jobs, scheduler, case_progress, say)

    robustness_md, mimo_md, terminal_md, missing = _standalone_sections(
        out, cfg, quick, full, jobs, scheduler, case_progress, say
    )
    failures = failed_cases(out)

    wall = time.perf_counter() - t_start
    verdicts = dict(
        lemma_3_1=lemma,
        order_e=order_e,
        order_delta=order_d,
        roa={loop: r["verdict"] for loop, r in roa.items()},
        roa_chapter3=roa3["state"]["verdict"],
        wall_s=wall,
        quick=quick,
        failed_cases=failures,
        missing_sections=missing,
    )
    write_json(out / "verdicts.json", verdicts)
    text = _report_md(
        sf,
        of,
        (sf_sum, of_sum, twin_sum),
        lemma,
        (rows, order_e, order_d, d_mid, e_mid),
        roa,
        cfg,
        wall,
    )
    text += _roa_chapter3_md(roa3["state"], sf, cfg)
    text = text.replace(_SOFTENING_MARK, _softening_md(sf, softenings))
    _write_report(
        out,
        command,
        quick,
        full,
        _failures_md(failures, missing) + text,
        (robustness_md, mimo_md, terminal_md),
    )
    return verdicts


def _write_report(out, command, quick, full, text, sections) -> None:
    """report.md: the header (command, versions, commit, machine), then
    `text` and the stand-alone sections."""
    cmd = command or (
        "ofnmpc reproduce" + (" --quick" if quick else "") + (" --full" if full else "")
    )
    (out / "report.md").write_text(
        header(cmd) + "\n" + text + "".join("\n" + md for md in sections)
    )


def _guarded(title: str, make, say, missing: list) -> str:
    """The markdown `make()` returns; if it raises, a section `title` that
    says it could not be made and why, and `title` appended to `missing`."""
    try:
        return make()
    except Exception as err:  # noqa: BLE001 - reported in the report
        msg = str(err).splitlines()[0][:300] if str(err) else ""
        say(f"{title}: not made ({type(err).__name__}: {msg})")
        missing.append(title)
        return (
            f"## {title}\n\nThis section could not be made: "
            f"{type(err).__name__}: {msg}\n"
        )


def failed_cases(out) -> dict:
    """The cases of a report folder that did not end 'ok': every case
    record under a case store (``**/cases/*.json``) and every run's
    summary.json.

    Parameters
    ----------
    out : str or pathlib.Path
        The report folder.

    Returns
    -------
    dict
        'count', and 'where': up to 10 of them (path from `out`, status).
    """
    import json

    out = Path(out)
    bad = []
    for path in sorted(out.rglob("*.json")):
        if path.parent.name != "cases" and path.name != "summary.json":
            continue
        try:
            status = json.loads(path.read_text()).get("status", "ok")
        except (OSError, ValueError, AttributeError):
            status = "unreadable"
        if status != "ok":
            bad.append({"file": str(path.relative_to(out)), "status": str(status)})
    return {"count": len(bad), "where": bad[:10]}


def _failures_md(failures: dict, missing: list) -> str:
    """The report's opening warning when something failed ('' when not)."""
    lines = []
    if failures["count"]:
        shown = "; ".join(f"{w['file']}: {w['status']}" for w in failures["where"])
        lines.append(
            f"**{failures['count']} case(s) failed** (their rows and figures show "
            f"no value; the verdicts that need them say so): {shown}."
        )
    if missing:
        lines.append(
            f"**Sections not made:** {', '.join(missing)} (each says why below)."
        )
    return "\n\n".join(lines) + ("\n\n" if lines else "")


def terminal_study(out, quick, say) -> str:
    """The terminal levels of the built-in scenarios (all four rows; the
    single link's two in quick mode) into `out`: terminal.json, margin.png,
    and the report's section."""
    from .terminal_levels import CASES, margin_figure, markdown, terminal_level_case

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases = CASES[:2] if quick else CASES
    rows = [terminal_level_case(label, name, ov) for label, name, ov in cases]
    margin_figure(rows, out / "margin.png")
    write_json(out / "terminal.json", dict(rows=rows))
    by = {}
    for r in rows:  # the scenario's own weights: the row without overrides
        if not r["overrides"]:
            by.setdefault(r["scenario"], r)
    sf = by.get("state_feedback")
    used = [
        "Which level each result uses: the chapter-3 and chapter-4 runs, their "
        "sweeps, the ROA maps and the first Lemma 3.1 verdict (on the thesis's "
        "box) do not use α (the box is the terminal set, P the penalty)."
    ]
    if sf:
        used.append(
            f"Lemma 3.1 with the QIH ellipsoid uses α_cert = {sf['alpha_certified']:.4g} "
            f"(Table 3.2's weights; {sf['binding']} bind)."
        )
    tl = by.get("two_link")
    if tl:
        used.append(
            f"The two-link runs use α_cert = {tl['alpha_certified']:.4g}, "
            f"{tl['cert_over_fals']:.2f} of α_fals = {tl['alpha_falsified']:.4g}; "
            f"the sampled level {tl['alpha_sampled'][0]:.4g} lies "
            + (
                "above α_fals, where the decrease condition fails."
                if tl["alpha_sampled"][0] > tl["alpha_falsified"]
                else "below α_fals."
            )
        )
    return (
        "## The terminal region: certified, falsified, sampled (docs/theory.md §3.1)\n\n"
        + markdown(rows, timing=False)
        + "\n"
        + " ".join(used)
        + " Figure: terminal/margin.png (the largest X'Pφ/X'PX the falsifier "
        "finds on the boundary of Ω_a, the certificate's bound B(a), κ and the "
        "levels).\n"
    )


def _mimo_md(of, sf_sum, of_sum, rows, order) -> list:
    """The two-link section's text: the setting, both runs, the gap over e."""
    c, o = of.controller, of.observer
    L = ["## Beyond the thesis: MIMO, the two-link flexible-joint arm\n"]
    L.append(
        "The class with m = 2 (docs/theory.md §9): a planar two-link arm, each "
        "joint driven through a spring by a rotor, y = (θ1, θ2); one extended "
        "high-gain observer per channel and a high-gain observer on "
        f"z = (q, q̇) ∈ R⁴. δ = {c.delta} s, Tp = {c.Tp} s, N = {c.N}, "
        f"Q = {c.Q[0][0]:g}·I₈, R = {c.R[0][0]:g}·I₂, |u_i| ≤ {c.u_max:g} N·m, "
        f"state box {c.x_max}, terminal set the QIH ellipsoid; X(0) = {of.X0}; "
        f"e = {o.e}, α = {o.alpha}, β = {o.beta}, X̂(0) = {o.initial_estimate}.\n"
    )
    L.append("| | state feedback | output feedback |")
    L.append("|---|---|---|")
    for k, label in (
        ("final_state_norm", "‖X(T)‖"),
        ("settling_time_s", "settling time [s] (2 % band)"),
        ("max_abs_u_plan", "max \\|u_i\\| of the plans [N·m]"),
        ("cost", "cost ∫X'QX + u'Ru"),
        ("hard_feasible_from_s", "hard problem feasible from [s]"),
        ("hard_feasible_fraction", "fraction of samples hard feasible"),
        ("samples_not_converged", "samples not converged"),
        ("solve_ms_median", "solve median [ms]"),
        ("solve_ms_p95", "solve p95 [ms]"),
        ("solve_ms_max", "solve max [ms]"),
    ):
        L.append(f"| {label} | {_fmt(sf_sum.get(k))} | {_fmt(of_sum.get(k))} |")
    for k, after in (("max_err_vs_sf_after_0.5s", 0.5), ("max_err_vs_sf_after_2s", 2)):
        L.append(
            f"| max \\|X − X_twin\\| of the link and rotor angles after {after:g} s "
            f"[rad] | — | {_fmt(of_sum.get(k))} |"
        )
    L.append(
        "\nOF−SF gap over e (max_t ‖X − X_s‖ over the whole state, velocities "
        "and the observer's peaking transient included; and the largest gap in "
        "the link and rotor angles after 2 s):\n"
    )
    L.append(
        "| e | max ‖X − X_s‖ | after 0.5 s | angles after 2 s | ball entry [s] "
        "| status |"
    )
    L.append("|---|---|---|---|---|---|")
    for r in rows:
        L.append(
            f"| {r['observer.e']} | {_fmt(_num(r.get('max_state_err_vs_sf')))} | "
            f"{_fmt(_num(r.get('max_state_err_vs_sf_after_0.5s')))} | "
            f"{_fmt(_num(r.get('max_err_vs_sf_after_2s')))} | "
            f"{_fmt(_num(r.get('ball_entry_time_s')))} | {r['status']} |"
        )
    L.append(
        f"\nObserved order in e: err ≈ C·e^p with p = {_fmt(order['order'])} "
        f"(R² {_fmt(order['r2'])}): the error {_trend(order, 'e')}. "
        f"Hard feasibility: the hard problem is feasible from "
        f"t = {_fmt(of_sum.get('hard_feasible_from_s'))} s on in output feedback "
        f"({_fmt(sf_sum.get('hard_feasible_from_s'))} s in state feedback); "
        "before that the softened terminal ellipsoid binds. Figures: "
        "two_link*/link_angles.png, rotor_angles.png, torques.png, "
        "estimation_error.png (per channel), feasibility.png. Animations "
        "(open in a browser; no server): "
        "[state feedback](two_link/animation.html), "
        "[output feedback](two_link_output_feedback/animation.html).\n"
    )
    return L


def mimo_study(out, cfg, jobs, say, case_progress=None, scheduler=None) -> str:
    """The two-link arm (m = 2): its state- and output-feedback runs, the
    OF−SF gap over e with its observed order, hard feasibility over time
    and solve times; returns the report's section (markdown)."""
    out = Path(out)
    say("two-link arm (MIMO): state feedback")
    sf = load_scenario("two_link", [f"duration={cfg['mimo_duration']}"])
    sf_res, sf_sum = run_experiment_result(sf, out / "two_link")
    say("two-link arm (MIMO): output feedback and its state-feedback twin")
    of = load_scenario("two_link_output_feedback", [f"duration={cfg['mimo_duration']}"])
    of_res, of_sum = run_experiment_result(of, out / "two_link_output_feedback")
    say("two-link arm: sweep over e")
    rows = run_sweep(
        "two_link_output_feedback",
        [f"duration={cfg['mimo_duration']}"],
        {"observer.e": cfg["mimo_e"]},
        out / "two_link_sweep_e",
        engine=Engine(jobs, scheduler),
        progress=case_progress("two-link e sweep") if case_progress else None,
    )
    order = fit_order(
        [r["observer.e"] for r in rows],
        [_num(r.get("max_state_err_vs_sf")) for r in rows],
    )
    L = _mimo_md(of, sf_sum, of_sum, rows, order)
    write_json(out / "two_link_verdicts.json", {"order_e": order})
    return "\n".join(L)


_PENALTY_TEXT = {
    "component": "exact L1 penalty, one slack per constraint component",
    "group": "L1 penalty, one slack per node and one for the terminal set",
}
_SOFTENING_MARK = "<!-- softening -->"


def _softening_md(sf, softenings) -> str:
    """Chapter 3's loop with each softening (docs/theory.md §2): they agree
    wherever the hard problem is feasible and differ where it is not (the
    first samples from Table 3.2's X(0))."""
    keys = [
        ("first_u", "u(0) [N·m]"),
        ("max_abs_u", "max \\|u\\| [N·m]"),
        ("cost", "cost ∫X'QX + u'Ru"),
        ("hard_feasible_from_s", "hard problem feasible from [s]"),
        ("settling_time_s", "settling time [s] (2 % band)"),
        ("final_state_norm", "‖X(T)‖"),
    ]
    names = list(softenings)
    L = [
        "### Chapter 3 with each softening\n",
        f"Table 3.2's loop ({sf.duration:g} s from X(0) = {sf.X0}) with the "
        "softening used above and with the other one. At a state where the "
        "hard problem is feasible both give its solution; from X(0) it is "
        "not, the two penalties trade the violations differently, and the "
        "loops part from the first sample.\n",
        "| | " + " | ".join(f"`{n}`" for n in names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for k, label in keys:
        L.append(
            f"| {label} | "
            + " | ".join(_fmt(softenings[n].get(k)) for n in names)
            + " |"
        )
    return "\n".join(L) + "\n"


def _violation_times(t_samples, margin, feas, tol) -> list:
    n = len(margin)
    both = feas[:n] & feas[1 : n + 1]
    return [float(t) for t in t_samples[:n][both & (margin > tol)]]


def _lemma_sentence(lemma, what) -> str:
    if not lemma["intervals_checked"]:
        return f"{what}: **not checkable** (no interval is hard feasible at both ends)."
    where = lemma.get("violations_at_s") or []
    span = f" (at t = {where[0]:.2f}–{where[-1]:.2f} s)" if where else ""
    verdict = (
        "**holds** wherever its hypothesis (hard feasibility) holds"
        if lemma["holds"]
        else f"**does not hold** on {len(where)} interval(s){span}"
    )
    return (
        f"{what}: ΔV + ∫S ≤ tol = {lemma['tolerance']:.2g} on "
        f"{_fmt(100 * lemma['holds_fraction'])} % of the "
        f"{lemma['intervals_checked']} hard-feasible intervals (max ΔV + ∫S = "
        f"{_fmt(lemma['max_margin'])}): {verdict}."
    )


def _trend(fit, name) -> str:
    return classify_trend(fit, name)[1]


def _num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _terminal_text(c) -> str:
    """The terminal set of a ControllerConfig, in words."""
    if c.terminal_set == "box":
        return f"box |X_j| ≤ {list(c.terminal_box)}"
    if c.terminal_set == "ellipsoid":
        return f"QIH ellipsoid Ω_α ({c.terminal_alpha} α)"
    return "none"


def _ball_radius(rows) -> float:
    """The ball radius the sweep's cases were judged with (one value)."""
    radii = {_num(r.get("ball_radius")) for r in rows}
    radii = {r for r in radii if math.isfinite(r)}
    return radii.pop() if len(radii) == 1 else math.nan


def _vector_text(v) -> str:
    return "(" + ", ".join(_fmt(float(x)) for x in v) + ")"


def _roa_setup(roa, of) -> str:
    """The ROA maps' set-up, in words, from their rows and the base
    scenario `of`: the axes and their ranges, the weights, the initial
    estimation error of the output-feedback map."""
    any_loop = next(iter(roa.values()))
    a, b = any_loop["axes"]
    vals = [[_num(r.get(k)) for r in any_loop["rows"]] for k in (a, b)]
    rng = [f"[{_fmt(min(v))}, {_fmt(max(v))}]" for v in vals]
    c = of.controller
    Q, R = c.weights(4, 1)
    q = (
        f"{_fmt(Q[0, 0])} I"
        if np.allclose(Q, Q[0, 0] * np.eye(len(Q)))
        else f"diag{_vector_text(np.diag(Q))}"
    )
    r = _fmt(R[0, 0]) if R.size == 1 else f"diag{_vector_text(np.diag(R))}"
    text = (
        f"({a}, {b}) ∈ {rng[0]} × {rng[1]}, the other states zero, "
        + ("both loops" if len(roa) > 1 else f"the {next(iter(roa))}-feedback loop")
        + f" with the weights of scenario {of.name!r} (Q = {q}, R = {r})"
    )
    if "output" in roa:
        n = len(of.X0)
        w0 = np.asarray(of.observer.initial_state(2, 1), float)  # the single link
        offset = w0[:n] - np.asarray(of.X0, float)
        text += (
            "; output feedback starts every point with that scenario's initial "
            f"estimation error, X̂(0) − X(0) = {_vector_text(offset)}, σ̂(0) = "
            f"{_vector_text(w0[n:])}"
        )
    return text + "."


def _roa_chapter3_md(r, sf, cfg) -> str:
    """The region-of-attraction section at chapter 3's own settings: the
    state-feedback loop with the weights of scenario `sf` (Table 3.2)."""
    n = cfg["roa_n"]
    return (
        "\n### Region of attraction, at chapter 3's settings\n\n"
        f"Initial states on a {n} × {n} grid over "
        + _roa_setup({"state": r}, sf)
        + f" Simulated {cfg['roa3_duration']:g} s each (the chapter's own run "
        "length). Figures: roa/chapter3/state/*.png; table "
        "roa/chapter3/state/roa.csv.\n\n- "
        + roa_sentence(r["verdict"], r["axes"], "state")
        + "\n"
    )


def _lemma_md(lemma) -> list:
    """The Verdicts heading and Lemma 3.1's verdicts."""
    L = []
    L.append("## Verdicts\n")
    L.append("### Lemma 3.1 (value function decrease)\n")
    L.append(
        f"Along the state-feedback loop, on the sample intervals whose both ends "
        f"are hard feasible ({lemma['intervals_checked']} of "
        f"{lemma['intervals_total']}), with tol = {LEMMA_ABS_TOL:g} + "
        f"{LEMMA_REL_TOL:g}·max V over the hard-feasible samples (where V has no "
        "slack penalty). Where the hard problem is infeasible (soft solution, "
        f"slacks > 0) the max of ΔV + ∫S is "
        f"{_fmt(lemma['max_margin_where_infeasible'])}.\n"
    )
    L.append("- " + _lemma_sentence(lemma, "With the thesis's terminal box"))
    L.append(
        "  Figure: value_function.png (V along the loop, and ΔV + ∫S per sample "
        "against the tolerance, dashed)."
    )
    le = lemma.get("with_ellipsoid")
    if le is not None:
        L.append("- " + _lemma_sentence(le, "With the QIH terminal ellipsoid Ω_α"))
        if le["holds"] and not lemma["holds"]:
            L.append(
                "\nThe lemma's proof needs a terminal region on which the local "
                "LQR law keeps feasibility and the terminal penalty decreases "
                "(docs/theory.md §3); Ω_α is such a region, the thesis's box is "
                "not, and it is with the box that the decrease fails."
            )
    return L


def _theorems_md(rows, oc, order_e, order_d, d_mid, e_mid) -> list:
    """Theorems 4.2 and 4.3: the sweep's table, the fitted orders, the verdicts."""
    L = []
    L.append("\n### Theorems 4.2 and 4.3 (practical stability, trajectory recovery)\n")
    radius = _ball_radius(rows)
    L.append(
        "max_t ‖X − X_s‖ (X_s: state feedback with the same δ, Q, R, X(0)); "
        f"ball entry time for ‖X‖ ≤ {_fmt(radius)}:\n"
    )
    L.append("| e | δ | N | max ‖X − X_s‖ | after 0.5 s | ball entry [s] | status |")
    L.append("|---|---|---|---|---|---|---|")
    for r in rows:
        N = round(oc.Tp / float(r["controller.delta"]))
        L.append(
            f"| {r['observer.e']} | {r['controller.delta']} | {N} | "
            f"{_fmt(_num(r.get('max_state_err_vs_sf')))} | "
            f"{_fmt(_num(r.get('max_state_err_vs_sf_after_0.5s')))} | "
            f"{_fmt(_num(r.get('ball_entry_time_s')))} | {r['status']} |"
        )
    entered = sum(math.isfinite(_num(r.get("ball_entry_time_s"))) for r in rows)
    L.append(
        f"\nObserved order in e (δ = {d_mid}): err ≈ C·e^p with p = "
        f"{_fmt(order_e['order'])} (R² {_fmt(order_e['r2'])}); in δ "
        f"(e = {e_mid}): p = {_fmt(order_d['order'])} (R² {_fmt(order_d['r2'])}). "
        "Verdict (4.3): **"
        + recovery_verdict(
            classify_trend(order_e, "e")[0], classify_trend(order_d, "δ")[0]
        )
        + "** (it holds if the error shrinks as e → 0 and does not grow as "
        "δ → 0): the error "
        + _trend(order_e, "e")
        + " and "
        + _trend(order_d, "δ")
        + " (X_s uses the same δ, so only the output-feedback error is measured)."
        + f" Verdict (4.2): **{ball_verdict(entered, len(rows))}** (it holds if "
        f"every case enters the ball): {entered}/{len(rows)} cases enter the ball "
        f"‖X‖ ≤ {_fmt(radius)}"
        " within the run and stay there. Figures: sweep_e_delta/*.png."
    )
    return L


def _roa_md(roa, of, cfg) -> list:
    """The region of attraction at chapter 4's settings."""
    L = []
    L.append("\n### Region of attraction, at chapter 4's settings\n")
    n = cfg["roa_n"]
    L.append(
        f"Initial states on a {n} × {n} grid over "
        + _roa_setup(roa, of)
        + f" Simulated {cfg['roa_duration']:g} s each. Figures: roa/state/*.png, "
        "roa/output/*.png (converged, ball entry time, cost, hard feasibility "
        "at t = 0); tables roa/<loop>/roa.csv. A mirrored pair (X, −X) agrees "
        "when both converge or both do not (the models are odd, so a "
        "state-feedback map must be symmetric; an output-feedback one need "
        "not be, its initial estimation error being the same offset at X and "
        "−X). The state-feedback map at chapter 3's own weights is the next "
        "section.\n"
    )
    for kind, r in roa.items():
        L.append("- " + roa_sentence(r["verdict"], r["axes"], kind))
    return L


def _parameters_md(sf, of) -> list:
    """The parameters of both thesis runs, as used (Tables 3.1, 3.2, 4.1)."""
    p, c, o = sf.plant, sf.controller, of.observer
    L = []
    L.append("\n## Parameters as used\n")
    L.append(
        "Table 3.1 (plant): "
        f"J_l = {p.J_l} kg·m², J_r = {p.J_r} kg·m², Mgl = {p.Mgl} N·m, "
        f"k = {p.k} N·m/rad.\n"
    )
    L.append("| | Table 3.2 (state feedback) | Table 4.1 (output feedback) |")
    L.append("|---|---|---|")
    oc = of.controller
    L.append(
        f"| Tp, N, δ | {c.Tp} s, {c.N}, {c.delta} s | {oc.Tp} s, {oc.N}, {oc.delta} s |"
    )
    L.append(
        f"| Q, R | {np.diag(c.Q).tolist()}·I, {c.R[0][0]} | "
        f"{np.diag(oc.Q).tolist()}·I, {oc.R[0][0]} |"
    )
    L.append(f"| X(0) | {sf.X0} | {of.X0} |")
    L.append(
        f"| \\|u\\| ≤, \\|X_j\\| ≤, terminal set | {c.u_max}, {c.x_max}, {c.terminal_set} "
        f"{c.terminal_box} | {oc.u_max}, {oc.x_max}, {oc.terminal_set} "
        f"{oc.terminal_box} |"
    )
    L.append(
        f"| observer | — | e = {o.e}, α = {o.alpha}, β = {o.beta}, "
        f"sat ẑ1, ẑ2, σ̂ = {o.sat_z1}, {o.sat_z2}, {o.sat_sigma}; "
        f"X̂(0) = {o.initial_estimate} |"
    )
    L.append(
        f"| constraints softened | {_PENALTY_TEXT[c.penalty]}, weight "
        f"{c.slack_weight:g} (`controller.penalty: {c.penalty}`) | "
        f"{_PENALTY_TEXT[oc.penalty]}, weight {oc.slack_weight:g} |"
    )
    return L


def _results_md(sf_sum, of_sum, twin_sum) -> list:
    """Both thesis runs and the output-feedback twin, side by side."""
    L = []
    L.append("\n## Results\n")
    L.append(
        "Each output-feedback loop beside its twin: the same controller, δ, "
        "weights and true X(0), fed the true state.\n"
    )
    L.append(
        "| | state feedback, Table 3.2 | state feedback, Table 4.1 (the twin) "
        "| output feedback, Table 4.1 |"
    )
    L.append("|---|---|---|---|")
    keys = [
        ("duration_s", "run length [s]"),
        ("settling_time_s", "settling time [s] (2 % band)"),
        ("max_abs_u", "max \\|u\\| [N·m]"),
        ("cost", "cost ∫X'QX + u'Ru"),
        ("hard_feasible_from_s", "hard problem feasible from [s]"),
        ("hard_feasible_fraction", "fraction of samples hard feasible"),
        ("solve_failures", "solver failures"),
        ("solve_ms_median", "solve median [ms]"),
        ("solve_ms_p95", "solve p95 [ms]"),
        ("solve_ms_max", "solve max [ms]"),
        ("samples_over_delta", "samples whose solve took longer than δ"),
        ("final_state_norm", "‖X(T)‖"),
    ]
    for k, label in keys:
        L.append(
            f"| {label} | {_fmt(sf_sum.get(k))} | {_fmt((twin_sum or {}).get(k))} | "
            f"{_fmt(of_sum.get(k))} |"
        )
    for t in ("0.5s", "2s", "4s"):
        L.append(
            f"| max \\|X − X_twin\\| of the angles after {t[:-1]} s [rad] | — | — "
            f"| {_fmt(of_sum.get(f'max_err_vs_sf_after_{t}'))} |"
        )
    L.append(
        "\nSolve times are wall-clock times of the machine the report ran on, "
        "in the converged mode, which has no time budget (the sqp and rti "
        "modes stop at δ: docs/benchmarks/nmpc.md).\n"
    )
    L.append(
        "\nFigures: state_feedback/rotor_angle.png (fig 3.3), torque.png (3.4); "
        "output_feedback/rotor_angle.png (4.1), torque.png (4.2), "
        "error_link_angle.png (4.3), error_rotor_angle.png (4.4).\n"
    )
    L.append(
        "Animations (Meshcat recordings, self-contained pages that open from "
        "disk; the estimated configuration translucent): "
        "[state feedback](state_feedback/animation.html), "
        "[output feedback](output_feedback/animation.html) — in the folder "
        "`ofnmpc reproduce` writes.\n"
    )
    return L


def _report_md(sf, of, sums, lemma, theorems, roa, cfg, wall) -> str:
    """The report's thesis sections. sums: the summaries of (sf, of, the
    twin); theorems: what `_theorem_section` returns."""
    sf_sum, of_sum, twin_sum = sums
    rows, order_e, order_d, d_mid, e_mid = theorems
    L = []
    L.append("# Reproduction of the thesis: report\n")
    L.append(
        f"Generated by `ofnmpc reproduce` in {wall:.0f} s"
        + (
            " (quick mode: short horizons, tiny grids — not a result)."
            if cfg is QUICK
            else "."
        )
    )
    L += _parameters_md(sf, of)
    L += _results_md(sf_sum, of_sum, twin_sum)
    L.append(_SOFTENING_MARK)
    L += _lemma_md(lemma)
    L += _theorems_md(rows, of.controller, order_e, order_d, d_mid, e_mid)
    L += _roa_md(roa, of, cfg)
    L.append("")
    return "\n".join(L)
