import dataclasses
import re

import numpy as np
import pytest
from budget import unlimited
from pydrake.solvers import ClarabelSolver, IpoptSolver, NloptSolver, SnoptSolver
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from reference import integrate_plant
from scipy.linalg import solve_continuous_are

from drake_ofnmpc import (
    DIAGNOSTICS,
    SAMPLE_STATUS,
    ControllerConfig,
    ManipulatorParams,
    NmpcController,
    PredictionModel,
    load_scenario,
    simulate,
)

MODEL = PredictionModel.for_manipulator(ManipulatorParams())
X0 = np.array([0.9, 0.0, 0.9, 0.0])


def frozen_clock():
    """A clock that never advances: no time budget ever runs out and every
    timing diagnostic is 0, whatever the machine's load."""
    return 0.0


# the thesis's Table 3.2 settings (its scenario file), which these tests use
THESIS = load_scenario("state_feedback").controller


def controller(clock=frozen_clock, **kw):
    return NmpcController(dataclasses.replace(THESIS, **kw), MODEL, clock=clock)


def step(ctrl, x, context=None):
    """One discrete update at the given state; returns (context, u, diag)."""
    if context is None:
        context = ctrl.CreateDefaultContext()
    ctrl.get_input_port_estimated_state().FixValue(context, x)
    scratch = context.Clone()
    ctrl._update(context, scratch.get_mutable_state())
    context.SetDiscreteState(scratch.get_discrete_state())
    u = ctrl.get_output_port_control().Eval(context)
    d = ctrl.get_output_port_diagnostics().Eval(context)
    return context, u, dict(zip(DIAGNOSTICS, d))


def test_ports_and_no_feedthrough():
    c = controller()
    assert re.fullmatch(r"nmpc(_[0-9]+)?", c.get_name())  # a unique default name
    assert c.get_output_port_control().size() == 1
    assert c.get_output_port_diagnostics().size() == len(DIAGNOSTICS)
    assert not c.HasDirectFeedthrough(0, 0) and not c.HasDirectFeedthrough(0, 1)


def test_sampled_data_zero_order_hold():
    s = load_scenario("state_feedback")
    r = simulate(s, duration=0.1)
    assert np.allclose(np.diff(r.t_samples), 0.01)
    assert r.t_samples[0] == 0.0 and len(r.t_samples) == 11
    # u(0) is computed from X(0): the same as a standalone solve at X0.
    _, u0, _ = step(controller(), X0)
    np.testing.assert_allclose(r.u_samples[0], u0, rtol=0, atol=1e-9)
    # Between samples the plant sees exactly the held value: an independent
    # integration (scipy DOP853 on the thesis equations, tests/reference.py)
    # of the plant open loop under the held inputs reproduces X at the
    # samples (runge_kutta3 at accuracy 1e-8: measured 1.4e-8; bound 1e-6).
    x = X0.copy()
    for i in range(10):
        x = integrate_plant(x, r.t_samples[i], r.t_samples[i + 1], r.u_samples[i, 0])
        j = np.argmin(np.abs(r.t - r.t_samples[i + 1]))
        np.testing.assert_allclose(r.X[j], x, rtol=0, atol=1e-6)


def test_output_is_held_between_samples_in_a_diagram():
    b = DiagramBuilder()
    c = b.AddSystem(controller())
    src = b.AddSystem(ConstantVectorSource(X0))
    b.Connect(src.get_output_port(), c.get_input_port_estimated_state())
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    sim.Initialize()
    cc = c.GetMyContextFromRoot(ctx)
    u0 = c.get_output_port_control().Eval(cc).copy()
    for t in (0.002, 0.005, 0.0099):
        sim.AdvanceTo(t)
        np.testing.assert_array_equal(c.get_output_port_control().Eval(cc), u0)
    sim.AdvanceTo(0.0101)
    assert len(c.solve_log(ctx)) == 2  # init at 0 and periodic at 0.01, not twice at 0


def test_input_bounds_and_predicted_state_bounds():
    c = controller()
    ctx = None
    rng = np.random.default_rng(5)
    for x in [X0, *rng.uniform(-1.4, 1.4, size=(6, 4))]:
        ctx, u, d = step(c, x, None)
        _, U = c.plan_from_context(ctx)
        # the solution's own inputs, not the clipped output (QP tolerance)
        assert np.abs(U).max() <= 20.0 + 1e-6
        assert d["max_abs_u_plan"] == pytest.approx(np.abs(U).max(), abs=1e-12)
        if d["hard_feasible"]:
            X, _ = c.plan_from_context(ctx)
            assert np.all(np.abs(X[1:]) <= 1.5 + 1e-6)
            assert np.all(np.abs(X[-1]) <= np.array([0.5, 1, 0.5, 1]) + 1e-6)


def test_thesis_initial_state_is_hard_infeasible_but_handled():
    ctx, u, d = step(controller(), X0)
    assert d["success"] == 1 and d["hard_feasible"] == 0 and d["max_slack"] > 0.1
    assert d["fallback"] == 0 and np.isfinite(u[0])


def test_warm_start_needs_fewer_iterations_than_cold():
    """Where the hard problem is feasible (from (0.2, −0.3, 0.1, 0.4)) and
    the state is the one the last plan predicted, the shifted plan is one
    iteration from converged: fewer iterations than the cold start from the
    LQR rollout, and the same solution. (From Table 3.2's X(0) the terminal
    box's slacks set the count, 4 either way.) Measured 2 against 3."""
    c = controller()
    ctx, _, _ = step(c, np.array([0.2, -0.3, 0.1, 0.4]))
    X, _ = c.plan_from_context(ctx)
    for _ in range(5):
        x1 = X[1]
        ctx, _, warm = step(c, x1, ctx)
        cold_ctx, _, cold = step(c, x1, None)
        assert warm["iterations"] < cold["iterations"]
        np.testing.assert_allclose(
            c.plan_from_context(ctx)[1],
            c.plan_from_context(cold_ctx)[1],
            rtol=0,
            atol=1e-6,
        )
        X, _ = c.plan_from_context(ctx)


@pytest.mark.parametrize("mode", ["converged", "rti"])
def test_clone_gives_the_same_update_to_round_off(mode):
    """The Context holds all that determines an update; what the controller
    keeps outside it (the active-set guess of the condensed QP, the rti
    preparation, keyed by the plan it was made for) changes only the path to
    the same QP solution. Two controllers with different histories, given
    copies of one Context, agree to round-off where both solved every QP
    condensed (measured 1.8e-15; bound 1e-12), the timing entries included
    (the clock is frozen: they are 0 for both). Where one of them needed
    Clarabel for a QP (its guess left the active set past its iteration
    cap) they agree to Clarabel's accuracy on these soft QPs (measured
    7.6e-7; bound 1e-5)."""
    a_ctrl, b_ctrl = controller(mode=mode), controller(mode=mode)
    rng = np.random.default_rng(11)
    plan, meta = b_ctrl.plan_and_meta(b_ctrl.CreateDefaultContext())
    for x in rng.uniform(-1.2, 1.2, size=(8, 4)):  # only b_ctrl has a history
        _, plan, meta, *_ = b_ctrl.compute(x, plan, meta)
    ctx, _, _ = step(a_ctrl, X0)
    exact = 0
    for x in [np.array([0.85, -0.4, 0.8, -1.0]), *rng.uniform(-1, 1, (4, 4))]:
        plan, meta = a_ctrl.plan_and_meta(ctx)
        qp0 = a_ctrl.sqp.qp_solves + b_ctrl.sqp.qp_solves
        ub, plan_b, meta_b, diag_b, *_ = b_ctrl.compute(x, plan, meta)
        ctx, ua, _ = step(a_ctrl, x, ctx.Clone())
        plan_a, meta_a = a_ctrl.plan_and_meta(ctx)
        diag_a = a_ctrl.get_output_port_diagnostics().Eval(ctx)
        condensed = a_ctrl.sqp.qp_solves + b_ctrl.sqp.qp_solves == qp0
        exact += condensed
        tol = 1e-12 if condensed else 1e-5
        np.testing.assert_allclose(ua, ub, rtol=0, atol=tol)
        np.testing.assert_allclose(plan_a, plan_b, rtol=0, atol=tol * 100)
        np.testing.assert_allclose(meta_a, meta_b, rtol=0, atol=1e-12)
        np.testing.assert_allclose(diag_a[:3], diag_b[:3], rtol=0, atol=1e-12)
        if condensed:
            np.testing.assert_allclose(diag_a, diag_b, rtol=0, atol=1e-12)
    assert exact >= 1


def test_forced_failure_uses_shifted_plan_then_lqr():
    c = controller()
    ctx, _, _ = step(c, np.array([0.3, 0.0, 0.3, 0.0]))
    _, U = c.plan_from_context(ctx)
    c.force_failure = True
    ctx, u, d = step(c, np.array([0.3, 0.0, 0.3, 0.0]), ctx)
    assert d["success"] == 0 and d["fallback"] == 1
    np.testing.assert_allclose(u, U[1])
    for _ in range(19):
        ctx, u, d = step(c, np.array([0.3, 0.0, 0.3, 0.0]), ctx)
    assert d["fallback"] == 2
    assert SAMPLE_STATUS[int(d["status"])] == "injected_failure"
    # The LQR law of the linearisation at 0, from scipy's Riccati solver:
    # u = clip(−R⁻¹BᵀP x) (independent of the package's own LQR).
    A = np.array([[0, 1, 0, 0], [-109.8, 0, 100, 0], [0, 0, 0, 1], [100, 0, -100, 0]])
    B = np.array([[0.0], [0.0], [0.0], [1.0]])
    P = solve_continuous_are(A, B, np.eye(4), np.eye(1))
    x = np.array([0.3, 0.0, 0.3, 0.0])
    np.testing.assert_allclose(u, np.clip(-(B.T @ P) @ x, -20, 20), rtol=1e-8)


@pytest.mark.parametrize(
    "bad", [[np.nan, 0.0, np.inf, 0.0], [1e308] * 4, [2e6, 0, 0, 0]]
)
def test_invalid_state_uses_last_valid_one(bad):
    """A state that is not finite or beyond 1e6: the sample solves from the
    last valid state instead, the same update as that state gives."""
    c = controller()
    x_good = np.array([0.3, 0.0, 0.3, 0.0])
    ctx, _, _ = step(c, x_good)
    before = ctx.Clone()
    _, u, d = step(c, np.array(bad), ctx)
    _, u_ref, d_ref = step(c, x_good, before)
    assert d["invalid_state"] == 1 and d_ref["invalid_state"] == 0
    assert SAMPLE_STATUS[int(d["status"])] == "invalid_input" and d["success"] == 0
    np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("mode", ["rti", "sqp"])
def test_fast_modes_agree_with_converged_on_a_step(mode):
    ref = controller()
    fast = controller(mode=mode)
    x = np.array([0.3, 0.0, 0.3, 0.0])
    cr, _, _ = step(ref, x)
    cf, _, _ = step(fast, x)
    for _ in range(3):
        X, _ = ref.plan_from_context(cr)
        x = X[1]
        cr, ur, _ = step(ref, x, cr)
        cf, uf, d = step(fast, x, cf)
        assert d["success"] == 1
        np.testing.assert_allclose(uf, ur, rtol=0, atol=1e-3 if mode == "rti" else 1e-6)


def test_ipopt_solver_selectable():
    c = controller(solver="ipopt")
    _, u, d = step(c, np.array([0.3, 0.0, 0.3, 0.0]))
    _, u2, _ = step(controller(), np.array([0.3, 0.0, 0.3, 0.0]))
    assert d["success"] == 1
    np.testing.assert_allclose(u, u2, rtol=0, atol=1e-4)


@pytest.mark.parametrize("solver", ["sqp", "ipopt", "nlopt"])
def test_never_needs_snopt(solver):
    """Every solve is done by a free solver: the solver ids of the programs
    actually solved are Clarabel (the SQP's QPs), Ipopt or NLopt, never
    SNOPT, and no code path names SNOPT or lets Drake choose a solver."""
    c = controller(solver=solver)
    free = {ClarabelSolver.id(), IpoptSolver.id(), NloptSolver.id()}
    if c.sqp is not None:
        assert c.sqp._solver.solver_id() == ClarabelSolver.id()
        res = c.sqp._solver.Solve(c.sqp.qp)  # the QP the SQP solves
    else:
        assert c.solver._solver.solver.solver_id() in free
        res = c.solver._solver.solver.Solve(c.solver.nlp)
    assert res.get_solver_id() in free and res.get_solver_id() != SnoptSolver.id()
    import pathlib

    import drake_ofnmpc

    src = "".join(
        p.read_text() for p in pathlib.Path(drake_ofnmpc.__file__).parent.rglob("*.py")
    )
    assert "Snopt" not in src and "ChooseBestSolver" not in src


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"Q": np.eye(3).tolist()}, "Q"),
        ({"R": [[-1.0]]}, "R"),
        ({"N": 0}, "N"),
        ({"delta": 0.013}, "delta"),
        ({"terminal_set": "ball"}, "terminal_set"),
        ({"u_max": -1}, "u_max"),
        ({"x_max": [1, 1]}, "x_max"),
        ({"solver": "snopt"}, "solver"),
    ],
)
def test_construction_errors(kw, needle):
    with pytest.raises(ValueError, match=needle):
        NmpcController(dataclasses.replace(THESIS, **kw), MODEL)


def test_wrong_argument_types():
    with pytest.raises(ValueError, match="config"):
        NmpcController({"N": 20}, MODEL)
    with pytest.raises(ValueError, match="model"):
        NmpcController(ControllerConfig(), ManipulatorParams())


@pytest.mark.parametrize("tau", [0.01, 0.005])
def test_computation_delay_applies_u_late(tau):
    """u_i computed at t_i acts from t_i + τ; zero before the first one. An
    independent integration (scipy DOP853, tests/reference.py) with u_i
    switched in at t_i + τ reproduces X(0.1) (bound 1e-6; measured ~1e-8);
    switched in at t_i it does not (measured difference > 1e-3)."""
    s = load_scenario("state_feedback", [f"controller.delay={tau}", "duration=0.1"])
    r = simulate(s)

    def replay(offset):
        x, t, u = X0.copy(), 0.0, 0.0
        for ti, ui in zip(r.t_samples, r.u_samples[:, 0]):
            ta = min(ti + offset, 0.1)
            if ta > t:
                x = integrate_plant(x, t, ta, u)
                t = ta
            u = ui
        return integrate_plant(x, t, 0.1, u) if t < 0.1 else x

    np.testing.assert_allclose(r.X[-1], replay(tau), rtol=0, atol=1e-6)
    assert np.abs(r.X[-1] - replay(0.0)).max() > 1e-3
    assert r.u_at(np.array([0.0]))[0, 0] == 0.0


def test_delay_compensation_predicts_the_state():
    c = controller(delay=0.01, delay_compensation=True)
    ref = controller()
    plan, meta = c.plan_and_meta(c.CreateDefaultContext())
    x = np.array([0.3, 0.1, 0.2, -0.1])
    u_during = np.array([3.0])
    u, *_ = c.compute(x, plan, meta, u_during)
    # the exact state after the delay (scipy, tests/reference.py); the
    # controller predicts it with one RK4 step (error O(τ⁵), measured 2e-8 in
    # the state), so its u equals the undelayed solve from the exact state
    # to 1e-5 (measured 4e-7), and differs from the solve at x unpredicted.
    x_pred = integrate_plant(x, 0.0, 0.01, u_during[0])
    u_ref, *_ = ref.compute(x_pred, *ref.plan_and_meta(ref.CreateDefaultContext()))
    u_now, *_ = ref.compute(x, *ref.plan_and_meta(ref.CreateDefaultContext()))
    np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-5)
    assert abs(u[0] - u_now[0]) > 1e-2


def test_solve_log_restarts_with_each_simulation():
    """The initialization event clears the Context's `solve_log`: a second
    Initialize of a simulator holds only that run's samples."""
    b = DiagramBuilder()
    c = b.AddSystem(controller())
    src = b.AddSystem(ConstantVectorSource(X0))
    b.Connect(src.get_output_port(), c.get_input_port_estimated_state())
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(0.05)
    assert len(c.solve_log(sim.get_context())) == 5  # AdvanceTo(t) stops before t
    sim.get_mutable_context().SetTime(0.0)
    sim.Initialize()
    sim.AdvanceTo(0.02)
    assert [r.t for r in c.solve_log(sim.get_context())] == pytest.approx([0.0, 0.01])


def test_two_instances_in_one_diagram_and_cloning():
    """Default names are unique (nmpc, nmpc_1, ...), so two controllers and
    two plants built with them share a diagram (Drake aborts the process on
    duplicate names); Clone gives a controller that computes the same u."""
    from drake_ofnmpc import FlexibleJointManipulator

    b = DiagramBuilder()
    c1, c2 = b.AddSystem(controller()), b.AddSystem(controller())
    p1, p2 = (
        b.AddSystem(FlexibleJointManipulator()),
        b.AddSystem(FlexibleJointManipulator()),
    )
    assert len({c1.get_name(), c2.get_name()}) == 2
    assert len({p1.get_name(), p2.get_name()}) == 2
    for c, p in ((c1, p1), (c2, p2)):
        b.Connect(p.get_output_port_state(), c.get_input_port_estimated_state())
        b.Connect(c.get_output_port_control(), p.get_input_port_u())
        src = b.AddSystem(ConstantVectorSource([0.0]))
        b.Connect(src.get_output_port(), p.get_input_port_disturbance())
    d = b.Build()
    assert len(d.GetSystems()) == 6
    clone = c1.Clone()
    assert clone is not c1 and clone.get_name() == c1.get_name()
    _, u_a, _ = step(c1, X0)
    _, u_b, _ = step(clone, X0)
    np.testing.assert_allclose(u_a, u_b, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="NmpcController.name = ''"):
        controller().__class__(ControllerConfig(), MODEL, name="")


def _ticking():
    """A clock frozen until `on[0]` is set, then 1 s per reading."""
    ticks = iter(range(10**6))
    on = [False]
    return (lambda: float(next(ticks)) if on[0] else 0.0), on


def test_time_budget_spent_applies_the_iterate_and_says_so():
    """sqp mode with a clock that advances 1 s per reading (δ = 0.01 s, so
    the budget is spent after the first QP): the sample stops with status
    time_budget, applies that first iterate (the rti step from the same
    guess gives the same u to round-off) and flags the sample over budget;
    with a frozen clock the same sample converges."""
    clock, on = _ticking()
    slow = controller(mode="sqp", clock=clock)
    rti = controller(mode="rti")
    frozen = controller(mode="sqp")
    x = np.array([0.3, 0.0, 0.3, 0.0])
    cs, _, _ = step(slow, x)  # the cold first solve (frozen clock): converged
    cf, _, _ = step(frozen, x)
    # the rti controller continues from the same plan (its own cold start
    # is one RTI step, not a converged solve)
    cr = rti.CreateDefaultContext()
    cr.SetDiscreteState(cs.get_discrete_state())
    on[0] = True
    x2 = np.array([0.32, -0.05, 0.29, 0.02])
    _, us, ds = step(slow, x2, cs)
    _, ur, _ = step(rti, x2, cr)
    _, uf, df = step(frozen, x2, cf)
    assert SAMPLE_STATUS[int(ds["status"])] == "time_budget"
    assert ds["iterations"] == 1 and ds["over_budget"] == 1 and ds["fallback"] == 0
    np.testing.assert_allclose(us, ur, rtol=0, atol=1e-12)
    assert SAMPLE_STATUS[int(df["status"])] == "converged" and df["over_budget"] == 0
    assert df["iterations"] > 1 and np.abs(uf - us).max() > 0


def test_a_cold_start_whose_budget_is_spent_applies_the_saturated_lqr_law():
    """sqp mode, first sample, with a clock that spends the budget at the
    first reading after the start: the first QP stops where it first reads
    the clock (every step of a sample is within its budget, the first
    included), so the sample applies the saturated LQR law clip(−Kx) (the
    fallback without a plan), says time_budget and counts no QP solved. The
    law's rollout becomes the plan (age 0), so the next sample starts warm
    from it: with the clock frozen again, that sample's solve is the
    converged one from the shifted rollout."""
    clock, on = _ticking()
    c = controller(mode="sqp", clock=clock)  # (built on the frozen clock)
    on[0] = True
    x = np.array([0.9, 0.0, 0.9, 0.0])
    ctx, u, d = step(c, x)
    assert SAMPLE_STATUS[int(d["status"])] == "time_budget"
    assert d["iterations"] == 0 and d["over_budget"] == 1 and d["fallback"] == 2
    K = np.asarray(c.terminal.K, float)
    np.testing.assert_allclose(u, np.clip(-K @ x, -20, 20), rtol=0, atol=1e-12)
    meta = np.asarray(ctx.get_discrete_state(c._meta_index).get_value())
    plan = np.asarray(ctx.get_discrete_state(c._plan_index).get_value())
    assert meta[0] == 1.0 and meta[1] == 0.0
    np.testing.assert_array_equal(plan, c.lqr_rollout(x))
    on[0] = False
    x2 = np.array([0.89, -0.1, 0.9, 0.05])
    _, u2, d2 = step(c, x2, ctx)
    assert SAMPLE_STATUS[int(d2["status"])] == "converged"
    warm = controller(mode="converged").solver.solve(x2, c._warm_start(plan))
    np.testing.assert_allclose(u2, np.clip(warm.U[0], -20, 20), rtol=0, atol=1e-8)


def test_the_solve_gets_the_budget_less_the_preparation_and_the_margin():
    """In rti mode the sample's budget also pays for the preparation of the
    next sample: the solve is given δ·(1 − BUDGET_MARGIN) less the
    preparation's expected time (here 2 ms, set in the run's memory; the
    clock is frozen, so nothing else is spent). The next expectation is the
    larger of the new preparation's time and the old one discounted by
    QP_TIME_DECAY (0 ms measured: 1.8 ms). Without the preparation split the
    solve gets δ·(1 − BUDGET_MARGIN)."""
    from drake_ofnmpc.control.controller import RunMemory
    from drake_ofnmpc.control.sqp import SqpSolver

    for split in (True, False):
        c = controller(mode="rti", rti_preparation=split)
        given = []
        real = c.solver.solve

        def spy(*args, time_budget, given=given, real=real, **kw):
            given.append(time_budget)
            return real(*args, time_budget=time_budget, **kw)

        c.solver.solve = spy
        memory = RunMemory(True, prep_s=0.002)
        plan, meta = c.plan_and_meta(c.CreateDefaultContext())
        c.compute(X0, plan, meta, memory=memory)
        delta = THESIS.delta
        share = delta * (1 - c.BUDGET_MARGIN) - (0.002 if split else 0.0)
        assert given == [pytest.approx(share, rel=1e-12)]
        if split:
            decayed = SqpSolver.QP_TIME_DECAY * 0.002
            assert memory.prep_s == pytest.approx(decayed, rel=1e-12)


def test_cold_starts_begin_from_the_lqr_rollout():
    """The rollout is a trajectory of the prediction model under
    u = clip(−Kx) (zero defects); the rti mode's cold start is one RTI step
    from it (the same as the SQP's one step from it, status rti_step), the
    converged mode's converges."""
    c = controller(mode="rti")
    x = np.array([0.9, 0.0, 0.9, 0.0])
    rollout = c.lqr_rollout(x)
    X, U = c.ocp.split(rollout)
    assert c.ocp.max_defect(rollout) < 1e-12
    np.testing.assert_allclose(X[0], x, rtol=0, atol=0)
    np.testing.assert_allclose(U[0], c.lqr_input(x), rtol=0, atol=0)
    _, u, d = step(c, x)
    assert SAMPLE_STATUS[int(d["status"])] == "rti_step" and d["iterations"] == 1
    direct = controller(mode="rti").sqp.solve(x, rollout, 1, defect_check=False)
    np.testing.assert_allclose(u, np.clip(direct.U[0], -20, 20), rtol=0, atol=1e-12)
    _, _, df = step(controller(mode="converged"), x)
    assert SAMPLE_STATUS[int(df["status"])] == "converged" and df["iterations"] > 1


def test_every_sample_runs_with_one_blas_thread_and_restores_it():
    """Inside a sample (seen from the solver's call) every BLAS library has
    one thread; after it, the count the process had (here 2) is back."""
    from threadpoolctl import threadpool_info, threadpool_limits

    c = controller(mode="rti")
    seen = []
    real = c.sqp.solve

    def spy(*a, **k):
        seen.append(
            [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
        )
        return real(*a, **k)

    c.sqp.solve = spy
    with threadpool_limits(limits=2, user_api="blas"):
        step(c, np.array([0.3, 0.0, 0.3, 0.0]))
        after = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    assert seen and all(n == 1 for s in seen for n in s)
    assert after and all(n == 2 for n in after)


def test_no_garbage_collection_inside_a_sample_and_the_collector_restored():
    """Inside a sample (seen from the solver's call) Python's cyclic
    collector is off; after it, it is on again, or stays off if the caller
    had it off."""
    import gc

    c = controller(mode="rti")
    seen = []
    real = c.sqp.solve

    def spy(*a, **k):
        seen.append(gc.isenabled())
        return real(*a, **k)

    c.sqp.solve = spy
    assert gc.isenabled()
    step(c, np.array([0.3, 0.0, 0.3, 0.0]))
    assert seen == [False] and gc.isenabled()
    gc.disable()
    try:
        step(c, np.array([0.3, 0.0, 0.3, 0.0]))
        assert seen == [False, False] and not gc.isenabled()
    finally:
        gc.enable()


def _run_on(diagram, parts, s, T):
    """One simulation of the closed loop `diagram` of scenario s over
    [0, T] in a fresh Simulator and Context; the logged plant states."""
    from drake_ofnmpc.systems.diagrams import restart_at_samples

    sim = _started(diagram, parts, s)
    restart_at_samples(sim, s.controller.delta, T)
    return parts["state_logger"].FindLog(sim.get_context()).data().T.copy()


def _started(diagram, parts, s, context=None):
    """A fresh Simulator of the closed loop `diagram` of scenario s, at its
    initial state, initialised; on `context` (reset to the defaults, its
    state log emptied) if given, else on a new Context."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    if context is not None:
        context.SetTime(0.0)
        diagram.SetDefaultContext(context)
        parts["state_logger"].FindMutableLog(context).Clear()
    sim = Simulator(diagram, context) if context is not None else Simulator(diagram)
    ApplySimulatorConfig(s.simulator, sim)
    from drake_ofnmpc.systems.diagrams import set_initial_state

    set_initial_state(s, parts, sim.get_mutable_context())
    sim.Initialize()
    return sim


@pytest.mark.parametrize(
    "name, mode",
    [
        ("output_feedback", "converged"),
        ("output_feedback", "rti"),
        ("two_link_output_feedback", "converged"),
    ],
)
def test_a_diagram_run_twice_repeats_itself_exactly(name, mode):
    """Two simulations of one diagram, one after the other, and a run again
    on the first one's Context, give the same trajectory bit for bit:
    nothing a run leaves in the controller or its Context (the
    line search's penalty parameter, the active-set guesses, the rti
    preparation) reaches the next. Measured before: 7.3e-5 (two-link,
    converged: the penalty parameter carried over) and 1e-8 / 3.8e-11 on
    the single link (the active-set guesses)."""
    from drake_ofnmpc.systems.diagrams import build_closed_loop

    s = load_scenario(name, [f"controller.mode={mode}", *unlimited(mode)])
    diagram, parts = build_closed_loop(s)
    from drake_ofnmpc.systems.diagrams import restart_at_samples

    a = _run_on(diagram, parts, s, 0.3)
    b = _run_on(diagram, parts, s, 0.3)
    np.testing.assert_array_equal(a, b)
    # and a run again on the same Context, reset and initialised afresh
    sim = _started(diagram, parts, s)
    restart_at_samples(sim, s.controller.delta, 0.3)
    sim = _started(diagram, parts, s, sim.get_mutable_context())
    restart_at_samples(sim, s.controller.delta, 0.3)
    c = parts["state_logger"].FindLog(sim.get_context()).data().T
    np.testing.assert_array_equal(c, a)


@pytest.mark.parametrize("mode", ["converged", "rti"])
def test_two_simulators_of_one_diagram_share_nothing(mode):
    """Two Simulators of one diagram advanced in turn, sample by sample,
    each give the trajectory of a run alone bit for bit, and each Context
    holds its own sample records: the records, the active-set guesses and
    the rti preparation live in the Context (a per-Context cache entry),
    not in the controller. (Kept in the controller, the records of both
    runs interleave, and the guesses of one run steer the other's QPs.)"""
    from drake_ofnmpc.systems.diagrams import build_closed_loop

    s = load_scenario("output_feedback", [f"controller.mode={mode}", *unlimited(mode)])
    diagram, parts = build_closed_loop(s)
    alone = _run_on(diagram, parts, s, 0.2)
    delta = s.controller.delta
    sims = [_started(diagram, parts, s) for _ in range(2)]
    # the second one starts 3 samples later, so the two plans differ
    for k in range(1, 4):
        sims[0].AdvanceTo(k * delta)
        sims[0].get_mutable_integrator().Initialize()
    for k in range(1, 21):
        for i, sim in enumerate(sims):
            t = min(k + 3 * (1 - i), 20) * delta
            if t > sim.get_context().get_time():
                sim.AdvanceTo(t)
                sim.get_mutable_integrator().Initialize()
    ctrl = parts["controller"]
    for sim in sims:
        X = parts["state_logger"].FindLog(sim.get_context()).data().T
        np.testing.assert_array_equal(X, alone)
        times = [r.t for r in ctrl.solve_log(sim.get_context())]
        np.testing.assert_allclose(times, delta * np.arange(20), rtol=0, atol=1e-12)


def test_terminal_ingredients_are_shared_per_model_and_weights_not_beyond():
    """Two controllers of one model and config get equal terminal
    ingredients, each its own copy; another Q gives other ones."""
    a, b = controller(), controller()
    assert a.terminal is not b.terminal
    np.testing.assert_array_equal(a.terminal.P, b.terminal.P)
    assert a.terminal.alpha == b.terminal.alpha
    a.terminal.alpha = -1.0  # a copy: the other controller's is untouched
    assert b.terminal.alpha > 0 and controller().terminal.alpha > 0
    other = NmpcController(ControllerConfig(Q=(2 * np.eye(4)).tolist()), MODEL)
    assert np.abs(other.terminal.P - b.terminal.P).max() > 1e-3
