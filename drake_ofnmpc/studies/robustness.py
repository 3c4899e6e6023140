"""Robustness study for the report: noise × e, model mismatch,
computation delay. Each part is a set of cases run with `sweep.run_cases`
(parallel, resumable) on the output-feedback scenario of Table 4.1.

- noise × e: held white noise of std σ (new sample every δ) on y, for
  several e: the high-gain trade-off (small e recovers state feedback but
  amplifies noise); the best e per noise level is the one of least cost
  among the loops that converged.
- noise rate × σ × e: the same with the noise held for 1e-4, 1e-3 and
  1e-2 s (encoders are read at 1-10 kHz), the best e per (σ, rate),
  chosen the same way.
- mismatch: one model parameter at a time scaled by 0.8, 0.9, 1.1, 1.2 in
  the controller's and observer's model; the plant keeps Table 3.1.
- delay: τ ∈ {0, δ/2, δ}, with and without compensation.
"""

import math
from pathlib import Path

from .cases import run_cases
from .engine import Engine
from .plots import heatmap
from .sweep import write_table

FULL = dict(
    duration=2.0,
    noise_duration=5.0,
    noise=[0.0, 1e-5, 1e-4],
    e=[0.05, 0.02, 0.01],
    factors=[0.8, 0.9, 1.1, 1.2],
    params=["J_l", "J_r", "Mgl", "k"],
    delay_duration=3.0,
    rate_duration=5.0,
    rate_noise=[1e-5],
    rate_e=[0.05, 0.02, 0.01],
    periods=[1e-4, 1e-3, 1e-2],
)
COMPLETE = dict(
    FULL,
    e=[0.05, 0.02, 0.01, 0.005],
    rate_noise=[1e-5, 1e-4],
    rate_e=[0.05, 0.02, 0.01, 0.005],
)
"""`reproduce --full`: both noise grids with e = 0.005, and the noise-rate
grid with σ = 1e-4 as well (the default leaves them out to keep the report within 8 minutes on 2
cores: e = 0.005 at a 1e-4-s hold alone runs 63 s)."""
QUICK = dict(
    duration=0.05,
    noise_duration=0.05,
    noise=[0.0, 1e-4],
    e=[0.02, 0.01],
    factors=[0.9, 1.1],
    params=["k"],
    delay_duration=0.05,
    rate_duration=0.05,
    rate_noise=[1e-4],
    rate_e=[0.02, 0.01],
    periods=[1e-4, 1e-2],
)


def _num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _fmt(v):
    v = _num(v)
    return "—" if not math.isfinite(v) else f"{v:.3g}"


def _converged(r) -> bool:
    return r.get("converged") is True or str(r.get("converged")).lower() == "true"


def best_converged(rows):
    """The row of least cost among those whose loop converged (the run
    completed and ‖X(T)‖₂ < the ball radius), or None if none did: a loop
    that has not settled can cost less over a short run than one that has
    (it has spent less on control so far), so cost alone is no criterion."""
    ok = [r for r in rows if _converged(r) and math.isfinite(_num(r.get("cost")))]
    return min(ok, key=lambda r: _num(r["cost"])) if ok else None


def _radius(rows) -> str:
    radii = {_num(r.get("ball_radius")) for r in rows}
    return _fmt(radii.pop()) if len(radii) == 1 else "the ball radius"


def _noise_e_section(out, cfg, jobs, say, scheduler, base) -> list:
    """Measurement noise against e (noise held for δ): the table and the
    best e per noise level."""
    L = []
    say("robustness: noise × e")
    cases = []
    for sd in cfg["noise"]:
        for e in cfg["e"]:
            cases.append(
                {
                    "values": {"noise_std": sd, "e": e},
                    "overrides": [
                        f"duration={cfg['noise_duration']}",
                        f"observer.e={e}",
                        f"uncertainty.noise_std={sd}",
                        "uncertainty.noise_period=0.01",
                    ],
                }
            )
    # one case store for both noise studies (robustness/noise/cases): a
    # case of both (noise held for δ, the same σ and e) runs once
    rows = run_cases(base, cases, out / "noise", Engine(jobs, scheduler))
    (out / "noise_e").mkdir(parents=True, exist_ok=True)
    write_table(out / "noise_e" / "sweep.csv", rows)
    heatmap(
        out / "noise_e" / "cost.png",
        rows,
        "e",
        "noise_std",
        "cost",
        "closed-loop cost against noise and e",
        log=True,
    )
    L.append(
        f"### Measurement noise and the observer gain e ({cfg['noise_duration']:g} s, "
        "held white noise, a new sample every δ)\n"
    )
    L.append(
        "| noise std [rad] | e | cost | ‖X(T)‖ | converged | max \\|u\\| "
        "| ball entry [s] |"
    )
    L.append("|---|---|---|---|---|---|---|")
    for r in rows:
        L.append(
            f"| {r['noise_std']:g} | {r['e']:g} | {_fmt(r.get('cost'))} | "
            f"{_fmt(r.get('final_state_norm'))} | "
            f"{'yes' if _converged(r) else 'no'} | {_fmt(r.get('max_abs_u'))} | "
            f"{_fmt(r.get('ball_entry_time_s'))} |"
        )
    best = []
    for sd in cfg["noise"]:
        rr = [r for r in rows if r["noise_std"] == sd]
        b = best_converged(rr)
        best.append(
            f"σ = {sd:g}: "
            + (
                f"e = {b['e']:g} (cost {_fmt(b['cost'])})"
                if b is not None
                else f"none of the {len(rr)} e converged"
            )
        )
    L.append(
        f"\nBest e per noise level (least cost among the loops that converged: "
        f"the run completed and ‖X(T)‖₂ < {_radius(rows)}): "
        + "; ".join(best)
        + ". Figure: robustness/noise_e/cost.png; table: "
        "robustness/noise_e/sweep.csv.\n"
    )
    return L


def _mismatch_section(out, cfg, jobs, say, scheduler, base) -> list:
    """One parameter of the controller's and observer's model scaled."""
    L = []
    say("robustness: model mismatch")
    from ..systems.scenario import load_scenario

    nominal = load_scenario(base).plant
    cases = [
        {
            "values": {"param": "none", "factor": 1.0},
            "overrides": [f"duration={cfg['duration']}"],
        }
    ]
    for p in cfg["params"]:
        for f in cfg["factors"]:
            cases.append(
                {
                    "values": {"param": p, "factor": f},
                    "overrides": [
                        f"duration={cfg['duration']}",
                        f"model.{p}={getattr(nominal, p) * f!r}",
                    ],
                }
            )
    rows = run_cases(base, cases, out / "mismatch", Engine(jobs, scheduler))
    write_table(out / "mismatch" / "sweep.csv", rows)
    L.append(
        f"### Model mismatch ({cfg['duration']:g} s; one parameter of the "
        "controller's and observer's model scaled, plant as Table 3.1)\n"
    )
    L.append("| parameter | factor | cost | ‖X(T)‖ | max \\|u\\| | converged |")
    L.append("|---|---|---|---|---|---|")
    for r in rows:
        L.append(
            f"| {r['param']} | {r['factor']:g} | {_fmt(r.get('cost'))} | "
            f"{_fmt(r.get('final_state_norm'))} | {_fmt(r.get('max_abs_u'))} | "
            f"{'yes' if _converged(r) else 'no'} |"
        )
    failed = [
        "the nominal model" if r["param"] == "none" else f"{r['param']}×{r['factor']:g}"
        for r in rows
        if not _converged(r)
    ]
    L.append(
        f"\nconverged: the run completed and ‖X(T)‖₂ < {_radius(rows)} (the "
        "sweep's ball criterion). Finding: "
        + (
            f"every one of the {len(rows)} mismatched models converges"
            if not failed
            else f"{len(rows) - len(failed)} of {len(rows)} converge; not: "
            + ", ".join(failed)
        )
        + ". Table: robustness/mismatch/sweep.csv.\n"
    )
    return L


def _delay_section(out, cfg, jobs, say, scheduler, base) -> list:
    """Computation delay, with and without compensation."""
    L = []
    say("robustness: computation delay")
    cases = []
    for tau_frac in (0.0, 0.5, 1.0):
        for comp in (False,) if tau_frac == 0 else (False, True):
            tau = 0.01 * tau_frac
            cases.append(
                {
                    "values": {"delay": tau, "compensation": comp},
                    "overrides": [
                        f"duration={cfg['delay_duration']}",
                        f"controller.delay={tau!r}",
                        f"controller.delay_compensation={'true' if comp else 'false'}",
                    ],
                }
            )
    rows = run_cases(base, cases, out / "delay", Engine(jobs, scheduler))
    write_table(out / "delay" / "sweep.csv", rows)
    L.append(
        f"\n### Computation delay ({cfg['delay_duration']:g} s; u_i applied at "
        "t_i + τ; compensation predicts X over τ)\n"
    )
    L.append("| τ [s] | compensation | cost | settling [s] | ‖X(T)‖ | max \\|u\\| |")
    L.append("|---|---|---|---|---|---|")
    for r in rows:
        L.append(
            f"| {r['delay']:g} | {'yes' if r['compensation'] else 'no'} | "
            f"{_fmt(r.get('cost'))} | {_fmt(r.get('settling_time_s'))} | "
            f"{_fmt(r.get('final_state_norm'))} | {_fmt(r.get('max_abs_u'))} |"
        )
    L.append("\n" + _delay_finding(rows) + " Table: robustness/delay/sweep.csv.\n")
    return L


def robustness_study(
    out, quick=False, jobs=0, say=None, scheduler=None, complete=False
) -> str:
    """Runs the three parts under `out`; returns the report's markdown."""
    cfg = QUICK if quick else COMPLETE if complete else FULL
    out = Path(out)
    say = say or (lambda msg: None)
    base = "output_feedback"
    L = ["## Robustness (beyond the thesis)\n"]

    L += _noise_e_section(out, cfg, jobs, say, scheduler, base)
    L += noise_rate_section(out, cfg, jobs, say, scheduler, base)

    L += _mismatch_section(out, cfg, jobs, say, scheduler, base)
    L += _delay_section(out, cfg, jobs, say, scheduler, base)
    return "\n".join(L)


def _delay_finding(rows) -> str:
    """One line: how the cost moves with τ, and what compensation does."""
    by = {
        (float(r["delay"]), str(r["compensation"]).lower() == "true"): _num(
            r.get("cost")
        )
        for r in rows
    }
    base = by.get((0.0, False), math.nan)
    parts = []
    for tau in sorted({k[0] for k in by if k[0] > 0}):
        plain, comp = by.get((tau, False), math.nan), by.get((tau, True), math.nan)
        parts.append(
            f"τ = {tau:g} s: cost {_fmt(plain)} without compensation, {_fmt(comp)} with"
        )
    return f"Finding: with no delay the cost is {_fmt(base)}; " + "; ".join(parts) + "."


def noise_rate_section(out, cfg, jobs, say, scheduler, base) -> list[str]:
    """Noise period × σ × e: cases, table, best e per (σ, rate), and what it
    means for the thesis's e = 0.01. Returns the report's lines."""
    say("robustness: noise rate × σ × e")
    T = cfg["rate_duration"]
    cases = []
    for sd in cfg["rate_noise"]:
        for h in cfg["periods"]:
            for e in cfg["rate_e"]:
                cases.append(
                    {
                        "values": {"noise_std": sd, "noise_period": h, "e": e},
                        "overrides": [
                            f"duration={T}",
                            f"observer.e={e}",
                            f"uncertainty.noise_std={sd}",
                            f"uncertainty.noise_period={h}",
                        ],
                    }
                )
    rows = run_cases(base, cases, out / "noise", Engine(jobs, scheduler))
    (out / "noise_rate").mkdir(parents=True, exist_ok=True)
    write_table(out / "noise_rate" / "sweep.csv", rows)
    L = [
        f"### Noise at sensor rates ({T:g} s; held white noise, a new sample "
        "every h; table: robustness/noise_rate/sweep.csv)\n",
        "Noise held for less than δ is integrated with Bogacki–Shampine 3 at "
        "1e-3, the noise response resolved by the integrator "
        "(`uncertainty.noise_integration: auto`): within a few per cent of "
        "scipy's Radau in the cost where the input chatters, not pointwise "
        "(docs/theory.md §6). Noise held for δ: the scenario's radau3, the "
        "observer's response to each sample in closed form.\n",
        "| noise std [rad] | h [s] | "
        + " | ".join(f"cost, e = {e:g}" for e in cfg["rate_e"])
        + " | best e (converged) | max \\|u\\| at best e |",
        "|---|---|" + "---|" * len(cfg["rate_e"]) + "---|---|",
    ]
    best = {}
    for sd in cfg["rate_noise"]:
        for h in cfg["periods"]:
            rr = [r for r in rows if r["noise_std"] == sd and r["noise_period"] == h]
            by_e = {r["e"]: r for r in rr}
            b = best_converged(rr)
            best[(sd, h)] = b
            best_e = "none converged" if b is None else f"{b['e']:g}"
            best_u = "—" if b is None else _fmt(b.get("max_abs_u"))
            L.append(
                f"| {sd:g} | {h:g} | "
                + " | ".join(
                    _fmt(by_e.get(e, {}).get("cost"))
                    + ("" if _converged(by_e.get(e, {})) else " (n.c.)")
                    for e in cfg["rate_e"]
                )
                + f" | {best_e} | {best_u} |"
            )
    L.append(
        f"\n(n.c.: not converged — ‖X(T)‖₂ ≥ {_radius(rows)} at the end of the "
        f"{T:g}-s run; the best e is the least cost among the converged ones.)\n"
    )
    L.append(_thesis_e_sentence(rows, best, cfg))
    L.append("")
    return L


def _thesis_e_sentence(rows, best, cfg) -> str:
    """What the table means for the thesis's e = 0.01, from the numbers."""
    parts = []
    for (sd, h), b in best.items():
        if b is None:
            parts.append(f"σ = {sd:g}, h = {h:g}: no e converged within the run")
            continue
        r01 = next(
            (
                r
                for r in rows
                if r["noise_std"] == sd and r["noise_period"] == h and r["e"] == 0.01
            ),
            None,
        )
        if r01 is None or not math.isfinite(_num(r01.get("cost"))):
            parts.append(f"σ = {sd:g}, h = {h:g}: e = 0.01 did not finish")
        elif b["e"] == 0.01:
            parts.append(f"σ = {sd:g}, h = {h:g}: e = 0.01 is best")
        else:
            ratio = _num(r01["cost"]) / _num(b["cost"])
            parts.append(
                f"σ = {sd:g}, h = {h:g}: e = {b['e']:g} is best; e = 0.01 costs "
                f"{ratio:.3g}× as much"
            )
    trend = []
    for sd in cfg["rate_noise"]:
        costs = [
            (h, _num(r.get("cost")))
            for h in sorted(cfg["periods"], reverse=True)
            for r in rows
            if r["noise_std"] == sd and r["noise_period"] == h and r["e"] == 0.01
        ]
        if costs:
            trend.append(
                f"σ = {sd:g}: " + ", ".join(f"{_fmt(c)} (h = {h:g})" for h, c in costs)
            )
    return (
        "For the thesis's e = 0.01: "
        + "; ".join(parts)
        + ". Its cost as the sensor gets faster: "
        + "; ".join(trend)
        + "."
    )
