"""Numerical checks of the thesis's claims (docs/theory.md §7), as pure functions.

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
    """Lemma 3.1's inequality on a sampled trajectory.

    The inequality V(X(t_{i+1})) − V(X(t_i)) ≤ −∫S is checked on the
    intervals whose both ends are hard feasible.

    Parameters
    ----------
    V : array_like
        Value-function estimates V(X(t_i)) (the optimal costs), per sample.
    S_int : array_like
        The stage-cost integrals over [t_i, t_{i+1}].
    feasible : array_like of bool
        Hard feasibility per sample.
    tol : float
        The tolerance: an interval holds when ΔV + ∫S ≤ tol.

    Returns
    -------
    dict
        'intervals_checked' and 'intervals_total'; over the checked ones,
        'holds_fraction' (margin ≤ tol), 'max_margin' and 'holds' (every
        one); 'tolerance'; and 'max_margin_where_infeasible' over the
        others. The margin of an interval is ΔV + ∫S.
    """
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
    """When a trajectory enters a ball for good.

    Parameters
    ----------
    t : array_like
        Log times [s], shape (k,).
    X : array_like
        States at t, shape (k, n).
    radius : float
        The ball's radius r.

    Returns
    -------
    float
        The earliest t after which ‖X(τ)‖₂ ≤ r for every logged τ ≥ t; NaN
        if the run ends outside the ball.
    """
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


TREND_MIN_ORDER = 0.1
"""|p| at or above which a fitted err ≈ C·h^p counts as a trend."""
TREND_MIN_R2 = 0.8
"""R² of the log-log fit at or above which a trend counts as established."""
TREND_MIN_POINTS = 3
"""Fewest finite points for a trend verdict."""


def classify_trend(fit: dict, name: str) -> tuple[str, str]:
    """(kind, sentence) for a `fit_order` result: kind is 'shrinks', 'grows',
    'flat' or 'undetermined', by the stated criterion: a trend is
    |p| ≥ TREND_MIN_ORDER with R² ≥ TREND_MIN_R2 over ≥ TREND_MIN_POINTS
    points; |p| < TREND_MIN_ORDER with R² ≥ TREND_MIN_R2 is flat; anything
    else is undetermined. The sentence names the criterion."""
    p, r2, k = fit.get("order"), fit.get("r2"), fit.get("points", 0)
    crit = (
        f"criterion: |p| ≥ {TREND_MIN_ORDER:g} with R² ≥ {TREND_MIN_R2:g} over "
        f"≥ {TREND_MIN_POINTS} points"
    )
    if p is None or not math.isfinite(p) or k < TREND_MIN_POINTS:
        return "undetermined", f"cannot be fitted in {name} ({k} points; {crit})"
    if not (r2 is not None and math.isfinite(r2) and r2 >= TREND_MIN_R2):
        return (
            "undetermined",
            f"shows no consistent power law in {name} (p = {p:.2f}, R² = {r2:.2f}; {crit})",
        )
    if abs(p) < TREND_MIN_ORDER:
        return (
            "flat",
            f"does not change with {name} (p = {p:.2f}, R² = {r2:.2f}; {crit})",
        )
    if p > 0:
        return (
            "shrinks",
            f"shrinks as {name} → 0 with order p = {p:.2f} (R² = {r2:.2f}; {crit})",
        )
    return (
        "grows",
        f"grows as {name} → 0 with order p = {p:.2f} (R² = {r2:.2f}; {crit})",
    )


LEMMA_REL_TOL = 1e-4
"""Lemma 3.1 is counted as holding on an interval when ΔV + ∫S ≤ tol with
tol = LEMMA_ABS_TOL + LEMMA_REL_TOL·max V over the hard-feasible samples
(where V is the cost of the unsoftened problem: no slack penalty in it)."""
LEMMA_ABS_TOL = 1e-6


def lemma_tolerance(V, feasible) -> float:
    """The tolerance of `value_decrease` (see LEMMA_REL_TOL)."""
    V = np.asarray(V, float)
    feas = np.asarray(feasible, bool) & np.isfinite(V)
    scale = float(np.abs(V[feas]).max()) if feas.any() else 0.0
    return LEMMA_ABS_TOL + LEMMA_REL_TOL * scale


def fit_order(h, err) -> dict:
    """Least-squares fit of an order: log err = p·log h + log C.

    Parameters
    ----------
    h : array_like
        The parameter's values (e or δ).
    err : array_like
        The errors at those values; pairs with a non-positive or non-finite
        entry are left out.

    Returns
    -------
    dict
        'order' (p), 'C', 'r2' (the fit's R²) and 'points' (the pairs
        used); NaN where fewer than two remain.
    """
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


def recovery_verdict(kind_e: str, kind_delta: str) -> str:
    """The verdict word on Theorem 4.3 (trajectory recovery: ‖X − X_s‖ → 0
    as e → 0 and δ → 0) from the trends of `classify_trend`: 'holds' if the
    error shrinks with e and does not grow as δ → 0; 'holds in part' if it
    shrinks with e only, or is flat in e; 'does not hold' if it grows as
    e → 0; 'cannot be judged' if the e trend is undetermined."""
    if kind_e == "grows":
        return "does not hold"
    if kind_e == "undetermined":
        return "cannot be judged"
    if kind_e == "shrinks" and kind_delta in ("shrinks", "flat"):
        return "holds"
    return "holds in part"


def ball_verdict(entered: int, total: int) -> str:
    """The verdict word on Theorem 4.2 (practical stability: every case
    enters the ball and stays): 'holds' if all `total` cases did, 'holds in
    part' if some, 'does not hold' if none ('cannot be judged' with none)."""
    if total <= 0:
        return "cannot be judged"
    if entered >= total:
        return "holds"
    return "holds in part" if entered > 0 else "does not hold"
