"""Closed-loop metrics and the files the examples write (CSV, JSON).

Definitions (used in every summary):
- settling time: the earliest t after which ‖X(τ)‖∞ ≤ 2 % of ‖X(0)‖∞ for
  all logged τ ≥ t (NaN if the run ends outside the band);
- cost: ∫ X'QX + u'Ru dt over the run, trapezoid on the logged X, exact for
  the held u (Q, R of the scenario's controller);
- hard_feasible_from_s: the first sample from which the hard problem
  (all slacks zero) stays feasible to the end of the run (NaN if never).
"""

import csv
import json
import math
from pathlib import Path

import numpy as np

from ..control.controller import SAMPLE_STATUS
from ..systems.diagrams import ClosedLoopResult

STATE_COLUMNS = ("z1", "z2", "x1", "x2")


def state_columns(scenario) -> list[str]:
    """The state names of the scenario's system (the manipulator's, or the
    user model's state_names)."""
    return list(scenario.system_model().state_names)


def observer_columns(r: int, m: int = 1) -> list[str]:
    """(ẑ1, ẑ2, x̂1, …, x̂r, σ̂) as column names; for m channels each block
    is m wide, its entries suffixed _1 … _m."""
    blocks = ["zh1", "zh2", *(f"xh{i + 1}" for i in range(r)), "sigmah"]
    if m == 1:
        return blocks
    return [f"{b}_{i + 1}" for b in blocks for i in range(m)]


def channels(scenario) -> int:
    """Number of input/output channels m of the scenario's system."""
    return scenario.system_model().m


def position_columns(scenario) -> list[int]:
    """Indices of the blocks z1 and x1 (for the arms: link and rotor angles)."""
    m = channels(scenario)
    return [*range(m), *range(2 * m, 3 * m)]


def settling_time(t, X, band: float = 0.02) -> float:
    X = np.asarray(X)
    ref = np.max(np.abs(X[0]))
    if ref == 0:
        return 0.0
    outside = np.max(np.abs(X), axis=1) > band * ref
    if outside[-1]:
        return math.nan
    idx = np.nonzero(outside)[0]
    return 0.0 if idx.size == 0 else float(t[idx[-1] + 1])


def closed_loop_cost(result: ClosedLoopResult) -> float:
    cfg = result.scenario.controller
    U = result.u_samples
    Q, R = cfg.weights(result.X.shape[1], U.shape[1] if U.ndim == 2 else 1)
    t, X = result.t, result.X
    s = np.einsum("ij,jk,ik->i", X, Q, X)
    cost = float(np.sum(0.5 * (s[1:] + s[:-1]) * np.diff(t)))
    T = t[-1]
    ts = result.t_applied
    ends = np.minimum(np.append(ts[1:], T), T)
    dur = np.clip(ends - ts, 0.0, None)
    U = result.u_samples
    cost += float(np.sum(dur * np.einsum("ij,jk,ik->i", U, R, U)))
    return cost


def hard_feasible_from(result: ClosedLoopResult) -> float:
    hf = result.diag("hard_feasible") > 0.5
    if not hf.any() or not hf[-1]:
        return math.nan
    bad = np.nonzero(~hf)[0]
    i = 0 if bad.size == 0 else bad[-1] + 1
    return float(result.t_samples[i])


def _nanmax(v) -> float:
    v = np.asarray(v, float)
    return float(np.nanmax(v)) if np.isfinite(v).any() else math.nan


def summary(result: ClosedLoopResult) -> dict:
    w = result.solve_wall_s * 1e3
    cfg = result.scenario.controller
    out = {
        "scenario": result.scenario.name,
        "mode": cfg.mode,
        "solver": cfg.effective_solver,
        "duration_s": float(result.t[-1]),
        "settling_time_s": settling_time(result.t, result.X),
        "max_abs_u": float(np.max(np.abs(result.u_samples))),
        "max_abs_u_plan": _nanmax(result.diag("max_abs_u_plan")),
        "cost": closed_loop_cost(result),
        "hard_feasible_from_s": hard_feasible_from(result),
        "hard_feasible_fraction": float(np.mean(result.diag("hard_feasible"))),
        "solve_failures": int(np.sum(result.diag("fallback") > 0)),
        "samples_not_converged": int(np.sum(result.diag("success") < 0.5)),
        "final_state_norm": float(np.linalg.norm(result.X[-1])),
        "solve_ms_median": float(np.median(w)),
        "solve_ms_p95": float(np.percentile(w, 95)),
        "solve_ms_max": float(np.max(w)),
        "samples_over_delta": int(np.sum(w > cfg.delta * 1e3)),
        "sim_wall_s": float(result.sim_wall_s),
    }
    out["status"] = result.status
    codes = result.diag("status").astype(int) if len(result.diagnostics) else []
    out["sample_status_counts"] = {
        name: int(np.sum(codes == i)) for i, name in enumerate(SAMPLE_STATUS)
    }
    if result.observer_state is not None:
        # over every integrator step (the peaking lasts ~10 µs), not only
        # at the logged sample instants
        raw = np.asarray(
            result.state_peaks.get(
                "observer", np.max(np.abs(result.observer_state), axis=0)
            )
        )
        sat = np.max(np.abs(result.Xhat), axis=0)
        m = channels(result.scenario)
        names = observer_columns(len(raw) // m - 3, m)
        out["peak_raw_estimate"] = dict(zip(names, map(float, raw)))
        out["peak_saturated_estimate"] = dict(zip(names[: len(sat)], map(float, sat)))
    return out


def error_vs_reference(result: ClosedLoopResult, ref: ClosedLoopResult) -> dict:
    """max over the link and rotor angles (blocks z1, x1) of |X − X_ref|
    after 0.5 s, 2 s, 4 s."""
    n = min(len(result.t), len(ref.t))
    cols = position_columns(result.scenario)
    err = np.abs(result.X[:n, cols] - ref.X[:n, cols]).max(axis=1)
    t = result.t[:n]
    out = {}
    for key, t0 in (("0.5s", 0.5), ("2s", 2.0), ("4s", 4.0)):
        mask = t >= t0
        out[f"max_err_vs_sf_after_{key}"] = (
            float(err[mask].max()) if mask.any() else math.nan
        )
    return out


def write_trajectory_csv(path, result: ClosedLoopResult, ref=None) -> None:
    names = state_columns(result.scenario)
    m = result.u_samples.shape[1] if result.u_samples.ndim == 2 else 1
    u_names = ["u"] if m == 1 else [f"u{i + 1}" for i in range(m)]
    cols = ["t", *names, *u_names]
    data = [result.t, *result.X.T, *result.u_at(result.t).T]
    # the per-sample status (the log is at the sample instants; a row with
    # no sample of its own, e.g. the end of the run, has -1)
    status = np.full(len(result.t), -1.0)
    if len(result.t_samples):
        idx = np.clip(
            np.searchsorted(result.t_samples, result.t - 1e-9),
            0,
            len(result.t_samples) - 1,
        )
        own = np.abs(result.t_samples[idx] - result.t) < 1e-9
        status[own] = result.diag("status")[idx[own]]
    cols.append("status")
    data.append(status)
    if result.observer_state is not None:
        m = channels(result.scenario)
        cols += observer_columns(result.observer_state.shape[1] // m - 3, m)
        data += list(result.observer_state.T)
    if ref is not None:
        n = len(result.t)
        cols += [f"{c}_sf" for c in names] + [f"{c}_sf" for c in u_names]
        data += list(ref.X[:n].T) + list(ref.u_at(result.t).T)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for row in zip(*data):
            w.writerow([f"{v:.12g}" for v in row])


def write_json(path, data: dict) -> None:
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        return v

    Path(path).write_text(json.dumps(clean(data), indent=2) + "\n")
