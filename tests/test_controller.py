import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_ofnmpc import (
    DIAGNOSTICS,
    ControllerConfig,
    ManipulatorParams,
    NmpcController,
    PredictionModel,
    load_scenario,
    simulate,
)

MODEL = PredictionModel.for_manipulator(ManipulatorParams())
X0 = np.array([0.9, 0.0, 0.9, 0.0])


def controller(**kw):
    return NmpcController(ControllerConfig(**kw), MODEL)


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
    assert c.get_name() == "nmpc"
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
    np.testing.assert_allclose(r.u_samples[0], u0, atol=1e-9)
    # Between samples the plant sees exactly the held value: re-simulating the
    # plant open loop with the sampled inputs reproduces X at the log times.
    from drake_ofnmpc.transcription import rk4_step

    x = X0.copy()
    for i in range(10):
        x = rk4_step(MODEL.f, x, r.u_samples[i], 0.01, 200)
        j = np.argmin(np.abs(r.t - r.t_samples[i + 1]))
        np.testing.assert_allclose(r.X[j], x, atol=1e-6)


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
    assert len(c.solve_log) == 2  # init at 0 and periodic at 0.01, not twice at 0


def test_input_bounds_and_predicted_state_bounds():
    c = controller()
    ctx = None
    rng = np.random.default_rng(5)
    for x in [X0, *rng.uniform(-1.4, 1.4, size=(6, 4))]:
        ctx, u, d = step(c, x, None)
        assert abs(u[0]) <= 20.0
        if d["hard_feasible"]:
            X, _ = c.plan_from_context(ctx)
            assert np.all(np.abs(X[1:]) <= 1.5 + 1e-6)
            assert np.all(np.abs(X[-1]) <= np.array([0.5, 1, 0.5, 1]) + 1e-6)


def test_thesis_initial_state_is_hard_infeasible_but_handled():
    ctx, u, d = step(controller(), X0)
    assert d["success"] == 1 and d["hard_feasible"] == 0 and d["max_slack"] > 0.1
    assert d["fallback"] == 0 and np.isfinite(u[0])


def test_warm_start_needs_no_more_iterations_than_cold():
    c = controller()
    ctx, _, _ = step(c, X0)
    X, _ = c.plan_from_context(ctx)
    for _ in range(5):
        x1 = X[1]
        ctx, _, warm = step(c, x1, ctx)
        _, _, cold = step(c, x1, None)
        assert warm["iterations"] <= cold["iterations"]
        X, _ = c.plan_from_context(ctx)


def test_clone_determinism():
    c = controller()
    ctx, _, _ = step(c, X0)
    clone = ctx.Clone()
    x = np.array([0.85, -0.4, 0.8, -1.0])
    a, ua, da = step(c, x, ctx)
    b, ub, db = step(c, x, clone)
    np.testing.assert_array_equal(ua, ub)
    clock = [DIAGNOSTICS.index(k) for k in ("sample_time", "feedback_time")]
    for g in range(a.num_discrete_state_groups()):
        va = a.get_discrete_state(g).CopyToVector()
        vb = b.get_discrete_state(g).CopyToVector()
        if g == int(c._diag_index):  # the diagnostics: wall clock aside
            va, vb = np.delete(va, clock), np.delete(vb, clock)
        np.testing.assert_array_equal(va, vb)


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
    np.testing.assert_allclose(u, c.lqr_input([0.3, 0.0, 0.3, 0.0]))
    assert abs(u[0]) <= 20 and np.isfinite(u[0])


def test_non_finite_state_uses_last_valid_one():
    c = controller()
    ctx, u_good, _ = step(c, np.array([0.3, 0.0, 0.3, 0.0]))
    ctx, u, d = step(c, np.array([np.nan, 0.0, np.inf, 0.0]), ctx)
    assert d["invalid_state"] == 1 and np.all(np.isfinite(u)) and abs(u[0]) <= 20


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
        np.testing.assert_allclose(uf, ur, atol=1e-3 if mode == "rti" else 1e-6)


def test_ipopt_solver_selectable():
    c = controller(solver="ipopt")
    _, u, d = step(c, np.array([0.3, 0.0, 0.3, 0.0]))
    _, u2, _ = step(controller(), np.array([0.3, 0.0, 0.3, 0.0]))
    assert d["success"] == 1
    np.testing.assert_allclose(u, u2, atol=1e-4)


def test_never_needs_snopt():
    """With SNOPT made unusable, everything still builds and solves."""
    code = """
import pydrake.solvers as s
class _No:
    def __init__(self, *a, **k):
        raise RuntimeError("SNOPT disabled for this test")
s.SnoptSolver = _No
import numpy as np
from drake_ofnmpc import ControllerConfig, ManipulatorParams, NmpcController
from drake_ofnmpc import PredictionModel, load_scenario, simulate
m = PredictionModel.for_manipulator(ManipulatorParams())
for solver in ("sqp", "ipopt"):
    c = NmpcController(ControllerConfig(solver=solver), m)
r = simulate(load_scenario("state_feedback"), duration=0.05)
assert r.diag("success").all()
print("ok")
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert "ok" in out.stdout
    import pathlib

    import drake_ofnmpc

    src = "".join(
        p.read_text() for p in pathlib.Path(drake_ofnmpc.__file__).parent.glob("*.py")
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
        NmpcController(dataclasses.replace(ControllerConfig(), **kw), MODEL)


def test_wrong_argument_types():
    with pytest.raises(ValueError, match="config"):
        NmpcController({"N": 20}, MODEL)
    with pytest.raises(ValueError, match="model"):
        NmpcController(ControllerConfig(), ManipulatorParams())


@pytest.mark.parametrize("tau", [0.01, 0.005])
def test_computation_delay_applies_u_late(tau):
    """u_i computed at t_i acts from t_i + τ; zero before the first one."""
    from drake_ofnmpc.transcription import rk4_step

    s = load_scenario("state_feedback", [f"controller.delay={tau}", "duration=0.1"])
    r = simulate(s)
    x = X0.copy()
    edges = sorted(set(np.round(np.concatenate([r.t_samples, r.t_applied]), 12)))
    edges = [e for e in edges if e <= 0.1] + [0.1]
    for a, b in zip(edges[:-1], edges[1:]):
        if b - a <= 0:
            continue
        u = r.u_at(np.array([a]))
        x = rk4_step(MODEL.f, x, u, b - a, 100)
    np.testing.assert_allclose(r.X[-1], x, atol=1e-6)
    assert r.u_at(np.array([0.0]))[0] == 0.0


def test_delay_compensation_predicts_the_state():
    c = controller(delay=0.01, delay_compensation=True)
    ref = controller()
    plan, meta = c.plan_and_meta(c.CreateDefaultContext())
    x = np.array([0.3, 0.1, 0.2, -0.1])
    u_during = np.array([3.0])
    u, *_ = c.compute(x, plan, meta, u_during)
    from drake_ofnmpc.transcription import rk4_step

    x_pred = rk4_step(MODEL.f, x, u_during, 0.01, 1)
    u_ref, *_ = ref.compute(x_pred, *ref.plan_and_meta(ref.CreateDefaultContext()))
    np.testing.assert_allclose(u, u_ref, atol=1e-9)
