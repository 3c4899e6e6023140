"""The two-link flexible-joint arm (m = 2) through every block
(docs/theory.md §9): the model against Drake's MultibodyPlant and an
energy balance, the m-channel observer, the NMPC near the origin against a
finite-horizon discrete Riccati recursion, the two-input condensed QP
against Clarabel, and the closed loops (slow) against scipy."""

import dataclasses
import math

import numpy as np
import pytest
from budget import unlimited
from reference import reference_closed_loop_model, two_link_plant
from scipy.integrate import solve_ivp

from drake_ofnmpc import ControllerConfig, NmpcController, load_scenario, simulate
from drake_ofnmpc.estimation.observer import (
    ExtendedHighGainObserver,
    NormalForm,
    SymbolicExtendedHighGainObserver,
    designed_eigenvalues,
    manipulator_normal_form,
)
from drake_ofnmpc.models.interface import SystemModel
from drake_ofnmpc.models.two_link import (
    TwoLinkParams,
    bias_term,
    gravity_torque,
    mass_matrix,
    mechanical_energy,
    multibody_links,
    two_link_dynamics,
    two_link_model,
)
from drake_ofnmpc.studies.analysis import error_vs_reference
from drake_ofnmpc.systems.diagrams import (
    build_closed_loop,
    simulate_state_feedback_twin,
)
from drake_ofnmpc.systems.scenario import ObserverConfig

OTHER = TwoLinkParams(
    m1=1.3, m2=0.7, l1=0.8, l2=0.9, lc1=0.3, lc2=0.6, I1=0.05, I2=0.02, g0=9.81
)


# ------------------------------------------------------------------ model
@pytest.mark.parametrize("params", [TwoLinkParams(), OTHER], ids=["spec", "other"])
def test_rigid_links_match_multibody_plant(params):
    """M(q), the bias term c(q, q') and g(q) against Drake's MultibodyPlant
    of the package's SDF (CalcMassMatrix, CalcBiasTerm,
    −CalcGravityGeneralizedForces) at random states: to round-off (measured
    3.6e-15; bound 1e-12 with entries up to ~50)."""
    plant, ctx = multibody_links(params)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        np.testing.assert_allclose(
            plant.CalcMassMatrix(ctx), mass_matrix(q, params), rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            plant.CalcBiasTerm(ctx), bias_term(q, v, params), rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            -plant.CalcGravityGeneralizedForces(ctx),
            gravity_torque(q, params),
            rtol=0,
            atol=1e-12,
        )


def test_dynamics_match_the_tests_own_equations():
    """`two_link_dynamics` against tests/reference.py's independent
    Lagrangian (numpy.linalg.solve for q''): to round-off (measured 9e-13
    on entries up to ~1e3)."""
    rng = np.random.default_rng(1)
    p = TwoLinkParams()
    for _ in range(20):
        X, u = rng.uniform(-2, 2, 8), rng.uniform(-20, 20, 2)
        np.testing.assert_allclose(
            two_link_dynamics(X, u, p),
            two_link_plant(0.0, X, u),
            rtol=1e-12,
            atol=1e-10,
        )


def test_power_balance_along_trajectories():
    """Energy: d/dt E = θ'ᵀu, so E(T) − E(0) = ∫ θ'ᵀu dt along a fine
    integration (DOP853, rtol 1e-12) under a constant input; and E is
    conserved with u = 0. A wrong Coriolis term breaks both (measured
    8.9e-13 and 1.7e-12 relative; bound 1e-10)."""
    p = TwoLinkParams()
    X0 = np.array([0.7, -0.4, 0.5, -1.0, 0.2, 0.3, 0.0, 1.0])
    for u in (np.zeros(2), np.array([3.0, -2.0])):

        def rhs(t, Y, u=u):
            X = Y[:8]
            return [*two_link_dynamics(X, u, p), X[6] * u[0] + X[7] * u[1]]

        sol = solve_ivp(
            rhs, (0, 2.0), [*X0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12
        )
        E0, E1 = mechanical_energy(X0, p), mechanical_energy(sol.y[:8, -1], p)
        work = sol.y[8, -1]
        assert abs(E1 - E0 - work) < 1e-10 * max(1.0, abs(E0))


def test_normal_form_reproduces_f():
    """The derived normal form (m = 2, r = 2): C_σ = J⁻¹K (physics), and
    (z2, φ(z, x), x2, C_σ z1 + a(x, u)) rebuilds f at random points."""
    p = OTHER
    model = two_link_model(p)
    nf = model.normal_form()
    assert (nf.m, nf.r) == (2, 2)
    np.testing.assert_allclose(nf.C, np.diag([p.k1 / p.J1, p.k2 / p.J2]), rtol=1e-14)
    rng = np.random.default_rng(2)
    for _ in range(10):
        X, u = rng.uniform(-1.5, 1.5, 8), rng.uniform(-20, 20, 2)
        z, x = X[:4], X[4:]
        rebuilt = np.concatenate(
            [X[2:4], nf.phi(z, x), X[6:8], nf.C @ X[0:2] + nf.a(x, u)]
        )
        np.testing.assert_allclose(
            rebuilt, two_link_dynamics(X, u, p), rtol=0, atol=1e-10
        )


def test_bad_parameters_refused_with_named_errors():
    with pytest.raises(ValueError, match=r"TwoLinkParams.k1 = -1"):
        TwoLinkParams(k1=-1.0)
    with pytest.raises(ValueError, match="TwoLinkParams.J2 = 0"):
        TwoLinkParams(J2=0.0)
    # no inertia about joint 1 nor about link 2's centre: M(q) singular at q2 = 0
    with pytest.raises(ValueError, match="mass matrix M\\(q\\) is singular at q2 = 0"):
        TwoLinkParams(m1=0.0, I1=0.0, I2=0.0)
    with pytest.raises(ValueError, match="TwoLinkParams.g0 = nan"):
        TwoLinkParams(g0=math.nan)


# --------------------------------------------------------------- observer
def _doubled_manipulator():
    """Two independent single-link manipulators as one m = 2 model, states
    in block order (z1, z2, x1, x2 each of 2)."""
    from drake_ofnmpc import ManipulatorParams, manipulator_dynamics

    p = ManipulatorParams()
    perm = [0, 4, 1, 5, 2, 6, 3, 7]  # block order ← (copy 1, copy 2)

    def f(X, u):
        X = np.asarray(X, dtype=object)
        a = manipulator_dynamics([X[0], X[2], X[4], X[6]], u[0], p)
        b = manipulator_dynamics([X[1], X[3], X[5], X[7]], u[1], p)
        return np.concatenate([a, b])[perm]

    return SystemModel(f, 8, 2, output=lambda X: [X[4], X[5]], name="two_copies"), p


def test_m1_through_the_mimo_paths_gives_the_single_link():
    """An m = 2 model made of two decoupled single links: the m-channel
    observer's derivatives, Jacobians and error eigenvalues are those of
    the single-link observer, channel by channel (to round-off)."""
    model, p = _doubled_manipulator()
    cfg1 = ObserverConfig()
    cfg2 = ObserverConfig(initial_estimate=[0.0] * 10)
    one = ExtendedHighGainObserver(manipulator_normal_form(p), cfg1)
    two = ExtendedHighGainObserver(model.normal_form(), cfg2)
    rng = np.random.default_rng(3)
    for _ in range(10):
        w1, w2 = rng.uniform(-1, 1, 5), rng.uniform(-1, 1, 5)
        w2[4] = 90.0  # σ̂ saturated on one channel
        u, y = rng.uniform(-20, 20, 2), rng.uniform(-1, 1, 2)
        w = np.ravel(np.column_stack([w1, w2]))  # block order
        d = two.derivatives(w, u, y)
        d1 = one.derivatives(w1, u[:1], y[:1])
        d2 = one.derivatives(w2, u[1:], y[1:])
        np.testing.assert_allclose(d[0::2], d1, rtol=1e-13, atol=1e-9)
        np.testing.assert_allclose(d[1::2], d2, rtol=1e-13, atol=1e-9)
        J = two.jacobians(w, u, y)[0]
        np.testing.assert_allclose(J[0::2, 0::2], one.jacobians(w1, u[:1], y[:1])[0])
        np.testing.assert_allclose(J[0::2, 1::2], 0.0)  # decoupled channels
    ev1 = np.sort_complex(one.error_eigenvalues())
    ev2 = np.sort_complex(two.error_eigenvalues())
    np.testing.assert_allclose(ev2, np.sort_complex(np.repeat(ev1, 2)), rtol=1e-9)


def test_channel_eigenvalues_against_drake_linearize():
    """The two-link observer's error dynamics at the origin: Drake's
    Linearize of the generated observer (AutoDiff through the symbolic
    equations) gives the eigenvalues of `error_dynamics_matrix` (measured:
    identical; rtol 1e-8); each channel's injection design (roots of
    s³+β1s²+β2s+β3 over e², of s²+α1s+α2 over e) is approached at O(e)
    relative: the largest distance from a designed eigenvalue to the full
    spectrum, measured 11.5 % at e = 0.01 and 0.73 % at e = 0.001, must
    shrink at least like e^0.7 between the two (O(e) predicts a ratio of
    0.1, measured 0.064; bound 0.2)."""
    from pydrake.systems.primitives import Linearize

    nf = two_link_model().normal_form()
    dist = {}
    for e in (0.01, 0.001):
        cfg = ObserverConfig(e=e, initial_estimate=[0.0] * 10)
        obs = SymbolicExtendedHighGainObserver(nf, cfg, peaking_scales=None)
        ctx = obs.CreateDefaultContext()
        obs.get_input_port_observed_system_input().FixValue(ctx, [0.0, 0.0])
        obs.get_input_port_observed_system_output().FixValue(ctx, [0.0, 0.0])
        lin = Linearize(
            obs,
            ctx,
            input_port_index=obs.get_input_port_observed_system_input().get_index(),
            output_port_index=obs.get_output_port_observer_state().get_index(),
        )
        drake_ev = np.sort_complex(np.linalg.eigvals(lin.A()))
        ours = np.sort_complex(obs.error_eigenvalues())
        np.testing.assert_allclose(ours, drake_ev, rtol=1e-8)
        ehgo, hgo = designed_eigenvalues(cfg)
        designed = np.concatenate([ehgo, ehgo, hgo, hgo])
        dist[e] = max(np.min(np.abs(drake_ev - lam)) / abs(lam) for lam in designed)
    assert dist[0.01] < 0.5  # every designed eigenvalue has a near full one
    assert dist[0.001] < 0.2 * dist[0.01]


def test_observer_refuses_wrong_sizes_and_gains():
    nf = two_link_model().normal_form()
    with pytest.raises(ValueError, match="initial_estimate.*must have 10 entries"):
        ExtendedHighGainObserver(nf, ObserverConfig(initial_estimate=[0.0] * 5))
    with pytest.raises(ValueError, match="ObserverConfig.saturation = .*10 levels"):
        ExtendedHighGainObserver(
            nf, ObserverConfig(initial_estimate=[0.0] * 10, saturation=[1.0] * 5)
        )
    with pytest.raises(ValueError, match="ObserverConfig.beta.*Hurwitz"):
        ExtendedHighGainObserver(
            nf, ObserverConfig(initial_estimate=[0.0] * 10, beta=[1.0, 1.0, 5.0])
        )
    bad = dataclasses.replace(nf, c_sigma=np.array([[1.0, 2.0], [2.0, 4.0]]))
    with pytest.raises(ValueError, match="NormalForm.c_sigma.*invertible"):
        ExtendedHighGainObserver(bad, ObserverConfig(initial_estimate=[0.0] * 10))
    assert isinstance(nf, NormalForm)


def test_initial_estimate_is_in_the_default_context():
    """Both observers start from the config's estimate in a default
    Context (the fast one through its offset internal coordinates)."""
    nf = two_link_model().normal_form()
    w0 = [0.8, -0.2, 0.1, 0.0, 0.8, -0.2, 0.3, -0.4, 5.0, -7.0]
    cfg = ObserverConfig(initial_estimate=w0)
    for obs in (
        ExtendedHighGainObserver(nf, cfg),
        SymbolicExtendedHighGainObserver(nf, cfg),
    ):
        ctx = obs.CreateDefaultContext()
        obs.get_input_port_observed_system_input().FixValue(ctx, [0.0, 0.0])
        obs.get_input_port_observed_system_output().FixValue(ctx, [0.0, 0.0])
        raw = obs.get_output_port_observer_state().Eval(ctx)
        np.testing.assert_allclose(raw, w0, rtol=1e-14, atol=1e-15)


# ------------------------------------------------------------------- NMPC
def _finite_horizon_lqr_gain(A, B, Q, R, P, h, N):
    """u_0 = −K_0 x of the OCP linearised at the origin, from the backward
    Riccati recursion written out here: the RK4 step of the linear system
    (A_d = Σ (hA)^j/j!, j ≤ 4; B_d likewise), the trapezoid state cost
    (node weights h/2, h, …, h, h/2), h u'Ru, and X_N'PX_N."""
    n = A.shape[0]
    hA = h * A
    Ad = np.eye(n) + hA + hA @ hA / 2 + hA @ hA @ hA / 6 + hA @ hA @ hA @ hA / 24
    Bd = h * (np.eye(n) + hA / 2 + hA @ hA / 6 + hA @ hA @ hA / 24) @ B
    S = P + 0.5 * h * Q
    K = None
    for k in range(N - 1, -1, -1):
        G = h * R + Bd.T @ S @ Bd
        K = np.linalg.solve(G, Bd.T @ S @ Ad)
        w = 0.5 * h if k == 0 else h
        S = w * Q + Ad.T @ S @ Ad - Ad.T @ S @ Bd @ K
    return K


def test_nmpc_near_the_origin_is_the_finite_horizon_lqr():
    """With every constraint inactive, the NMPC's first input near the
    origin is −K_0 X of the finite-horizon discrete LQR of the same OCP
    (not the continuous-time LQR: with δ = 10 ms they differ by ~100 %),
    up to the nonlinearity, O(‖X‖²) relative for this odd system, and the
    SQP's tolerance (1e-8 in z): at ‖X‖ ~ 3e-4 measured 5e-9 to 2.0e-6
    relative over the three states (100× less per 10× smaller X, as the
    cubic terms predict; bound 2e-5), while the continuous-time gain is
    detectably wrong (> 10 %)."""
    from drake_ofnmpc.control.terminal import lqr

    s = load_scenario("two_link")
    c = s.controller
    model = two_link_model()
    ctrl = NmpcController(c, model.prediction_model())
    A, B = model.jacobians(np.zeros(8), np.zeros(2))
    K = _finite_horizon_lqr_gain(
        A, B, np.asarray(c.Q), np.asarray(c.R), ctrl.terminal.P, c.Tp / c.N, c.N
    )
    rng = np.random.default_rng(4)
    ctx = ctrl.CreateDefaultContext()
    Kc, _ = lqr(A, B, np.asarray(c.Q), np.asarray(c.R))
    for _ in range(3):
        x = rng.normal(size=8) * 1e-4
        plan, meta = ctrl.plan_and_meta(ctx)
        u, *_ = ctrl.compute(x, plan, meta)
        scale = np.abs(K @ x).max()
        assert np.abs(u + K @ x).max() < 2e-5 * scale
        assert np.abs(u + Kc @ x).max() > 0.1 * scale


def test_terminal_ingredients_n8_m2():
    """QIH ingredients for the arm: the Lyapunov equation holds, κ inside
    (0, −max Re λ(A_K)), the ellipsoid keeps u = −KX within |u_i| ≤ 20 and
    the state box (max over Ω_α of |c'X| = √(α c'P⁻¹c), written out), and
    the decrease condition holds on fresh random samples of Ω_α (another
    seed than the one α was sampled with)."""
    from drake_ofnmpc.control.terminal import decrease_condition_ratio

    s = load_scenario("two_link")
    c = s.controller
    ctrl = NmpcController(c, two_link_model().prediction_model())
    ti = ctrl.terminal
    A_K = ti.A - ti.B @ ti.K
    Qs = np.asarray(c.Q) + ti.K.T @ np.asarray(c.R) @ ti.K
    n = 8
    lhs = (A_K + ti.kappa * np.eye(n)).T @ ti.P + ti.P @ (A_K + ti.kappa * np.eye(n))
    np.testing.assert_allclose(lhs, -Qs, rtol=0, atol=1e-8 * np.abs(Qs).max())
    assert 0 < ti.kappa < -np.max(np.linalg.eigvals(A_K).real)
    Pinv = np.linalg.inv(ti.P)
    for i in range(2):
        assert math.sqrt(ti.alpha * ti.K[i] @ Pinv @ ti.K[i]) <= c.u_max * (1 + 1e-6)
    for j in range(n):
        assert math.sqrt(ti.alpha * Pinv[j, j]) <= c.x_max[j] * (1 + 1e-6)
    rng = np.random.default_rng(12345)
    W = rng.normal(size=(4000, n))
    W /= np.linalg.norm(W, axis=1, keepdims=True)
    L = np.linalg.cholesky(ti.P)
    D = np.linalg.solve(L.T, W.T).T * math.sqrt(ti.alpha) * rng.uniform(0, 1, (4000, 1))
    f = two_link_model().prediction_model().f
    r = decrease_condition_ratio(f, ti.K, ti.P, A_K, D)
    assert np.all(r <= ti.kappa)


def test_two_input_condensed_qp_equals_clarabel():
    """RTI steps of the arm's OCP from random states (input bounds active
    on many): the condensed path (unconstrained, active set, or the soft
    ellipsoid violated with its curvature, or on its boundary) against the
    full QP in Clarabel. Costs agree to 1e-8 relative. Where the ellipsoid
    does not bind, z agrees to 1e-7 (measured 1.9e-9). Where it binds,
    Clarabel's interior point is accurate in cost but not in the cost's
    flat directions (measured 5e-4 in z), so the check is the one strong
    convexity gives: our step is the exact minimiser, so Clarabel's (a
    feasible point of the same QP) costs no less, and
    ‖U_ours − U_clarabel‖² ≤ (cost_clarabel − cost_ours)/λ_min(hR) (the
    condensed Hessian is ⪰ h·R̄), with 1e-12 relative round-off in the
    costs (5e-9 where the ellipsoid binds, see below)."""
    from drake_ofnmpc.control.sqp import SqpSolver

    s = load_scenario("two_link")
    c = s.controller
    ctrl = NmpcController(c, two_link_model().prediction_model())
    ocp = ctrl.ocp
    sqp = SqpSolver(ocp)
    lam = (c.Tp / c.N) * np.linalg.eigvalsh(np.asarray(c.R)).min()
    rng = np.random.default_rng(5)
    compared = active = soft_cases = boundary = 0
    for i in range(30):
        x = rng.uniform(-0.3, 0.3, 8) * (0.2 if i % 3 == 0 else 1.0)
        conv = sqp.solve(x, None, 50)
        x1 = x + rng.normal(0, 0.02, 8)
        z0 = ocp.shifted(conv.z, 1, ctrl.terminal.K, tail_states=False)
        f0, a0, e0 = sqp.fast_steps, sqp.active_set_steps, sqp.soft_terminal_steps
        b0 = sqp.boundary_terminal_steps
        sqp.fast_path = True
        a = sqp.solve(x1, z0, 1)
        sqp.fast_path = False
        b = sqp.solve(x1, z0, 1)
        if sqp.fast_steps > f0 and b.success:
            compared += 1
            active += sqp.active_set_steps > a0
            boundary += sqp.boundary_terminal_steps > b0
            assert a.cost == pytest.approx(b.cost, rel=1e-8)
            if sqp.soft_terminal_steps > e0 or sqp.boundary_terminal_steps > b0:
                soft_cases += 1
                # round-off of the penalised QP: with the certified level
                # (α = 0.24) the soft ellipsoid's curvature w·P/α makes its
                # Hessian ill-conditioned; measured 5.1e-10 relative, ×10
                slack = 5e-9 * abs(b.cost)
                assert a.cost <= b.cost + slack
                gap = b.cost - a.cost + slack
                assert np.sum((a.U - b.U) ** 2) <= gap / lam
            else:
                np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-7)
    # coverage (measured 22 compared, 19 with the active set, 15 with the
    # ellipsoid binding, 5 of them on its boundary)
    assert compared >= 10 and active >= 3 and soft_cases >= 3 and boundary >= 1


def test_scenarios_refuse_wrong_sizes():
    with pytest.raises(ValueError, match="Scenario.X0.*must have 8 entries"):
        load_scenario("two_link", ["X0=[0.1, 0.0, 0.1, 0.0]"])
    with pytest.raises(ValueError, match="ControllerConfig.R.*2"):
        load_scenario("two_link", ["controller.R=[[1.0]]"])
    with pytest.raises(ValueError, match="initial_estimate.*10 entries"):
        load_scenario(
            "two_link_output_feedback", ["observer.initial_estimate=[0,0,0,0,0]"]
        )


def test_controller_config_defaults_follow_the_arm():
    """ControllerConfig() is sized by the model (Q = I_8, R = I_2, the QIH
    ellipsoid), and a Q of the single link's size is refused, named."""
    model = two_link_model().prediction_model()
    # a given level: the certificate is not what this test is about
    ctrl = NmpcController(ControllerConfig(terminal_alpha=1.0), model)
    np.testing.assert_array_equal(ctrl.description.Q, np.eye(8))
    np.testing.assert_array_equal(ctrl.description.R, np.eye(2))
    assert ctrl.description.terminal.kind == "ellipsoid"
    with pytest.raises(ValueError, match="ControllerConfig.Q"):
        NmpcController(ControllerConfig(Q=np.eye(4).tolist()), model)


# ------------------------------------------------------------ closed loops
@pytest.mark.slow
def test_closed_loops_converge_and_output_feedback_recovers_state_feedback():
    """From X(0) = (0.5, −0.5, 0, 0, 0.5, −0.5, 0, 0), 5 s: both loops reach
    ‖X(5)‖ < 0.01 (measured 4.9e-4 and 4.8e-4), the solver's own inputs
    stay within |u_i| ≤ 20, and the OF−SF gap in the angles after 2 s is
    below 1e-2 at e = 0.01 (measured 3.4e-3 in rti; the issue's target)."""
    s = load_scenario(
        "two_link_output_feedback", ["controller.mode=rti", *unlimited("rti")]
    )
    r = simulate(s)
    ref = simulate_state_feedback_twin(s)
    assert r.ok and ref.ok
    assert np.linalg.norm(r.X[-1]) < 1e-2
    assert np.linalg.norm(ref.X[-1]) < 1e-2
    for res in (r, ref):
        assert np.nanmax(res.diag("max_abs_u_plan")) <= 20.0 + 1e-6
    assert error_vs_reference(r, ref)["max_err_vs_sf_after_2s"] < 1e-2


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["converged", "rti"])
def test_output_feedback_agrees_with_independent_integration(mode):
    """Drake's loop (radau3 at 5e-6, restarted at every sample) against
    scipy Radau (rtol 1e-7) of the test's own plant equations and the
    observer, inputs held and computed by the same controller, over the
    whole 5 s. Measured: X 2.5e-5 (rti) / 4.3e-5 (converged), X̂ 1.2e-3
    (ẑ2 in the first sample, while σ̂ peaks), u 2.4e-3 / 4.7e-3; bounds 10×
    the larger. The converged mode's u first differ at samples 2–4, where
    the estimates peak: slacks ~1.6e3 make the cost ~1e7, so its minimiser
    is fixed only to that cost's round-off (scipy at rtol 1e-7 and 1e-8
    agree to 2.3e-7 in X)."""
    s = load_scenario(
        "two_link_output_feedback", [f"controller.mode={mode}", *unlimited(mode)]
    )
    r = simulate(s)
    ts, Xr, Wr, Ur = reference_closed_loop_model(s, s.duration, two_link_plant)
    idx = [int(np.argmin(np.abs(r.t - t))) for t in ts]
    assert np.allclose(r.t[idx], ts, atol=1e-9)
    assert np.abs(r.X[idx] - Xr).max() < 4.5e-4
    assert np.abs(r.observer_state[idx, :8] - Wr[:, :8]).max() < 1.2e-2
    assert np.abs(r.u_samples - Ur).max() < 5e-2


def test_diagram_names_and_sizes():
    d, parts = build_closed_loop(load_scenario("two_link_output_feedback"))
    obs = parts["observer"]
    assert obs.get_input_port_observed_system_output().size() == 2
    assert obs.get_output_port_estimated_state().size() == 8
    assert parts["controller"].get_output_port_control().size() == 2
