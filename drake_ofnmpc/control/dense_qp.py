"""A small dense QP solver for the condensed NMPC subproblem.

    minimise ½ x'Hx + q'x   subject to   C x ≥ b,      H ≻ 0

by the dual active-set method of Goldfarb & Idnani (Math. Programming 27,
1983): start at the unconstrained minimiser, add the most violated
constraint, and take primal/dual steps that keep the dual feasible, dropping
a constraint whenever its multiplier would turn negative. For a strictly
convex QP it terminates in finitely many steps with the optimum, or proves
the QP infeasible. The projections are recomputed from H⁻¹ at every step
(|active set| ≪ dimension here, so the O(n²·|A|) recomputation is cheaper in
numpy than the factorisation updates of the original paper).

With `upper`, a bound on each row's multiplier, the same iteration solves
the exact-penalty QP min ½x'Hx + q'x + Σ w_r·max(0, b_r − C_r x), whose
dual is the hard QP's with the box 0 ≤ λ ≤ w (docs/theory.md §2).

`solve_dense_qp` never raises: it returns None when the QP is infeasible, on
an iteration cap, or when the result fails its own KKT check, and the caller
falls back to a general QP solver.
"""

import numpy as np


def solve_dense_qp(
    H,
    q,
    C,
    b,
    tol: float = 1e-9,
    max_iter: int | None = None,
    guess=None,
    Hinv=None,
    upper=None,
    saturated=None,
    stop=None,
):
    """(x, λ, iterations) with Hx + q = C'λ, λ ≥ 0, Cx ≥ b, λ'(Cx − b) = 0,
    or None (infeasible, iteration cap, or KKT check failed).

    tol: primal feasibility tolerance, relative to 1 + |b_i|.
    guess: row indices expected active (e.g. the previous solve's): the
    equality-constrained QP on them is solved first and repaired by
    primal-dual active-set steps (`_warm_active_set`); its point is
    returned, with iterations = 0, if it passes the KKT certificate;
    otherwise the dual active-set iteration runs from the guess reduced to
    a dual-feasible start (`_dual_feasible_start`), or, without a guess,
    from the unconstrained minimiser. Either way the result carries the
    same certificate. max_iter = 0: the guess's repairs only.
    Hinv: H⁻¹ when the caller has it (H is then taken as positive
    definite); else it is formed here from a Cholesky factor, whose failure
    returns None.

    upper: per row, an upper bound w_r on its multiplier (∞: a hard row).
    The problem solved is then the exact-penalty (L1) QP

        minimise ½ x'Hx + q'x + Σ_r w_r·max(0, b_r − C_r x)

    whose KKT conditions are those above with 0 ≤ λ_r ≤ w_r, λ_r = 0 where
    C_r x > b_r and λ_r = w_r where C_r x < b_r (a row violated by its
    slack s_r = b_r − C_r x > 0). Its dual is the same as the hard QP's with
    the box 0 ≤ λ ≤ w, and the dual active-set iteration carries over:
    a row whose multiplier reaches w_r while it is still violated is
    *saturated* (its multiplier stays at w_r, the row may stay violated),
    and a saturated row that becomes over-satisfied is brought back with
    its multiplier falling from w_r (docs/theory.md §2). With every w_r = ∞
    it is the hard iteration, step for step. saturated: rows guessed at
    their bound (with `guess`, the previous solve's).

    stop: a callable, asked before every dual active-set step whether the
    time is up (the caller's deadline); if it says so, None is returned, as
    at the cap."""
    H = np.asarray(H, float)
    q = np.asarray(q, float)
    C = np.asarray(C, float).reshape(-1, q.size)
    b = np.asarray(b, float).reshape(-1)
    w = None if upper is None else np.asarray(upper, float).reshape(b.size)
    if w is not None and np.isinf(w).all():
        w = None
    if Hinv is None:
        try:
            Linv = np.linalg.inv(np.linalg.cholesky(H))
        except np.linalg.LinAlgError:
            return None
        Hinv = Linv.T @ Linv
    scale = tol * (1.0 + np.abs(b))
    sat0 = []  # (a hard row cannot be saturated: such a guess is ignored)
    if saturated is not None and w is not None:
        sat0 = [int(r) for r in saturated if np.isfinite(w[int(r)])]
    start = None
    if (guess is not None and len(guess)) or sat0:
        rows = [] if guess is None else list(guess)
        out = _warm_active_set(H, q, C, b, Hinv, rows, scale, w, sat0)
        if out is not None:
            return out[0], out[1], 0
        start = _dual_feasible_start(q, C, b, Hinv, rows, w, sat0)
    cap = max_iter if max_iter is not None else 3 * b.size + 10
    if start is None:
        start = (-Hinv @ q, [], np.zeros(0), set())
    out = _dual_active_set(Hinv, C, b, w, scale, cap, stop, *start)
    if out is None:
        return None
    return _refined(H, q, C, b, Hinv, scale, w, *out)


def _refined(H, q, C, b, Hinv, scale, w, x, active, u, sat, it):
    """The dual iteration's end, certified: x was reached by many steps, so
    the equality QP on the final sets, solved afresh, removes their
    accumulated round-off (kept if it certifies); else x itself if it
    certifies; else None."""
    refined = _warm_active_set(H, q, C, b, Hinv, active, scale, w, sorted(sat), 1)
    if refined is not None:
        return refined[0], refined[1], it
    lam = np.zeros(b.size)
    lam[active] = u
    if sat:
        idx = np.fromiter(sat, int)
        lam[idx] = w[idx]
    if not _certified(H, q, C, b, x, lam, scale, w):
        return None
    return x, lam, it


def _most_violated(C, b, x, scale, sat):
    """The row the dual iteration adds next: the most violated relative to
    its tolerance (a saturated row is violated when over-satisfied), or
    None when every row is met."""
    if not b.size:
        return None
    s = C @ x - b
    if sat:
        v = -s / scale
        idx = np.fromiter(sat, int)
        v[idx] = -v[idx]
        p = int(np.argmax(v))
        return None if v[p] <= 1.0 else p
    p = int(np.argmin(s / scale))
    return None if s[p] >= -scale[p] else p


def _partial_step(u, r, wa):
    """(t1, k, to_bound): the largest step along −r that keeps every active
    multiplier u in [0, wa] (wa None: no upper bounds), and the row k that
    leaves (to λ = 0, or with `to_bound` to λ = wa_k); t1 = inf, k = −1:
    none."""
    t1, k, to_bound = np.inf, -1, False
    pos = np.flatnonzero(r > 1e-12) if r.size else r
    if pos.size:
        ratios = u[pos] / r[pos]
        j = int(np.argmin(ratios))
        t1, k = float(ratios[j]), int(pos[j])
    if wa is not None and r.size:
        neg = np.flatnonzero((r < -1e-12) & np.isfinite(wa))
        if neg.size:
            ratios = (u[neg] - wa[neg]) / r[neg]
            j = int(np.argmin(ratios))
            if ratios[j] < t1:
                t1, k, to_bound = float(ratios[j]), int(neg[j]), True
    return t1, k, to_bound


def _bordered(S, col, corner):
    """[[S, col], [col', corner]]."""
    k = S.shape[0]
    S2 = np.empty((k + 1, k + 1))
    S2[:k, :k] = S
    S2[:k, k] = S2[k, :k] = col
    S2[k, k] = corner
    return S2


def _dual_active_set(Hinv, C, b, w, scale, cap, stop, x, active, u, sat):
    """The dual active-set iteration from a dual-feasible start: x the
    minimiser with the rows `active` held as equalities (multipliers u, in
    [0, w]) and the rows `sat` at their bound w. (x, active, u, sat,
    iterations), or None (infeasible, `cap` iterations, or `stop()` true
    before a step)."""
    active = list(active)
    sat = set(sat)
    # HiN = H⁻¹N and S = N'H⁻¹N for the active rows N = C_A', kept up to
    # date as rows join and leave (a bordered S, a deleted row and column)
    HiN = Hinv @ C[active].T if active else np.zeros((C.shape[1], 0))
    S = C[active] @ HiN
    it = 0
    while it < cap:
        p = _most_violated(C, b, x, scale, sat)
        if p is None:
            break
        sigma = -1.0 if p in sat else 1.0
        sat.discard(p)
        n_p = sigma * C[p]
        w_p = np.inf if w is None else w[p]
        u_p = 0.0  # p's multiplier, counted in the direction of n_p
        while it < cap:
            if stop is not None and stop():
                return None
            it += 1
            hn = Hinv @ n_p
            y = HiN.T @ n_p  # N'H⁻¹n_p (H⁻¹ symmetric)
            if active:
                # r = S⁻¹N'H⁻¹n_p, z = H⁻¹n_p − H⁻¹N·r
                try:
                    r = np.linalg.solve(S, y)
                except np.linalg.LinAlgError:
                    return None
                z = hn - HiN @ r
            else:
                r = np.zeros(0)
                z = hn
            # partial step: the largest that keeps every active multiplier
            # in [0, w] (k leaves to λ = 0, or with `to_bound` to λ = w)
            t1, k, to_bound = _partial_step(u, r, None if w is None else w[active])
            zn = float(z @ n_p)
            violation = float(sigma * b[p] - n_p @ x)
            t2 = violation / zn if zn > 1e-14 * (1.0 + n_p @ n_p) else np.inf
            t3 = w_p - u_p  # p's multiplier reaches its bound
            t = min(t1, t2, t3)
            if not np.isfinite(t):
                return None  # infeasible
            if np.isfinite(t2):
                x = x + t * z
            u = u - t * r
            u_p += t
            if t2 <= min(t1, t3):
                active.append(p)
                u = np.append(u, u_p if sigma > 0 else w_p - u_p)
                # border S with row p (H⁻¹C_p = σ·hn)
                S = _bordered(S, sigma * y, float(n_p @ hn))
                HiN = np.column_stack([HiN, sigma * hn])
                break
            if t3 <= t1:
                if sigma > 0:
                    sat.add(p)  # stays violated, at λ = w
                break  # (sigma < 0: λ_p fell to 0, the row is satisfied)
            if to_bound:
                sat.add(active[k])
            del active[k]
            u = np.delete(u, k)
            keep = np.r_[0:k, k + 1 : S.shape[0]]
            S = S[np.ix_(keep, keep)]
            HiN = HiN[:, keep]
        else:
            return None
    else:
        return None
    return x, active, u, sat, it


def _dual_feasible_start(q, C, b, Hinv, rows, w, sat):
    """A start for the dual active-set iteration from guessed rows: the
    equality QP on them, dropping the row with the most negative multiplier
    (and moving one above its bound w to the saturated rows) until every
    multiplier lies in [0, w]. (x, active, u, sat), or None if the guess
    leaves nothing (the cold start) or its rows are dependent. Any such point is a valid
    start (Goldfarb & Idnani's S-pair): the iteration then only adds what
    the guess missed."""
    rows = sorted(set(int(r) for r in rows))
    sat = set(int(r) for r in sat)
    while True:
        if not rows and not sat:
            return None
        sol = _equality_qp(q, C, b, Hinv, rows, sorted(sat), w)
        if sol is None:
            return None
        x, lam = sol
        if not rows:
            return x, [], lam, sat
        j = int(np.argmin(lam))
        if lam[j] < 0.0:
            del rows[j]
            continue
        if w is not None:
            over = lam - w[rows]
            j = int(np.argmax(over))
            if over[j] > 0.0:
                sat.add(rows[j])
                del rows[j]
                continue
        return x, rows, lam, sat


def _equality_qp(q, C, b, Hinv, rows, sat, w):
    """(x, λ_rows): the minimiser with the rows held at equality and the
    saturated rows' w_r·C_r in the linear term, and the rows' multipliers;
    None if the rows are dependent."""
    qt = q - C[sat].T @ w[sat] if sat else q
    if not rows:
        return -Hinv @ qt, np.zeros(0)
    N = C[rows].T
    HiN = Hinv @ N
    try:
        lam = np.linalg.solve(N.T @ HiN, b[rows] + HiN.T @ qt)
    except np.linalg.LinAlgError:
        return None
    return HiN @ lam - Hinv @ qt, lam


def _warm_active_set(H, q, C, b, Hinv, rows, scale, w=None, sat=(), repairs: int = 2):
    """From a guessed active set, primal-dual active-set repairs (Bergounioux,
    Ito & Kunisch's strategy: keep the rows with positive multipliers, add
    the violated ones, re-solve the equality QP) until the set stops
    changing and the point passes the KKT certificate; (x, λ) or None. The
    guess of the previous sample is usually a row or two away, where the
    dual active-set iteration from the unconstrained minimiser would add
    every active row again. With multiplier bounds w, `sat` are the rows
    guessed at their bound: their w_r·C_r enters the linear term, an active
    row whose multiplier exceeds w_r joins them, and one of them that is
    over-satisfied rejoins the active rows."""
    rows = sorted(set(int(r) for r in rows))
    sat = sorted(set(int(r) for r in sat))
    for _ in range(repairs):
        sol = _equality_qp(q, C, b, Hinv, rows, sat, w)
        if sol is None:
            return None
        x, lam_a = sol
        lam = np.zeros(b.size)
        lam[rows] = lam_a
        if sat:
            lam[sat] = w[sat]
        s = C @ x - b
        if w is None:
            keep = [r for r, v in zip(rows, lam_a) if v > 0.0]
            new_sat = []
        else:
            keep = [r for r, v in zip(rows, lam_a) if 0.0 < v < w[r]]
            new_sat = [r for r, v in zip(rows, lam_a) if v >= w[r]]
            new_sat += [r for r in sat if s[r] <= scale[r]]
            keep += [r for r in sat if s[r] > scale[r]]
        add = np.flatnonzero(s < -scale)
        new_sat = sorted(set(new_sat))
        new = sorted((set(keep) | set(int(i) for i in add)) - set(new_sat))
        if new == rows and new_sat == sat:
            return (x, lam) if _certified(H, q, C, b, x, lam, scale, w) else None
        if not new and not new_sat:
            return None
        rows, sat = new, new_sat
    return None


def _certified(H, q, C, b, x, lam, scale, w=None) -> bool:
    """The certificate: every KKT condition, checked at (x, λ); with
    multiplier bounds w, those of the exact-penalty QP (0 ≤ λ ≤ w, λ = 0
    on rows satisfied with margin, λ = w on rows violated)."""
    s = C @ x - b
    grad = H @ x + q
    stat = grad - C.T @ lam
    gscale = 1.0 + np.abs(q).max() + np.abs(H).max() * (1.0 + np.abs(x).max())
    ctol = 1e-8 * gscale * (1.0 + np.abs(s).max())
    if w is None:
        infeasible = (s < -10 * scale).any()
        slack = np.abs(lam * s).max()
    else:
        hard = np.isinf(w)
        infeasible = (s[hard] < -10 * scale[hard]).any()
        room = np.where(hard, 0.0, w - lam)  # λ = w where violated
        slack = max(
            np.abs(lam * s.clip(0.0)).max(),
            np.abs(np.where(hard, lam * s, room * s.clip(None, 0.0))).max(),
        )
        if (lam > w).any():
            return False
    return not (
        not np.isfinite(x).all()
        or infeasible
        or (lam < 0).any()
        or np.abs(stat).max() > 1e-8 * gscale
        or slack > ctol
    )
