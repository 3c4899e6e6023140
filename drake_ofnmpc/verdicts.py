"""Numerical checks of the thesis's claims (SPEC §5), as pure functions.

- Lemma 3.1: V(X(t_{i+1})) − V(X(t_i)) ≤ −∫_{t_i}^{t_{i+1}} S dτ along the
  nominal state-feedback loop, where the hard problem is feasible.
- Theorem 4.2: the time after which ‖X‖ stays inside a ball of radius r.
- Theorem 4.3: max_{t ≥ t0} ‖X − X_s‖ as e → 0 and δ → 0; `fit_order`
  gives the observed order p of err ≈ C·h^p.
"""

import math

import numpy as np


def stage_integrals(t, X, t_samples, u_samples, Q, R) -> np.ndarray:
    """∫ X'QX + u'Ru over each [t_i, t_{i+1}] (trapezoid on the logged X,
    exact for the held u). Returns one value per sample interval."""
    Q = np.asarray(Q, float)
    R = np.asarray(R, float)
    s = np.einsum("ij,jk,ik->i", X, Q, X)
    out = np.empty(len(t_samples) - 1)
    for i in range(len(t_samples) - 1):
        a, b = t_samples[i], t_samples[i + 1]
        m = (t >= a - 1e-12) & (t <= b + 1e-12)
        tt, ss = t[m], s[m]
        out[i] = float(np.sum(0.5 * (ss[1:] + ss[:-1]) * np.diff(tt)))
        out[i] += (b - a) * float(u_samples[i] @ R @ u_samples[i])
    return out


def value_decrease(V, S_int, feasible, tol: float) -> dict:
    """Lemma 3.1 on a sampled trajectory.

    V: value-function estimates V(X(t_i)) (the optimal costs), S_int: the
    stage-cost integrals over [t_i, t_{i+1}], feasible: hard feasibility per
    sample. The inequality is checked on intervals whose both ends are hard
    feasible; `margin` = ΔV + ∫S (≤ tol means it holds)."""
    V = np.asarray(V, float)
    S_int = np.asarray(S_int, float)
    feas = np.asarray(feasible, bool)
    n = len(S_int)
    margin = V[1 : n + 1] - V[:n] + S_int
    both = feas[:n] & feas[1 : n + 1]
    m = margin[both]
    return {
        "intervals_checked": int(both.sum()),
        "intervals_total": int(n),
        "holds_fraction": float(np.mean(m <= tol)) if m.size else math.nan,
        "max_margin": float(m.max()) if m.size else math.nan,
        "tolerance": float(tol),
        "holds": bool(m.size) and bool(np.all(m <= tol)),
        "max_margin_where_infeasible": float(margin[~both].max())
        if (~both).any()
        else math.nan,
    }


def ball_entry_time(t, X, radius: float) -> float:
    """The earliest t after which ‖X(τ)‖₂ ≤ radius for all logged τ ≥ t
    (NaN if the run ends outside the ball)."""
    norms = np.linalg.norm(np.asarray(X), axis=1)
    outside = norms > radius
    if outside[-1]:
        return math.nan
    idx = np.nonzero(outside)[0]
    return float(t[0]) if idx.size == 0 else float(t[idx[-1] + 1])


def max_error_after(t, X, Xs, t0: float) -> float:
    """max over t ≥ t0 of ‖X(t) − X_s(t)‖₂ (common log times)."""
    n = min(len(X), len(Xs))
    m = np.asarray(t[:n]) >= t0
    if not m.any():
        return math.nan
    return float(
        np.linalg.norm(np.asarray(X)[:n][m] - np.asarray(Xs)[:n][m], axis=1).max()
    )


def fit_order(h, err) -> dict:
    """Least-squares fit of log err = p log h + c; returns p, C and R²."""
    h = np.asarray(h, float)
    err = np.asarray(err, float)
    ok = np.isfinite(err) & (err > 0) & (h > 0)
    if ok.sum() < 2:
        return {
            "order": math.nan,
            "C": math.nan,
            "r2": math.nan,
            "points": int(ok.sum()),
        }
    x, y = np.log(h[ok]), np.log(err[ok])
    p, c = np.polyfit(x, y, 1)
    yhat = p * x + c
    ss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum((y - yhat) ** 2)) / ss if ss > 0 else 1.0
    return {
        "order": float(p),
        "C": float(math.exp(c)),
        "r2": r2,
        "points": int(ok.sum()),
    }
