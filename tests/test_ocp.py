"""The OCP description (control/ocp.py): what it accepts, and that every
solver of it solves the problem it describes — per-component asymmetric
state bounds, a side without a bound, a softened subset of components, L2
slack weights — checked against Ipopt on the NLP of the same description
(the independent reference) and against the bounds themselves."""

import dataclasses
import math

import numpy as np
import pytest
from ocps import ipopt

from drake_ofnmpc import (
    ControllerConfig,
    ManipulatorParams,
    NlpOcpSolver,
    OcpDescription,
    OcpResult,
    PredictionModel,
    RtiSolver,
    SolveStatus,
    SqpSolver,
    TerminalSet,
    compute_terminal_ingredients,
)
from drake_ofnmpc.control.transcription import MultipleShootingOCP

MODEL = PredictionModel.for_manipulator(ManipulatorParams())
TI = compute_terminal_ingredients(MODEL, np.eye(4), [[1.0]], 20.0, [1.5] * 4)
X0 = np.array([0.9, 0.0, 0.9, 0.0])  # Table 3.2's X(0): velocities go negative


def describe(**kw):
    base = dict(
        model=MODEL,
        Q=np.eye(4),
        R=[[1.0]],
        horizon=0.2,
        nodes=20,
        u_lower=[-20.0],
        u_upper=[20.0],
        terminal_penalty=TI.P,
    )
    base.update(kw)
    return OcpDescription(**base)


def both(d, x0=X0):
    """(SQP result, Ipopt result) of description d from x0."""
    ocp = MultipleShootingOCP(d)
    # tol 5e-7 as in tests/test_sqp.py (Clarabel's accuracy where slacks
    # are positive leaves steps of up to 4e-8 at the fixed point)
    sq = SqpSolver(ocp).solve(x0, None, 50, 5e-7)
    ip = ipopt(ocp, {"bound_relax_factor": 0.0}).solve(x0)
    return ocp, sq, ip


def test_asymmetric_state_bounds_bind_on_their_own_side():
    """Velocities bounded below at −0.4 (above at 3): the link and rotor
    velocities of the plan from X(0) = (0.9, 0, 0.9, 0) reach −0.4 and stay
    above it; Ipopt on the same description agrees (cost 1e-6 relative, as
    in tests/test_sqp.py); the symmetric box ±1.5 gives a cheaper plan
    whose velocities go below −0.4, so the bound is what shaped it."""
    lo, hi = [-1.5, -0.4, -1.5, -0.4], [1.5, 3.0, 1.5, 3.0]
    d = describe(x_lower=lo, x_upper=hi)
    ocp, sq, ip = both(d)
    assert sq.success and ip.success and sq.hard_feasible
    X = sq.X[1:]
    assert X[:, [1, 3]].min() == pytest.approx(-0.4, abs=1e-6)
    assert (X >= np.array(lo) - 1e-7).all() and (X <= np.array(hi) + 1e-7).all()
    np.testing.assert_allclose(sq.cost, ip.cost, rtol=1e-6)
    np.testing.assert_allclose(sq.U, ip.U, rtol=0, atol=5e-4)
    _, wide, _ = both(describe(x_lower=[-1.5] * 4, x_upper=[1.5] * 4))
    assert wide.X[1:, [1, 3]].min() < -0.5 and wide.cost < sq.cost


def test_a_side_without_a_bound_is_not_a_constraint():
    """x_upper = +inf on every component and x_lower = −0.4 on the
    velocities gives the same solution as the finite upper bounds that never
    bind (3.0), to the solvers' accuracy."""
    inf = math.inf
    lo = [-inf, -0.4, -inf, -0.4]
    _, a, ipa = both(describe(x_lower=lo, x_upper=[inf] * 4))
    _, b, _ = both(describe(x_lower=[-1.5, -0.4, -1.5, -0.4], x_upper=[3.0] * 4))
    assert a.success and ipa.success
    np.testing.assert_allclose(a.cost, ipa.cost, rtol=1e-6)
    np.testing.assert_allclose(a.cost, b.cost, rtol=1e-6)
    np.testing.assert_allclose(a.U, b.U, rtol=0, atol=5e-4)


@pytest.mark.parametrize("penalty", ["component", "group"])
def test_softened_subset_relaxes_only_its_components(penalty):
    """A hard problem made infeasible by the link velocity's lower bound
    −0.05 at every node from a state already moving at −0.3: softening
    component 1 only (component 3, the rotor velocity, bounded at −2 and
    hard) gives positive slacks on component 1 alone; the SQP (whose QPs
    then go to Clarabel) equals Ipopt on the same description, and the
    hard component's bound holds."""
    x0 = np.array([0.5, -0.3, 0.5, -0.3])
    lo, hi = [-1.5, -0.05, -1.5, -2.0], [1.5, 3.0, 1.5, 3.0]
    d = describe(
        x_lower=lo,
        x_upper=hi,
        soft_states=(1,),
        state_l1=[1e4, 50.0, 1e4, 1e4],
        penalty=penalty,
        terminal=TerminalSet(),
    )
    ocp, sq, ip = both(d, x0)
    assert sq.success and ip.success
    assert not sq.hard_feasible and sq.max_slack > 1e-3
    slacks = sq.z[ocp.layout.state_slacks]
    per_node = 1
    assert slacks.size == ocp.N * per_node
    viol = np.maximum(lo[1] - sq.X[1:, 1], 0.0)  # the softened violation
    np.testing.assert_allclose(slacks, viol, rtol=0, atol=1e-6)
    assert sq.X[1:, 3].min() >= -2.0 - 1e-7  # the hard one holds
    np.testing.assert_allclose(sq.cost, ip.cost, rtol=1e-6)
    np.testing.assert_allclose(sq.U, ip.U, rtol=0, atol=2e-2)


def test_l2_weight_shrinks_the_slacks_and_matches_ipopt():
    """With a small L1 weight (0.5) the plan violates the softened link
    velocity bound by more than the dynamics force (largest slack 0.63,
    the forced minimum being 0.44); adding w2 = 10 on s² brings it down
    (measured 0.46: asserted < 0.8 × the L1-only slack), the cost includes
    w2·Σs² (checked from the solution's own slacks and states), and the
    SQP equals Ipopt on the same description (cost 1e-6 relative)."""
    x0 = np.array([0.5, -0.3, 0.5, -0.3])
    kw = dict(
        x_lower=[-1.5, -0.05, -1.5, -2.0],
        x_upper=[1.5, 3.0, 1.5, 3.0],
        soft_states=(1,),
        state_l1=0.5,
        terminal=TerminalSet(),
    )
    _, l1, _ = both(describe(**kw), x0)
    ocp, l2, ip = both(describe(state_l2=10.0, **kw), x0)
    assert l2.success and ip.success
    s = l2.z[ocp.layout.slacks]
    X, U = l2.X, l2.U
    h = ocp.h
    w = np.full(ocp.N + 1, h)
    w[[0, -1]] = h / 2
    quad = sum(w[k] * X[k] @ X[k] for k in range(ocp.N + 1)) + X[-1] @ TI.P @ X[-1]
    quad += h * float((U**2).sum())
    assert l2.cost == pytest.approx(
        quad + 0.5 * s.sum() + 10.0 * (s**2).sum(), rel=1e-9
    )
    assert l2.max_slack < 0.8 * l1.max_slack
    np.testing.assert_allclose(l2.cost, ip.cost, rtol=1e-6)


def test_l2_weight_on_a_soft_terminal_ellipsoid_matches_ipopt():
    """The soft terminal ellipsoid (unreachable from X(0) within Tp: slack
    ~2) with w1 = 1 and w2 = 10: the condensed path cannot take this step
    (w1·s + w2·s² is not its w1·max(0, g)), the QP solver does, the slack
    is smaller than with L1 alone, and the result equals Ipopt (cost 1e-6
    relative)."""
    ell = TerminalSet("ellipsoid", P=TI.P, alpha=TI.alpha)
    kw = dict(terminal=ell, soft_terminal=True, terminal_l1=1.0)
    _, lin, _ = both(describe(**kw))
    ocp, sq, ip = both(describe(terminal_l2=10.0, **kw))
    assert sq.success and ip.success and sq.qp_solver_calls == sq.iterations
    assert lin.max_slack > 1.0 and 0 < sq.max_slack < lin.max_slack
    np.testing.assert_allclose(sq.cost, ip.cost, rtol=1e-6)


def test_every_solver_has_one_interface():
    """NLP, SQP and RTI all take (x0, guess) and return an OcpResult whose
    status is a SolveStatus: the NLP and the SQP converge to the same plan
    (inputs to 5e-4, as in tests/test_sqp.py), one RTI step from the held
    state is an rti_step; an invalid state is refused the same way by all."""
    ocp = MultipleShootingOCP(describe(x_lower=[-1.5] * 4, x_upper=[1.5] * 4))
    results = {}
    for solver, want in (
        (NlpOcpSolver(ocp), SolveStatus.CONVERGED),
        (SqpSolver(ocp, max_iterations=50), SolveStatus.CONVERGED),
        (RtiSolver(ocp), SolveStatus.RTI_STEP),
    ):
        res = solver.solve(X0, None)
        assert isinstance(res, OcpResult) and res.status is want and res.success
        results[type(solver).__name__] = res
        bad = solver.solve([math.nan] * 4, None)
        assert bad.status is SolveStatus.INVALID_INITIAL_STATE and not bad.usable
    np.testing.assert_allclose(
        results["SqpSolver"].U, results["NlpOcpSolver"].U, rtol=0, atol=5e-4
    )
    capped = SqpSolver(ocp, max_iterations=2).solve(X0, None)
    assert capped.status is SolveStatus.ITERATION_CAP and capped.usable


def test_description_is_frozen_and_replace_validates_again():
    d = describe(x_lower=[-1.5] * 4, x_upper=[1.5] * 4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.nodes = 10
    with pytest.raises(ValueError, match="read-only"):
        d.u_upper[0] = 5.0
    with pytest.raises(ValueError, match="OcpDescription.nodes = 0"):
        dataclasses.replace(d, nodes=0)
    with pytest.raises(ValueError, match=r"OcpDescription.u_lower = \[1.0\]"):
        dataclasses.replace(d, u_lower=[1.0])


def test_from_config_reads_every_bound_and_softening():
    """A config with per-component state bounds, a softened subset, and an
    L2 weight gives the description that says so; a component without a
    bound (±inf on both sides) is never softened."""
    inf = math.inf
    cfg = ControllerConfig(
        x_lower=[-1.0, -2.0, -inf, -4.0],
        x_upper=[1.5, 2.5, inf, 4.5],
        soft_state_components=[1, 2],
        slack_l2_weight=7.0,
        state_slack_weight=30.0,
        terminal_slack_weight=40.0,
        terminal_set="ellipsoid",
        u_lower=[-3.0],
        u_upper=[12.0],
    )
    cfg.validate(4, 1)
    d = OcpDescription.from_config(cfg, MODEL, TI)
    np.testing.assert_array_equal(d.x_lower, [-1.0, -2.0, -inf, -4.0])
    np.testing.assert_array_equal(d.x_upper, [1.5, 2.5, inf, 4.5])
    assert d.soft_states == (1,) and d.hard_states == (0, 3)
    assert d.state_l1[1] == 30.0 and d.state_l2[1] == 7.0
    assert d.terminal_l1 == 40.0 and d.terminal_l2 == 7.0 and d.soft_terminal
    assert d.terminal.kind == "ellipsoid" and d.terminal.alpha == TI.alpha
    np.testing.assert_array_equal([d.u_lower[0], d.u_upper[0]], [-3.0, 12.0])


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("x_lower", [-1.0, -1.0, 0.2, -1.0], "must be < 0"),
        ("x_upper", [1.0, 1.0], "must have 4 entries"),
        ("x_upper", [1.0, math.nan, 1.0, 1.0], "must not be NaN"),
        ("soft_state_components", [0, 4], "distinct indices in 0 … 3"),
        ("soft_state_components", [1, 1], "distinct indices"),
        ("slack_l2_weight", -1.0, "must be a finite number in [0, 1e+08]"),
    ],
)
def test_config_refuses_bad_bounds_and_index_sets(field, value, needle):
    cfg = ControllerConfig(**{field: value})
    with pytest.raises(ValueError, match=f"ControllerConfig.{field} = ") as err:
        cfg.validate(4, 1)
    assert needle in str(err.value)


def test_a_budget_never_relabels_the_last_iteration():
    """With a clock that advances 1 s per reading and a budget of 0.5 s, the
    SQP stops after its first QP (status time_budget, usable), while the RTI,
    whose one QP is its whole solve, reports rti_step: the budget stops
    iterations that would follow, never the one that ends the solve."""
    ocp = MultipleShootingOCP(describe(x_lower=[-1.5] * 4, x_upper=[1.5] * 4))

    ticks = iter(range(1, 10**6))

    def slow_clock():
        return float(next(ticks))

    sqp = SqpSolver(ocp, max_iterations=50, clock=slow_clock)
    a = sqp.solve(X0, None, time_budget=0.5)
    assert a.status is SolveStatus.TIME_BUDGET and a.usable and a.iterations == 1
    rti = RtiSolver(ocp, clock=slow_clock)
    b = rti.solve(X0, None, time_budget=0.5)
    assert b.status is SolveStatus.RTI_STEP and b.success
    np.testing.assert_array_equal(a.z, b.z)  # the same first QP
