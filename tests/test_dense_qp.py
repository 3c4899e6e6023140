"""The dense dual active-set QP against Clarabel on the same problems."""

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions

from drake_ofnmpc.control.dense_qp import _certified, solve_dense_qp


def clarabel(H, q, C, b):
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(q.size)
    prog.AddQuadraticCost(H, q, x, is_convex=True)
    prog.AddLinearConstraint(C, b, np.full(b.size, np.inf), x)
    opts = SolverOptions()
    for k in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
        opts.SetOption(ClarabelSolver.id(), k, 1e-12)
    r = ClarabelSolver().Solve(prog, None, opts)
    return r.is_success(), r.GetSolution(x)


def random_qp(rng, n, m, feasible=True):
    A = rng.normal(size=(n, n))
    H = A @ A.T + 0.1 * np.eye(n)
    q = rng.normal(size=n) * 5
    C = rng.normal(size=(m, n))
    if feasible:
        x0 = rng.normal(size=n)
        b = C @ x0 - rng.uniform(0, 1, m)  # x0 strictly feasible
    else:
        b = rng.normal(size=m)
    return H, q, C, b


@pytest.mark.parametrize("seed", range(40))
def test_matches_clarabel_on_random_feasible_qps(seed):
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 25)), int(rng.integers(1, 80))
    H, q, C, b = random_qp(rng, n, m)
    out = solve_dense_qp(H, q, C, b)
    ok, xc = clarabel(H, q, C, b)
    assert ok and out is not None
    x, lam, _ = out
    # Clarabel at tolerances 1e-12; the minimiser of a QP with cond(H) up
    # to ~1e4 is determined to ~cond·1e-12.
    np.testing.assert_allclose(x, xc, rtol=0, atol=1e-7 * (1 + np.abs(xc).max()))
    f = lambda v: 0.5 * v @ H @ v + q @ v  # noqa: E731
    assert f(x) <= f(xc) + 1e-9 * (1 + abs(f(xc)))
    assert (C @ x - b).min() > -1e-8
    np.testing.assert_allclose(
        H @ x + q, C.T @ lam, rtol=0, atol=1e-7 * (1 + np.abs(q).max())
    )


def test_unconstrained_minimiser_when_no_constraint_binds():
    H = np.diag([2.0, 4.0])
    q = np.array([-2.0, -4.0])  # minimiser (1, 1)
    x, lam, it = solve_dense_qp(H, q, np.array([[1.0, 0.0]]), np.array([-5.0]))
    np.testing.assert_allclose(x, [1.0, 1.0], rtol=0, atol=1e-14)
    assert it == 0 and lam[0] == 0


def test_one_active_bound_closed_form():
    # min (x1-1)² + (x2-1)² s.t. x1 + x2 ≤ 1  ->  x = (½, ½), λ = 1 (in the
    # ½x'Hx scaling with H = 2I: ∇ = 2(x − 1) = −λ·(1, 1)).
    H = 2.0 * np.eye(2)
    q = np.array([-2.0, -2.0])
    x, lam, _ = solve_dense_qp(H, q, np.array([[-1.0, -1.0]]), np.array([-1.0]))
    np.testing.assert_allclose(x, [0.5, 0.5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lam, [1.0], rtol=0, atol=1e-12)


def test_infeasible_returns_none():
    H = np.eye(2)
    q = np.zeros(2)
    C = np.array([[1.0, 0.0], [-1.0, 0.0]])
    b = np.array([1.0, 0.0])  # x1 ≥ 1 and x1 ≤ 0
    assert solve_dense_qp(H, q, C, b) is None


def test_indefinite_hessian_returns_none():
    assert (
        solve_dense_qp(np.diag([1.0, -1.0]), np.zeros(2), np.zeros((0, 2)), []) is None
    )


@pytest.mark.parametrize("seed", range(20))
def test_wrong_guesses_give_the_same_solution(seed):
    """A guessed active set a few rows away from the true one (rows
    dropped, others added) is repaired or rejected, never accepted wrong:
    the result equals the solve without a guess and Clarabel's."""
    rng = np.random.default_rng(100 + seed)
    n, m = int(rng.integers(4, 30)), int(rng.integers(10, 80))
    H, q, C, b = random_qp(rng, n, m)
    ref = solve_dense_qp(H, q, C, b)
    ok, xc = clarabel(H, q, C, b)
    assert ok and ref is not None
    active = np.flatnonzero(ref[1] > 0)
    inactive = np.setdiff1d(np.arange(m), active)
    drop = rng.choice(active, size=min(2, active.size), replace=False)
    add = rng.choice(inactive, size=min(2, inactive.size), replace=False)
    for guess in (np.setdiff1d(active, drop), np.union1d(active, add), add):
        out = solve_dense_qp(H, q, C, b, guess=guess)
        assert out is not None
        np.testing.assert_allclose(
            out[0], ref[0], rtol=0, atol=1e-9 * (1 + np.abs(xc).max())
        )
        np.testing.assert_allclose(
            out[0], xc, rtol=0, atol=1e-7 * (1 + np.abs(xc).max())
        )


def clarabel_l1(H, q, C, b, w):
    """minimise ½x'Hx + q'x + Σ_r w_r·max(0, b_r − C_r x) (w_r = ∞: a hard
    row) in slack form, by Clarabel at tolerances 1e-12."""
    soft = np.flatnonzero(np.isfinite(w))
    hard = np.flatnonzero(~np.isfinite(w))
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(q.size)
    s = prog.NewContinuousVariables(soft.size)
    prog.AddQuadraticCost(H, q, x, is_convex=True)
    prog.AddLinearCost(w[soft], 0.0, s)
    if hard.size:
        prog.AddLinearConstraint(C[hard], b[hard], np.full(hard.size, np.inf), x)
    prog.AddLinearConstraint(
        np.hstack([C[soft], np.eye(soft.size)]),
        b[soft],
        np.full(soft.size, np.inf),
        np.concatenate([x, s]),
    )
    prog.AddBoundingBoxConstraint(0.0, np.inf, s)
    opts = SolverOptions()
    for k in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
        opts.SetOption(ClarabelSolver.id(), k, 1e-12)
    r = ClarabelSolver().Solve(prog, None, opts)
    return r.is_success(), r.GetSolution(x)


def l1_qp(rng, n, m):
    """A random QP whose hard rows (a box on x) hold and whose soft rows
    mostly cannot all hold: a point far outside most of them is wanted."""
    H, q, C, b = random_qp(rng, n, m, feasible=False)
    b = b * 3.0
    C = np.vstack([np.eye(n), -np.eye(n), C])
    b = np.concatenate([np.full(2 * n, -2.0), b])
    w = np.concatenate([np.full(2 * n, np.inf), rng.uniform(0.1, 5.0, m)])
    return H, q, C, b, w


def l1_cost(H, q, C, b, w, x):
    soft = np.isfinite(w)
    return 0.5 * x @ H @ x + q @ x + w[soft] @ (b[soft] - C[soft] @ x).clip(0.0)


@pytest.mark.parametrize("seed", range(30))
def test_bounded_multipliers_solve_the_l1_penalty_qp(seed):
    """With multiplier bounds w the solver returns the minimiser of the
    exact-penalty QP (soft rows violated where that is cheaper), equal to
    Clarabel's slack form; its λ is the KKT multiplier: stationarity, 0 ≤ λ
    ≤ w, λ = w on violated rows, λ = 0 on satisfied ones."""
    rng = np.random.default_rng(500 + seed)
    n, m = int(rng.integers(2, 20)), int(rng.integers(10, 60))
    H, q, C, b, w = l1_qp(rng, n, m)
    out = solve_dense_qp(H, q, C, b, upper=w, max_iter=10 * b.size)
    ok, xc = clarabel_l1(H, q, C, b, w)
    assert ok and out is not None
    x, lam, _ = out
    s = C @ x - b
    soft = np.isfinite(w)
    assert (s[soft] < -1e-6).any()  # some soft row is violated at the optimum
    # the minimiser of a QP with cond(H) up to ~1e4 is determined to
    # ~cond·1e-12 by Clarabel at 1e-12 (as for the hard QP above)
    np.testing.assert_allclose(x, xc, rtol=0, atol=1e-6 * (1 + np.abs(xc).max()))
    fx, fc = l1_cost(H, q, C, b, w, x), l1_cost(H, q, C, b, w, xc)
    assert fx <= fc + 1e-10 * (1 + abs(fc))
    np.testing.assert_allclose(
        H @ x + q, C.T @ lam, rtol=0, atol=1e-7 * (1 + np.abs(q).max())
    )
    assert (lam >= 0).all() and (lam[soft] <= w[soft]).all()
    np.testing.assert_allclose(lam[soft & (s < -1e-7)], w[soft & (s < -1e-7)])
    assert (lam[s > 1e-7] == 0).all()


@pytest.mark.parametrize("seed", range(15))
def test_bounded_multipliers_from_wrong_guesses(seed):
    """Guessed active and saturated rows that are wrong (the saturated ones
    swapped for others, rows dropped and added) give the same minimiser as
    the solve without a guess; the hard solver with every w = ∞ is the plain
    solver, step for step."""
    rng = np.random.default_rng(900 + seed)
    n, m = int(rng.integers(3, 15)), int(rng.integers(10, 50))
    H, q, C, b, w = l1_qp(rng, n, m)
    ref = solve_dense_qp(H, q, C, b, upper=w, max_iter=10 * b.size)
    assert ref is not None
    lam = ref[1]
    active = np.flatnonzero((lam > 0) & (lam < w))
    sat = np.flatnonzero(lam >= w)
    others = np.setdiff1d(np.arange(b.size), np.union1d(active, sat))
    soft_others = others[np.isfinite(w[others])]
    for guess, saturated in (
        (active, sat),
        (np.union1d(active, sat), []),
        (active[1:], soft_others[:3]),
        (others[:4], sat),
        (active, others[:3]),  # hard rows guessed saturated: ignored
    ):
        out = solve_dense_qp(
            H, q, C, b, upper=w, guess=guess, saturated=saturated, max_iter=10 * b.size
        )
        assert out is not None
        np.testing.assert_allclose(
            out[0], ref[0], rtol=0, atol=1e-8 * (1 + np.abs(ref[0]).max())
        )
    Hh, qh, Ch, bh = random_qp(rng, n, m)
    plain = solve_dense_qp(Hh, qh, Ch, bh)
    inf = solve_dense_qp(Hh, qh, Ch, bh, upper=np.full(m, np.inf))
    assert plain[2] == inf[2] and np.array_equal(plain[0], inf[0])


def test_a_bounded_multiplier_that_binds_closed_form():
    """min ½(x − 3)² + w·max(0, x − 1) (the row −x ≥ −1): with w = 1 the
    penalty's slope cannot hold x at 1 (the cost's slope there is −2):
    x = 3 − 1 = 2, violated by 1, λ = w = 1; with w = 5 the row holds,
    x = 1, λ = 2 < w."""
    H, q = np.array([[1.0]]), np.array([-3.0])
    C, b = np.array([[-1.0]]), np.array([-1.0])
    x, lam, _ = solve_dense_qp(H, q, C, b, upper=[1.0])
    np.testing.assert_allclose(x, [2.0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(lam, [1.0], rtol=0, atol=1e-14)
    x, lam, _ = solve_dense_qp(H, q, C, b, upper=[5.0])
    np.testing.assert_allclose(x, [1.0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(lam, [2.0], rtol=0, atol=1e-14)


@pytest.mark.parametrize("seed", range(10))
def test_a_stop_that_says_so_before_a_step_ends_the_solve(seed):
    """`stop` is asked once before every dual active-set step: a stop that
    first says yes at the call after the last step the solve needs changes
    nothing (the same point and multipliers, bit for bit); one that says yes
    at that last step's own call gives None, as at the cap."""
    rng = np.random.default_rng(100 + seed)
    H, q, C, b = random_qp(rng, 8, 14)
    free = solve_dense_qp(H, q, C, b)
    assert free is not None
    x, lam, steps = free
    assert steps > 0  # the problem needs dual steps (none is active at x = −H⁻¹q)

    def stop_at(k):
        calls = [0]

        def stop():
            calls[0] += 1
            return calls[0] >= k

        return stop, calls

    late, calls = stop_at(steps + 1)
    same = solve_dense_qp(H, q, C, b, stop=late)
    assert calls[0] == steps
    np.testing.assert_array_equal(same[0], x)
    np.testing.assert_array_equal(same[1], lam)
    early, _ = stop_at(steps)
    assert solve_dense_qp(H, q, C, b, stop=early) is None
    assert solve_dense_qp(H, q, C, b, max_iter=steps - 1) is None  # the cap alike


# ------------------------------------------------------------ the certificate
# What the dense solver returns is accepted only with its KKT certificate
# (docs/theory.md §2): each condition is tested at its documented
# tolerance, 1 % inside and 1 % outside, from an exact KKT point moved so
# that exactly that condition changes.


def _tolerances(H, q, x, s):
    """The certificate's tolerances (docs/theory.md §2): stationarity
    1e-8·g, complementarity 1e-8·g·(1 + ‖s‖∞), g = 1 + ‖q‖∞ + max|H|·(1 +
    ‖x‖∞)."""
    g = 1.0 + np.abs(q).max() + np.abs(H).max() * (1.0 + np.abs(x).max())
    return 1e-8 * g, 1e-8 * g * (1.0 + np.abs(s).max())


def _kkt_point(seed, soft=False):
    rng = np.random.default_rng(2000 + seed)
    if soft:
        H, q, C, b, w = l1_qp(rng, 6, 20)
        x, lam, _ = solve_dense_qp(H, q, C, b, upper=w, max_iter=200)
    else:
        H, q, C, b = random_qp(rng, 6, 20)
        w = None
        x, lam, _ = solve_dense_qp(H, q, C, b)
    scale = 1e-9 * (1.0 + np.abs(b))  # solve_dense_qp's tol, relative
    return H, q, C, b, w, x, lam, scale


@pytest.mark.parametrize("seed", range(5))
def test_the_certificate_accepts_a_kkt_point_and_each_condition_has_its_edge(seed):
    H, q, C, b, w, x, lam, scale = _kkt_point(seed)
    assert _certified(H, q, C, b, x, lam, scale, w)
    s = C @ x - b
    assert not _certified(H, q, C, b, x * np.nan, lam, scale, w)
    # stationarity: q moved along e_0 by k times the tolerance
    for k, ok in ((0.99, True), (1.01, False)):
        q2 = q.copy()
        for _ in range(3):  # (the tolerance depends on ‖q‖∞ itself)
            q2[0] = q[0] + k * _tolerances(H, q2, x, s)[0]
        assert _certified(H, q2, C, b, x, lam, scale, w) is ok, k
    # complementarity: a satisfied row given a multiplier ε (q moved so
    # that stationarity still holds exactly)
    r = int(np.argmax(s))
    assert s[r] > 1e-3 and lam[r] == 0.0
    comp = _tolerances(H, q, x, s)[1]
    for k, ok in ((0.99, True), (1.01, False)):
        eps = k * comp / s[r]
        lam2 = lam.copy()
        lam2[r] = eps
        q2 = q + eps * C[r]
        comp2 = _tolerances(H, q2, x, s)[1]  # (‖q‖∞ moved a little)
        lam2[r] = k * comp2 / s[r]
        q2 = q + lam2[r] * C[r]
        assert _certified(H, q2, C, b, x, lam2, scale, w) is ok, k
    # a negative multiplier on an active row (where complementarity holds
    # whatever λ is), however small against 1: stationarity kept by q
    a = int(np.argmax(lam))
    assert lam[a] > 1e-6 and abs(s[a]) <= scale[a]
    lam2 = lam.copy()
    lam2[a] = -0.5
    q2 = q - (lam[a] + 0.5) * C[a]
    assert not _certified(H, q2, C, b, x, lam2, scale, w)
    lam2[a] = 0.0  # (the same with λ = 0 is a KKT point of that QP)
    assert _certified(H, q - lam[a] * C[a], C, b, x, lam2, scale, w)
    # feasibility: a satisfied row's bound moved until the row is violated
    # by k times 10·tol·(1 + |b_r|)
    for k, ok in ((0.99, True), (1.01, False)):
        b2 = b.copy()
        cx = C[r] @ x
        for _ in range(50):  # b_r = C_r x + 10k·tol·(1 + |b_r|)
            b2[r] = cx + 10 * k * 1e-9 * (1.0 + abs(b2[r]))
        scale2 = 1e-9 * (1.0 + np.abs(b2))
        assert _certified(H, q, C, b2, x, lam, scale2, w) is ok, k


@pytest.mark.parametrize("seed", range(5))
def test_the_soft_certificate_bounds_the_multipliers_and_prices_violations(seed):
    """With multiplier bounds: λ above its bound is refused; a violated soft
    row must carry λ = w, to the complementarity tolerance on (w − λ)·|s|;
    a violated soft row is no infeasibility, a violated hard row is."""
    H, q, C, b, w, x, lam, scale = _kkt_point(seed, soft=True)
    assert _certified(H, q, C, b, x, lam, scale, w)
    s = C @ x - b
    soft = np.isfinite(w)
    violated = np.flatnonzero(soft & (s < -1e-6))
    assert violated.size, "the problem needs a violated soft row"
    r = int(violated[0])
    assert lam[r] == pytest.approx(w[r], rel=1e-12)
    comp = _tolerances(H, q, x, s)[1]
    for k, ok in ((0.99, True), (1.01, False)):
        lam2 = lam.copy()
        lam2[r] = w[r] - k * comp / -s[r]
        q2 = q - (w[r] - lam2[r]) * C[r]
        comp2 = _tolerances(H, q2, x, s)[1]
        lam2[r] = w[r] - k * comp2 / -s[r]
        q2 = q - (w[r] - lam2[r]) * C[r]
        assert _certified(H, q2, C, b, x, lam2, scale, w) is ok, k
    lam2 = lam.copy()
    lam2[r] = w[r] * (1 + 1e-12) + 1e-300
    q2 = q + (lam2[r] - lam[r]) * C[r]
    assert not _certified(H, q2, C, b, x, lam2, scale, w)
    hard_w = w.copy()
    hard_w[r] = np.inf  # the same point, the row made hard: infeasible
    assert not _certified(H, q, C, b, x, lam, scale, hard_w)
    # a hard row, satisfied, moved until it is violated by k times
    # 10·tol·(1 + |b_h|)
    hard = np.flatnonzero(~soft & (s > 1e-3))
    assert hard.size, "the problem needs a satisfied hard row"
    h = int(hard[0])
    assert lam[h] == 0.0
    for k, ok in ((0.99, True), (1.01, False)):
        b2 = b.copy()
        for _ in range(50):
            b2[h] = C[h] @ x + 10 * k * 1e-9 * (1.0 + abs(b2[h]))
        scale2 = 1e-9 * (1.0 + np.abs(b2))
        assert _certified(H, q, C, b2, x, lam, scale2, w) is ok, k


@pytest.mark.parametrize("seed", range(5))
def test_the_feasibility_tolerance_is_relative_to_the_bound(seed):
    """The same QP with its constraints written around a point 1e7 away
    (x = y + c, every b_r then ~1e7 in size): the solution moves by c and
    is still certified. The certificate's feasibility test is relative,
    1e-9·(1 + |b_r|) (docs/theory.md §2); held to an absolute 1e-9, the
    round-off of C_r x − b_r at that size (~1e-9) would refuse it."""
    rng = np.random.default_rng(3000 + seed)
    H, q, C, b = random_qp(rng, 6, 20)
    x, lam, _ = solve_dense_qp(H, q, C, b)
    c = np.full(q.size, 1e7)
    # minimise ½(x−c)'H(x−c) + q'(x−c) s.t. C(x−c) ≥ b, i.e. C x ≥ b + Cc
    far = solve_dense_qp(H, q - H @ c, C, b + C @ c)
    assert far is not None
    np.testing.assert_allclose(far[0] - c, x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(far[1], lam, rtol=0, atol=1e-6 * (1 + np.abs(lam).max()))
