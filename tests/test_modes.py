"""The solve modes (converged, sqp, rti) on both thesis scenarios, closed loop.

The fast modes against the converged one (the README's agreement targets,
max |Δx1| ≤ 1e-3 and max |Δu| ≤ 0.2, are reported by benchmarks/nmpc.py;
here each bound is ≥ 10× the value measured); soft constraints and
fallbacks behave alike in every mode; the condensed QP path gives the same
loop as Clarabel alone.
"""

import functools

import numpy as np
import pytest
from budget import UNLIMITED, unlimited

from drake_ofnmpc import SAMPLE_STATUS, load_scenario, simulate
from drake_ofnmpc.studies.analysis import closed_loop_cost
from drake_ofnmpc.systems.diagrams import make_controller

SCENARIOS = ("state_feedback", "output_feedback")
MODES = ("converged", "sqp", "rti")


@functools.cache
def run(name, mode, *extra):
    budget = unlimited(mode)  # (tests/budget.py)
    return simulate(load_scenario(name, [f"controller.mode={mode}", *budget, *extra]))


# Measured (2-core x86-64, drake 1.51.1), max |Δx1|, max |Δu|, relative Δcost
# against converged: rti 2.5e-5, 0.038, 2.6e-4 (state feedback) and 1.2e-5,
# 0.0052, 2.4e-5 (output feedback); bounds ≥ 10× those.
RTI_BOUNDS = {
    "state_feedback": (2.5e-4, 0.4, 4e-3),
    "output_feedback": (1.2e-4, 0.06, 4e-3),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_rti_agrees_with_converged(name):
    ref, r = run(name, "converged"), run(name, "rti")
    dx, du, dc = RTI_BOUNDS[name]
    assert len(r.t) == len(ref.t)
    assert np.abs(r.X[:, 2] - ref.X[:, 2]).max() <= dx
    assert np.abs(r.u_samples - ref.u_samples).max() <= du
    assert closed_loop_cost(r) == pytest.approx(closed_loop_cost(ref), rel=dc)
    status = {SAMPLE_STATUS[int(c)] for c in r.diag("status")}
    assert status <= {"converged", "rti_step"} and r.diag("success").all()
    assert (r.diag("fallback") == 0).all()


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_sqp_mode_without_time_budget_equals_converged(name):
    """sqp mode (≤ 10 iterations) with an unbounded time budget: every sample
    converges within the cap (iterations ≤ 5 here), so the loop is the
    converged one to the step tolerance 1e-8 (derived bound: 1e-7; measured:
    identical). With the default budget of δ the result depends on the
    machine's speed (status time_budget), so that is not compared."""
    ref = run(name, "converged")
    r = run(name, "sqp")
    np.testing.assert_allclose(r.X, ref.X, rtol=0, atol=1e-7)
    np.testing.assert_allclose(r.u_samples, ref.u_samples, rtol=0, atol=1e-6)
    assert r.diag("success").all()


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
@pytest.mark.parametrize("mode", MODES)
def test_soft_constraints_in_every_mode(name, mode):
    """The thesis's initial states make the hard problem infeasible: every
    mode solves the soft problem, flags it, and reaches hard feasibility.
    (sqp mode with a budget the machine's speed never reaches: under δ its
    cold start may stop at the budget, by design.)"""
    r = run(name, mode)
    hard = r.diag("hard_feasible")
    assert hard[0] == 0 and r.diag("max_slack")[0] > 1e-3
    assert r.diag("success")[0] == 1
    first = int(np.argmax(hard > 0))
    assert first > 0 and hard[first:].all()
    assert r.t_samples[first] < 0.5
    # the solver's own inputs respect the bound (QP feasibility tolerance)
    assert np.nanmax(r.diag("max_abs_u_plan")) <= 20.0 + 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
def test_fallback_in_every_mode(mode):
    """Injected solver failures on [0.5, 0.8): the shifted plan, then the
    saturated LQR law; finite bounded inputs; the loop still converges."""
    r = run(
        "output_feedback",
        mode,
        "faults.solver_failure_start=0.5",
        "faults.solver_failure_end=0.8",
        "duration=2.0",
    )
    window = (r.t_samples >= 0.5 - 1e-9) & (r.t_samples < 0.8 - 1e-9)
    fb = r.diag("fallback")
    c = r.scenario.controller
    # derived: (0.8 − 0.5)/δ samples in the window; the last plan's input
    # k·shift is available for ages k = 1 … N/shift − 1, then the LQR law
    assert window.sum() == round(0.3 / c.delta)
    life = c.N // c.shift - 1
    assert (r.diag("success")[window] == 0).all()
    assert (fb[window][:life] == 1).all() and (fb[window][life:] == 2).all()
    assert (fb[~window] == 0).all()
    assert {SAMPLE_STATUS[int(k)] for k in r.diag("status")[window]} == {
        "injected_failure"
    }
    assert np.isfinite(r.u_samples).all()
    assert np.linalg.norm(r.X[-1]) < 0.05


@pytest.mark.slow
def test_condensed_qp_setting_gives_the_same_loop():
    """controller.condensed_qp=false (every QP in Clarabel) and the default
    give the same output-feedback loop, to Clarabel's accuracy."""
    a = run("output_feedback", "rti", "duration=1.0")
    b = run("output_feedback", "rti", "duration=1.0", "controller.condensed_qp=false")
    calls = b.diag("qp_solver_calls")
    assert (
        calls[0] >= 1 and (calls[1:] == 1).all()
    )  # the cold start: SQP to convergence
    assert (a.diag("qp_solver_calls") == 0).mean() > 0.9
    np.testing.assert_allclose(a.u_samples, b.u_samples, rtol=0, atol=1e-4)
    np.testing.assert_allclose(a.X, b.X, rtol=0, atol=1e-5)


def test_condensed_path_equals_clarabel_on_the_loop():
    """The rti loop of Table 3.2 over 1 s with the condensed QP path (the
    default; its first samples violate the softened state box) and with
    every QP solved by Clarabel at tolerances 1e-12: the same inputs to the
    accuracy of Clarabel's interior point (at its defaults, 1e-8, the
    inputs that only the slack penalties pin down are off by 1e-5)."""
    s = load_scenario(
        "state_feedback", ["controller.mode=rti", UNLIMITED, "duration=1.0"]
    )
    ctrl = make_controller(s)
    xs = [np.array(s.X0, float)]
    plan, meta = ctrl.plan_and_meta(ctrl.CreateDefaultContext())
    tight = {
        k: 1e-12 for k in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio")
    }
    ctrl2 = make_controller(
        load_scenario(
            "state_feedback",
            [
                "controller.mode=rti",
                UNLIMITED,
                "duration=1.0",
                f"controller.solver_options={tight}",
            ],
        )
    )
    ctrl2.sqp.fast_path = False
    slack = 0.0
    plan2, meta2 = plan.copy(), meta.copy()
    for _ in range(60):
        x = xs[-1]
        u, plan, meta, d, *_ = ctrl.compute(x, plan, meta)
        u2, plan2, meta2, *_ = ctrl2.compute(x, plan2, meta2)
        np.testing.assert_allclose(u, u2, rtol=0, atol=1e-6)
        slack = max(slack, ctrl.ocp.slacks(plan).max())
        X, _ = ctrl.ocp.split(plan)
        xs.append(X[1])  # the model's own prediction: a nominal loop
    assert ctrl.sqp.fast_steps == 60 and ctrl.sqp.qp_solves == 0 and slack > 0.1
    assert ctrl2.sqp.fast_steps == 0


@pytest.mark.parametrize("name", SCENARIOS)
def test_rti_preparation_split_gives_the_same_loop(name):
    """The preparation/feedback split (controller.rti_preparation, the
    default) moves work between samples, not results: the rti loop with and
    without it is the same to round-off (the same functions on the same
    inputs, called at another time; measured: identical, bound 1e-12), and
    the feedback phase (X̂ to u) is part of the sample time reported next
    to it."""
    a = run(name, "rti", "duration=1.0")
    b = run(name, "rti", "duration=1.0", "controller.rti_preparation=false")
    np.testing.assert_allclose(a.u_samples, b.u_samples, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.X, b.X, rtol=0, atol=1e-12)
    for r in (a, b):
        fb, total = r.diag("feedback_time"), r.diag("sample_time")
        assert (fb > 0).all() and (fb <= total).all()


def test_rti_preparation_is_used_only_for_its_plan():
    """A preparation is kept for the plan the sample returned; a call with
    any other plan prepares afresh, so `compute` stays a function of its
    arguments: the same result as a new controller's."""
    from drake_ofnmpc.control.controller import RunMemory

    s = load_scenario("state_feedback", ["controller.mode=rti", UNLIMITED])
    c = make_controller(s)
    plan, meta = c.plan_and_meta(c.CreateDefaultContext())
    x = np.array([0.3, 0.1, 0.2, 0.0])
    mem = RunMemory(sqp=True)
    _, plan_a, meta_a, *_ = c.compute(x, plan, meta, memory=mem)  # cold solve
    _, plan_b, meta_b, *_ = c.compute(x * 0.9, plan_a, meta_a, memory=mem)
    assert mem.prep is not None and np.array_equal(mem.prep_plan, plan_b)
    x2 = x * 0.8
    u, plan_c, *_ = c.compute(x2, plan_a, meta_a, memory=mem)  # not the kept plan
    fresh = make_controller(s)
    u_f, plan_f, *_ = fresh.compute(x2, plan_a, meta_a)
    np.testing.assert_allclose(u, u_f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan_c, plan_f, rtol=0, atol=1e-12)
