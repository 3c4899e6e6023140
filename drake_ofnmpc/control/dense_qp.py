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
):
    """(x, λ, iterations) with Hx + q = C'λ, λ ≥ 0, Cx ≥ b, λ'(Cx − b) = 0,
    or None (infeasible, iteration cap, or KKT check failed).

    tol: primal feasibility tolerance, relative to 1 + |b_i|.
    guess: row indices expected active (e.g. the previous solve's): the
    equality-constrained QP on them is solved first and repaired by
    primal-dual active-set steps (`_warm_active_set`); its point is
    returned, with iterations = 0, if it passes the KKT certificate;
    otherwise, or without a guess, the dual active-set iteration runs from
    the unconstrained minimiser. Either way the result carries the same
    certificate.
    Hinv: H⁻¹ when the caller has it (H is then taken as positive
    definite); else it is formed here from a Cholesky factor, whose failure
    returns None."""
    H = np.asarray(H, float)
    q = np.asarray(q, float)
    C = np.asarray(C, float).reshape(-1, q.size)
    b = np.asarray(b, float).reshape(-1)
    if Hinv is None:
        try:
            Linv = np.linalg.inv(np.linalg.cholesky(H))
        except np.linalg.LinAlgError:
            return None
        Hinv = Linv.T @ Linv
    scale = tol * (1.0 + np.abs(b))
    if guess is not None and len(guess):
        out = _warm_active_set(H, q, C, b, Hinv, list(guess), scale)
        if out is not None:
            return out[0], out[1], 0
    x = -Hinv @ q
    active: list[int] = []
    u = np.zeros(0)
    cap = max_iter if max_iter is not None else 3 * b.size + 10
    it = 0
    while it < cap:
        s = C @ x - b
        p = int(np.argmin(s / scale)) if b.size else 0
        if not b.size or s[p] >= -scale[p]:
            break
        n_p = C[p]
        u_p = 0.0
        while it < cap:
            it += 1
            if active:
                Nmat = C[active].T
                HiN = Hinv @ Nmat
                try:
                    Nstar = np.linalg.solve(Nmat.T @ HiN, HiN.T)
                except np.linalg.LinAlgError:
                    return None
                r = Nstar @ n_p
                z = Hinv @ n_p - HiN @ r
            else:
                r = np.zeros(0)
                z = Hinv @ n_p
            # partial step: the largest that keeps the multipliers ≥ 0
            t1, k = np.inf, -1
            pos = np.flatnonzero(r > 1e-12) if r.size else r
            if pos.size:
                ratios = u[pos] / r[pos]
                j = int(np.argmin(ratios))
                t1, k = float(ratios[j]), int(pos[j])
            zn = float(z @ n_p)
            violation = float(b[p] - n_p @ x)
            t2 = violation / zn if zn > 1e-14 * (1.0 + n_p @ n_p) else np.inf
            t = min(t1, t2)
            if not np.isfinite(t):
                return None  # infeasible
            if np.isfinite(t2):
                x = x + t * z
            u = u - t * r
            u_p += t
            if t2 <= t1:
                active.append(p)
                u = np.append(u, u_p)
                break
            del active[k]
            u = np.delete(u, k)
        else:
            return None
    else:
        return None
    lam = np.zeros(b.size)
    lam[active] = u
    if not _certified(H, q, C, b, x, lam, scale):
        return None
    return x, lam, it


def _warm_active_set(H, q, C, b, Hinv, rows, scale, repairs: int = 12):
    """From a guessed active set, primal-dual active-set repairs (Bergounioux,
    Ito & Kunisch's strategy: keep the rows with positive multipliers, add
    the violated ones, re-solve the equality QP) until the set stops
    changing and the point passes the KKT certificate; (x, λ) or None. The
    guess of the previous sample is usually a row or two away, where the
    dual active-set iteration from the unconstrained minimiser would add
    every active row again."""
    rows = sorted(set(int(r) for r in rows))
    for _ in range(repairs):
        N = C[rows].T
        HiN = Hinv @ N
        try:
            lam_a = np.linalg.solve(N.T @ HiN, b[rows] + HiN.T @ q)
        except np.linalg.LinAlgError:
            return None
        x = HiN @ lam_a - Hinv @ q
        lam = np.zeros(b.size)
        lam[rows] = lam_a
        s = C @ x - b
        keep = [r for r, v in zip(rows, lam_a) if v > 0.0]
        add = np.flatnonzero(s < -scale)
        new = sorted(set(keep) | set(int(i) for i in add))
        if new == rows:
            return (x, lam) if _certified(H, q, C, b, x, lam, scale) else None
        if not new:
            return None
        rows = new
    return None


def _certified(H, q, C, b, x, lam, scale) -> bool:
    """The certificate: every KKT condition, checked at (x, λ)."""
    s = C @ x - b
    grad = H @ x + q
    stat = grad - C.T @ lam
    gscale = 1.0 + np.abs(q).max() + np.abs(H).max() * (1.0 + np.abs(x).max())
    return not (
        not np.isfinite(x).all()
        or (s < -10 * scale).any()
        or (lam < 0).any()
        or np.abs(stat).max() > 1e-8 * gscale
        or np.abs(lam * s).max() > 1e-8 * gscale * (1.0 + np.abs(s).max())
    )
