import numpy as np
import pytest

from drake_ofnmpc import ManipulatorParams
from drake_ofnmpc.control.terminal import (
    compute_terminal_ingredients,
    decrease_condition_ratio,
)
from drake_ofnmpc.models.interface import PredictionModel

MODEL = PredictionModel.for_manipulator(ManipulatorParams())


def ingredients(Q=None, R=None):
    Q = np.eye(4) if Q is None else Q
    R = [[1.0]] if R is None else R
    return compute_terminal_ingredients(MODEL, Q, R, 20.0, [1.5] * 4, 0.5)


def test_lyapunov_equation_and_kappa():
    ti = ingredients()
    AK = ti.A - ti.B @ ti.K
    Qs = np.eye(4) + ti.K.T @ ti.K
    M = AK + ti.kappa * np.eye(4)
    res = M.T @ ti.P + ti.P @ M + Qs
    assert np.abs(res).max() / np.abs(Qs).max() < 1e-9
    assert 0 < ti.kappa < -np.max(np.linalg.eigvals(AK).real)
    assert np.all(np.linalg.eigvalsh(ti.P) > 0)


def test_alpha_sdp_matches_closed_form_and_bounds_hold_on_boundary():
    for Q, R in ((np.eye(4), [[1.0]]), (8 * np.eye(4), [[0.35]])):
        ti = ingredients(Q, R)
        Pinv = np.linalg.inv(ti.P)
        closed = min(
            [20.0**2 / float((ti.K @ Pinv @ ti.K.T)[0, 0])]
            + [1.5**2 / Pinv[j, j] for j in range(4)]
        )
        np.testing.assert_allclose(ti.alpha_linear, closed, rtol=1e-6)
        # Samples of the boundary of Ω_α: u = −KX within |u| ≤ 20, |X| ≤ 1.5,
        # and the bound is attained (α is the largest such level).
        rng = np.random.default_rng(2)
        W = rng.normal(size=(20000, 4))
        W /= np.linalg.norm(W, axis=1, keepdims=True)
        L = np.linalg.cholesky(ti.P)
        X = np.sqrt(ti.alpha) * np.linalg.solve(L.T, W.T).T
        np.testing.assert_allclose(
            np.einsum("ij,jk,ik->i", X, ti.P, X), ti.alpha, rtol=1e-9
        )
        u = X @ ti.K.T
        assert np.all(np.abs(u) <= 20.0 + 1e-9)
        assert np.all(np.abs(X) <= 1.5 + 1e-9)


def test_decrease_condition_on_samples_of_omega():
    ti = ingredients()
    rng = np.random.default_rng(3)
    W = rng.normal(size=(5000, 4))
    W /= np.linalg.norm(W, axis=1, keepdims=True)
    L = np.linalg.cholesky(ti.P)
    X = (
        np.sqrt(ti.alpha * rng.uniform(0, 1, size=(5000, 1)))
        * np.linalg.solve(L.T, W.T).T
    )
    AK = ti.A - ti.B @ ti.K
    # d/dt X'PX ≤ −X'(Q + K'RK)X with the nonlinear f, directly:
    Qs = np.eye(4) + ti.K.T @ ti.K
    for x in X[:2000]:
        f = MODEL.f(x, -ti.K @ x)
        assert 2 * x @ ti.P @ f <= -x @ Qs @ x + 1e-12
    r = decrease_condition_ratio(MODEL.f, ti.K, ti.P, AK, X)
    assert np.all(r <= ti.kappa)


def test_sampled_alpha_not_below_rigorous_bound():
    """For this plant φ only has −(Mgl/J_l)(sin z1 − z1) in the z2 row, and
    |sin z1 − z1| ≤ |z1|³/6 gives the certified bound
    X'Pφ ≤ C (X'PX)² with C = √P22·(Mgl/J_l)/6·((P⁻¹)11)^{3/2}."""
    ti = ingredients()
    Pinv = np.linalg.inv(ti.P)
    C = np.sqrt(ti.P[1, 1]) * 9.8 / 6 * Pinv[0, 0] ** 1.5
    certified = ti.kappa / C
    assert ti.alpha_nonlinear >= min(certified, ti.alpha_linear) * 0.99


def test_an_unstabilisable_model_gets_an_error_naming_the_cause():
    """x1' = x1 (unstable, no input), x2' = u: the Hautus test names the mode
    at λ = 1 instead of the Riccati solver's bare failure."""
    from drake_ofnmpc import PredictionModel

    m = PredictionModel(n=2, m=1, dynamics=lambda X, u: np.array([X[0], u[0]]))
    with pytest.raises(
        ValueError, match=r"not stabilisable: no input reaches its mode\(s\) at λ = 1"
    ):
        compute_terminal_ingredients(m, np.eye(2), [[1.0]], 1.0)
    stable = PredictionModel(n=2, m=1, dynamics=lambda X, u: np.array([-X[0], u[0]]))
    t = compute_terminal_ingredients(stable, np.eye(2), [[1.0]], 1.0)
    assert t.alpha > 0  # an unreachable but stable mode is fine


def test_a_badly_scaled_input_bound_still_gives_ingredients():
    """|u| ≤ 1e6 on x'' = u + 3(sinh x − x): α_lin ≈ 1.2e12 is exact in
    closed form (an SDP for it failed numerically at this scale), and the
    certified level is the same as at |u| ≤ 1e3, where the decrease
    condition binds, not the input bound (to the bisection's 1 %)."""
    from drake_ofnmpc import SystemModel
    from drake_ofnmpc.control import certificate as C

    sm = SystemModel(
        lambda X, u: np.array([X[1], u[0] + 3.0 * (np.sinh(X[0]) - X[0])]), 2, 1
    )
    pm = sm.prediction_model()
    vast = compute_terminal_ingredients(pm, np.eye(2), [[1.0]], 1e6)
    modest = compute_terminal_ingredients(pm, np.eye(2), [[1.0]], 1e3)
    # (L) scales with the bound's square: α_lin ∝ d²
    assert vast.alpha_linear == pytest.approx(modest.alpha_linear * 1e6, rel=1e-12)
    assert vast.certificate.binding == "decrease condition"
    assert vast.alpha == pytest.approx(modest.alpha, rel=2 * C.REL_TOL)
