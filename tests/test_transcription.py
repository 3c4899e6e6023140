import numpy as np
import pytest
from ocps import ipopt, make_ocp
from pydrake.math import DiscreteAlgebraicRiccatiEquation
from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator

from drake_ofnmpc import ManipulatorParams
from drake_ofnmpc.control.prediction import rk4_batch, rk4_step
from drake_ofnmpc.control.sqp import SqpSolver
from drake_ofnmpc.control.transcription import TerminalSet
from drake_ofnmpc.models.interface import PredictionModel

MODEL = PredictionModel.for_manipulator(ManipulatorParams())


def fine_rollout(x0, U, h, steps=4000):
    X = [np.asarray(x0, float)]
    for u in U:
        X.append(rk4_step(MODEL.f, X[-1], np.atleast_1d(u), h, steps))
    return np.array(X)


def test_prediction_converges_at_fourth_order_in_substeps():
    rng = np.random.default_rng(0)
    U = rng.uniform(-20, 20, size=(20, 1))
    x0 = np.array([0.9, 0.0, 0.9, 0.0])
    ref = fine_rollout(x0, U, 0.01)
    errs = []
    for M in (1, 2, 4, 8):
        ocp = make_ocp(MODEL, np.eye(4), [[1]], 0.2, 20, 20, substeps=M)
        errs.append(np.abs(ocp.predict(x0, U) - ref).max())
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert errs[0] < 1e-5  # M = 1 (the default) is already accurate here
    assert np.all(ratios > 12) and np.all(ratios < 20)  # 2^4 = 16


@pytest.mark.parametrize(
    "h, substeps, atol_x, atol_u",
    [
        (0.01, 2, 1e-8, 2e-9),  # measured 2.7e-10 and 1.4e-10
        # a long step, where each stage's own Jacobian matters (one taken for
        # another is off by 5e-3 there): measured 1.1e-9 and 8.4e-10
        (0.1, 1, 1e-7, 1e-7),
    ],
)
def test_rk4_jacobians_match_finite_differences(h, substeps, atol_x, atol_u):
    rng = np.random.default_rng(1)
    X = rng.uniform(-1.5, 1.5, size=(5, 4))
    U = rng.uniform(-20, 20, size=(5, 1))
    _, Fx, Fu = rk4_batch(MODEL, X, U, h, substeps, jac=True)
    eps = 1e-6
    for j in range(4):
        d = np.zeros(4)
        d[j] = eps
        fd = rk4_batch(MODEL, X + d, U, h, substeps) - rk4_batch(
            MODEL, X - d, U, h, substeps
        )
        np.testing.assert_allclose(Fx[:, :, j], fd / (2 * eps), rtol=0, atol=atol_x)
    fd = rk4_batch(MODEL, X, U + eps, h, substeps) - rk4_batch(
        MODEL, X, U - eps, h, substeps
    )
    np.testing.assert_allclose(Fu[:, :, 0], fd / (2 * eps), rtol=0, atol=atol_u)


def linear_model(A, B):
    return PredictionModel(
        n=4,
        m=1,
        dynamics=lambda X, u: A @ X + B @ u,
        jacobians=lambda X, u: (A, B),
    )


@pytest.mark.parametrize("solver", ["sqp", "ipopt"])
def test_lqr_oracle(solver):
    """Linear model, terminal penalty = cost-to-go of the same discrete
    problem, inactive constraints: u_0 = −K_d x0."""
    p = ManipulatorParams()
    A, B = MODEL.jac(np.zeros(4), np.zeros(1))
    lin = linear_model(A, B)
    h, N = 0.01, 20
    Q, R = np.eye(4), np.array([[1.0]])
    # The RK4 step of a linear model is x+ = Ad x + Bd u exactly.
    _, Fx, Fu = rk4_batch(lin, np.zeros((1, 4)), np.zeros((1, 1)), h, 1, jac=True)
    Ad, Bd = Fx[0], Fu[0]
    # Trapezoid cost = h Σ x_k'Qx_k (k = 1..N−1) + h/2 (x_0'Qx_0 + x_N'Qx_N) + h Σ u'Ru,
    # so with terminal weight S − h/2 Q (S the DARE solution for hQ, hR) it
    # equals the infinite-horizon discrete LQR cost (up to a constant).
    S = DiscreteAlgebraicRiccatiEquation(Ad, Bd, h * Q, h * R)
    K = np.linalg.solve(h * R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
    Kd, _ = DiscreteTimeLinearQuadraticRegulator(Ad, Bd, h * Q, h * R)
    np.testing.assert_allclose(K, Kd, rtol=1e-9)
    ocp = make_ocp(
        lin,
        Q,
        R,
        h * N,
        N,
        u_max=1e6,
        x_max=None,
        terminal=TerminalSet(),
        terminal_penalty=S - 0.5 * h * Q,
        soft=False,
    )
    del p
    for x0 in ([0.05, 0.0, 0.05, 0.0], [-0.02, 0.1, 0.03, -0.2]):
        x0 = np.array(x0)
        if solver == "sqp":
            res = SqpSolver(ocp).solve(x0, None, 5)
        else:
            res = ipopt(ocp).solve(x0)
        assert res.success
        np.testing.assert_allclose(res.U[0], -K @ x0, rtol=0, atol=1e-4)
        # The optimal cost is the quadratic form of the value function.
        V = x0 @ S @ x0 + 0.5 * h * x0 @ Q @ x0 - h * x0 @ Q @ x0
        np.testing.assert_allclose(res.cost, V, rtol=1e-5, atol=1e-9)


def test_soft_constraints_report_hard_feasibility():
    box = TerminalSet("box", box=np.array([0.5, 1.0, 0.5, 1.0]))
    ocp = make_ocp(MODEL, np.eye(4), [[1]], 0.2, 20, 20, [1.5] * 4, box)
    sqp = SqpSolver(ocp)
    far = sqp.solve(np.array([0.9, 0.0, 0.9, 0.0]), None, 50)
    assert far.success and not far.hard_feasible and far.max_slack > 0.1
    near = sqp.solve(np.array([0.3, 0.0, 0.3, 0.0]), None, 50)
    assert near.success and near.hard_feasible
    # Where the hard problem is feasible the soft solution is the hard one.
    hard = make_ocp(
        MODEL,
        np.eye(4),
        [[1]],
        0.2,
        20,
        20,
        [1.5] * 4,
        box,
        soft=False,
    )
    hres = SqpSolver(hard).solve(np.array([0.3, 0.0, 0.3, 0.0]), None, 50)
    np.testing.assert_allclose(near.U, hres.U, rtol=0, atol=1e-5)
    assert np.all(np.abs(near.X[1:]) <= np.array([1.5] * 4) + 1e-6)
    assert np.all(np.abs(near.X[-1]) <= box.box + 1e-6)


@pytest.mark.parametrize("substeps", [1, 3])
def test_rk4_of_a_linear_model_is_its_taylor_polynomial(substeps):
    """For X' = AX + Bu, one classical RK4 step of length τ is exactly
    X+ = T(τA) X + τ·(I + τA/2 + (τA)²/6 + (τA)³/24) B u with T the
    fourth-order Taylor polynomial of exp; M substeps compose it. Both the
    step and its Jacobians (Fx = Φ, Fu = Γ) against that closed form, for
    n = 3 states and m = 2 inputs, to round-off (measured ≤ 4.4e-16; bound
    1e-13)."""
    rng = np.random.default_rng(7)
    n, m, h = 3, 2, 0.05
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    model = PredictionModel(
        n=n, m=m, dynamics=lambda X, u: A @ X + B @ u, jacobians=lambda X, u: (A, B)
    )
    tau = h / substeps
    I, Ta = np.eye(n), tau * A
    T = I + Ta + Ta @ Ta / 2 + Ta @ Ta @ Ta / 6 + Ta @ Ta @ Ta @ Ta / 24
    G1 = tau * (I + Ta / 2 + Ta @ Ta / 6 + Ta @ Ta @ Ta / 24) @ B
    Phi = np.linalg.matrix_power(T, substeps)
    Gam = sum(np.linalg.matrix_power(T, j) for j in range(substeps)) @ G1
    X = rng.normal(size=(4, n))
    U = rng.normal(size=(4, m))
    want = X @ Phi.T + U @ Gam.T
    np.testing.assert_allclose(
        rk4_batch(model, X, U, h, substeps), want, rtol=0, atol=1e-13
    )
    if substeps == 1:  # the default
        np.testing.assert_allclose(rk4_batch(model, X, U, h), want, rtol=0, atol=1e-13)
        np.testing.assert_allclose(
            rk4_step(model.f, X[0], U[0], h), want[0], rtol=0, atol=1e-13
        )
    for i in range(4):
        np.testing.assert_allclose(
            rk4_step(model.f, X[i], U[i], h, substeps), want[i], rtol=0, atol=1e-13
        )
    Xp, Fx, Fu = rk4_batch(model, X, U, h, substeps, jac=True)
    np.testing.assert_allclose(Xp, want, rtol=0, atol=1e-13)
    for i in range(4):
        np.testing.assert_allclose(Fx[i], Phi, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Fu[i], Gam, rtol=0, atol=1e-13)
