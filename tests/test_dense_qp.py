"""The dense dual active-set QP against Clarabel on the same problems."""

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions

from drake_ofnmpc.control.dense_qp import solve_dense_qp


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
    np.testing.assert_allclose(x, xc, atol=1e-7 * (1 + np.abs(xc).max()))
    f = lambda v: 0.5 * v @ H @ v + q @ v  # noqa: E731
    assert f(x) <= f(xc) + 1e-9 * (1 + abs(f(xc)))
    assert (C @ x - b).min() > -1e-8
    np.testing.assert_allclose(H @ x + q, C.T @ lam, atol=1e-7 * (1 + np.abs(q).max()))


def test_unconstrained_minimiser_when_no_constraint_binds():
    H = np.diag([2.0, 4.0])
    q = np.array([-2.0, -4.0])  # minimiser (1, 1)
    x, lam, it = solve_dense_qp(H, q, np.array([[1.0, 0.0]]), np.array([-5.0]))
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-14)
    assert it == 0 and lam[0] == 0


def test_one_active_bound_closed_form():
    # min (x1-1)² + (x2-1)² s.t. x1 + x2 ≤ 1  ->  x = (½, ½), λ = 1 (in the
    # ½x'Hx scaling with H = 2I: ∇ = 2(x − 1) = −λ·(1, 1)).
    H = 2.0 * np.eye(2)
    q = np.array([-2.0, -2.0])
    x, lam, _ = solve_dense_qp(H, q, np.array([[-1.0, -1.0]]), np.array([-1.0]))
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-12)
    np.testing.assert_allclose(lam, [1.0], atol=1e-12)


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
        np.testing.assert_allclose(out[0], ref[0], atol=1e-9 * (1 + np.abs(xc).max()))
        np.testing.assert_allclose(out[0], xc, atol=1e-7 * (1 + np.abs(xc).max()))
