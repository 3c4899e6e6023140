import numpy as np
import pytest
from ocps import ipopt, make_ocp
from pydrake.solvers import SolverOptions

from drake_ofnmpc import ManipulatorParams
from drake_ofnmpc.control.ocp import SolveStatus
from drake_ofnmpc.control.sqp import SqpSolver
from drake_ofnmpc.control.terminal import compute_terminal_ingredients
from drake_ofnmpc.control.transcription import TerminalSet
from drake_ofnmpc.models.interface import PredictionModel

MODEL = PredictionModel.for_manipulator(ManipulatorParams())

TIGHT_QP = {k: 1e-12 for k in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio")}
"""Clarabel's tolerances for a reference QP solution: at its defaults (1e-8)
a QP whose softened rows are violated is solved to ~1e-3 in the inputs that
only the linear slack penalties pin down (measured 4.5e-3); at 1e-12 to
1.6e-6."""


def terminal(kind):
    """(terminal ingredients of Table 3.2's weights, the TerminalSet `kind`)."""
    ti = compute_terminal_ingredients(MODEL, np.eye(4), [[1.0]], 20.0, [1.5] * 4)
    term = {
        "box": TerminalSet("box", box=np.array([0.5, 1.0, 0.5, 1.0])),
        "ellipsoid": TerminalSet("ellipsoid", P=ti.P, alpha=ti.alpha),
        "none": TerminalSet(),
    }[kind]
    return ti, term


@pytest.mark.parametrize("kind", ["box", "ellipsoid", "none"])
@pytest.mark.parametrize("x0", [[0.9, 0.0, 0.9, 0.0], [0.2, -0.3, 0.1, 0.4]])
def test_sqp_agrees_with_ipopt(kind, x0):
    ti, term = terminal(kind)
    ocp = table_3_2_ocp(term, ti.P)
    x0 = np.array(x0)
    ip = ipopt(ocp).solve(x0)
    # tol 5e-7: where slacks are positive every QP goes to Clarabel, whose
    # accuracy (~1e-8) leaves steps of up to 4e-8 at the fixed point
    # (measured from x0 = (0.9, 0, 0.9, 0), box and ellipsoid): ≥ 10× that.
    sq = SqpSolver(ocp).solve(x0, None, 50, 5e-7)
    assert ip.success and sq.success and sq.status == "converged"
    assert sq.max_defect < 1e-9  # measured 4e-15: RK4 defects at round-off
    # Both are KKT points of the same NLP. Measured: costs to 3.7e-8
    # relative (bound 1e-6); inputs to 4e-5 (bound 5e-4), but to 1.3e-3 from
    # X(0) with the ellipsoid, where positive slacks leave the L1 penalty
    # a flat direction in U (bound 2e-2 where slacks are positive).
    np.testing.assert_allclose(sq.cost, ip.cost, rtol=1e-6)
    flat = sq.max_slack > ocp.feasibility_tol
    np.testing.assert_allclose(sq.U, ip.U, rtol=0, atol=2e-2 if flat else 5e-4)


def table_3_2_ocp(term, P, **kw):
    """The OCP with Table 3.2's weights, bounds, Tp and N."""
    return make_ocp(MODEL, np.eye(4), [[1.0]], 0.2, 20, 20.0, [1.5] * 4, term, P, **kw)


def box_free_ocp():
    """No terminal set, no terminal penalty, QP only."""
    return table_3_2_ocp(TerminalSet(), None)


def test_rti_step_from_converged_plan_stays_converged():
    ocp = box_free_ocp()
    sqp = SqpSolver(ocp)
    x0 = np.array([0.3, 0.0, 0.3, 0.0])
    conv = sqp.solve(x0, None, 50)
    rti = sqp.solve(x0, conv.z, 1)
    assert rti.iterations == 1
    np.testing.assert_allclose(rti.U, conv.U, rtol=0, atol=1e-8)


@pytest.mark.parametrize("fast_path", [True, False])
def test_guess_tail_state_does_not_enter_the_qp(fast_path):
    """The Gauss–Newton QP linearises interval k at (X_k, u_k): the last node
    of the warm start (simulated, or held) does not change the RTI step."""
    ocp = box_free_ocp()
    sqp = SqpSolver(ocp)
    sqp.fast_path = fast_path
    x0 = np.array([0.4, 0.1, 0.3, 0.0])
    z = sqp.solve(x0, None, 50).z
    x1 = ocp.split(z)[0][1] + 1e-3
    K = np.array([[1.0, 0.2, 2.0, 0.5]])
    a = ocp.shifted(z, 1, K, tail_states=True)
    b = ocp.shifted(z, 1, K, tail_states=False)
    assert np.abs(a - b).max() > 1e-4  # the guesses differ in X_N
    # ... and only there (b comes from the flat shift-by-one path)
    xN = slice(ocp.N * ocp.n, (ocp.N + 1) * ocp.n)
    np.testing.assert_array_equal(np.delete(a, np.r_[xN]), np.delete(b, np.r_[xN]))
    np.testing.assert_array_equal(b[xN], ocp.split(z)[0][-1])
    ra, rb = sqp.solve(x1, a, 1), sqp.solve(x1, b, 1)
    np.testing.assert_allclose(ra.z, rb.z, rtol=0, atol=1e-9)


@pytest.mark.parametrize("soft", [True, False])
@pytest.mark.parametrize("kind", ["box", "ellipsoid", "none"])
def test_condensed_qp_equals_clarabel_qp(kind, soft):
    """RTI steps from random states (many with active bounds): the condensed
    path (unconstrained or active set) and the full QP in Clarabel give the
    same step, to Clarabel's accuracy; the condensed path is taken for a
    good share of them (with active input bounds among them)."""
    ti, term = terminal(kind)
    ocp = table_3_2_ocp(term, ti.P, soft=soft)
    sqp = SqpSolver(ocp)
    ref = SqpSolver(ocp, qp_options=TIGHT_QP, fast_path=False)
    rng = np.random.default_rng(3)
    used = active = 0
    soft_cases, slack_rows = [], []
    ellipsoid = int(kind == "ellipsoid" and soft)  # its slack is the last
    for i in range(25):
        x = rng.uniform(-1.0, 1.0, 4) * (0.1 if i % 3 == 0 else 1.0)
        conv = sqp.solve(x, None, 50)
        x1 = x + rng.normal(0, 0.05, 4)
        z0 = ocp.shifted(conv.z, 1, ti.K, tail_states=False)
        f0, a0 = sqp.fast_steps, sqp.active_set_steps
        e0 = sqp.soft_terminal_steps + sqp.boundary_terminal_steps
        a = sqp.solve(x1, z0, 1)
        b = ref.solve(x1, z0, 1)
        if sqp.fast_steps > f0 and b.success:
            used += 1
            active += sqp.active_set_steps > a0
            slack = ocp.slacks(a.z)
            slack_rows.append(bool(slack[: slack.size - ellipsoid].clip(0).sum() > 0))
            if (
                sqp.soft_terminal_steps + sqp.boundary_terminal_steps > e0
                or slack_rows[-1]
            ):
                # a softened constraint violated (the ellipsoid, or state or
                # box rows by the bounded-multiplier active set): the
                # condensed step is the exact minimiser, so its cost is no
                # higher than Clarabel's (which is feasible for the same
                # QP); z only to the interior point's accuracy in the
                # cost's flat directions (eigenvalue ~h·R = 0.01 against
                # the 1e4-weighted slacks and cone): measured 9.7e-5 at
                # TIGHT_QP (the ellipsoid's), 1.6e-6 (state rows)
                soft_cases.append(i)
                assert a.cost <= b.cost * (1 + 1e-12) + 1e-12
                np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-3)
            else:
                # measured: z and U to 6.5e-9 at Clarabel's defaults
                np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-7)
            # measured 1.2e-11 relative at TIGHT_QP
            assert a.cost == pytest.approx(b.cost, rel=1e-9, abs=1e-10)
    # coverage: the comparison ran on the condensed path, and (without a
    # terminal set, where input bounds bind) on the active-set solver
    assert used >= 1
    if kind == "none":
        assert active >= 1
    if kind == "ellipsoid" and soft:  # the soft-ellipsoid branch was compared
        assert soft_cases
    if soft and kind != "ellipsoid":  # and slacks of the state (and box) rows
        assert any(slack_rows)  # from the condensed path


@pytest.mark.parametrize("kind", ["box", "ellipsoid", "none"])
def test_prepared_rti_step_equals_the_direct_one(kind):
    """`prepare(z0)` then `solve(x0, prepared=...)` (the RTI preparation and
    feedback phases) gives the direct `solve(x0, z0)` to the last bit, at
    states where the condensed step, the active-set solver and Clarabel are
    each taken (the 'group' softening, whose positive slacks the condensed
    path leaves to Clarabel)."""
    ti, term = terminal(kind)
    ocp = table_3_2_ocp(term, ti.P, penalty="group")
    direct, split = SqpSolver(ocp), SqpSolver(ocp)
    rng = np.random.default_rng(5)
    paths = set()
    for i in range(12):
        x0 = rng.uniform(-1.0, 1.0, 4) * (0.1, 0.3, 0.6)[i % 3]
        z0 = direct.solve(x0, None, 50).z
        split.solve(x0, None, 50)  # the same history (active-set guesses)
        x1 = x0 + rng.normal(0.0, 0.02, 4)
        before = (direct.active_set_steps, direct.qp_solves)
        a = direct.solve(x1, z0, 1, defect_check=False)
        b = split.solve(x1, None, 1, defect_check=False, prepared=split.prepare(z0))
        # the same functions on the same inputs (measured: bit-identical)
        np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-12)
        assert a.status == b.status and a.qp_solver_calls == b.qp_solver_calls
        if direct.active_set_steps > before[0]:
            paths.add("active set")
        paths.add("clarabel" if direct.qp_solves > before[1] else "condensed")
    assert paths == {"condensed", "active set", "clarabel"}


@pytest.mark.parametrize("penalty", ["component", "group"])
@pytest.mark.parametrize(
    "soft, weights",
    [
        ((False, True), (1e4, 1e4)),
        ((True, True), (1e4, 3e2)),
        ((True, False), (1e4, 1e4)),
    ],
)
def test_softening_per_constraint_group(soft, weights, penalty):
    """Each group (state box, terminal set) hard or soft with its own L1
    weight. From Table 3.2's X(0) the hard terminal box is unreachable: with
    it hard the problem is infeasible and no solver returns a usable
    solution; with it soft only its slack is positive. SQP and Ipopt agree
    on the same OCP (costs to 1e-6 relative, as in test_sqp_agrees_with_ipopt)
    and the cost charges each slack at its own group's weight: one slack
    per component (penalty 'component': N·n state slacks, n terminal ones)
    or one per node and one for the terminal box ('group')."""
    ti, term = terminal("box")
    ocp = table_3_2_ocp(term, ti.P, soft=soft, slack_weight=weights, penalty=penalty)
    x0 = np.array([0.9, 0.0, 0.9, 0.0])
    sq = SqpSolver(ocp).solve(x0, None, 50, 5e-7)
    ip = ipopt(ocp).solve(x0)
    if not soft[1]:
        assert not sq.usable and not sq.success
        assert not ip.success
        return
    assert sq.success and ip.success and not sq.hard_feasible
    np.testing.assert_allclose(sq.cost, ip.cost, rtol=1e-6)
    s = ocp.slacks(sq.z)
    per = ocp.n if penalty == "component" else 1
    n_state = ocp.N * per if soft[0] else 0
    assert s.size == n_state + per and s[n_state:].max() > 1e-3  # terminal used
    X, U = ocp.split(sq.z)
    if not soft[0]:  # the state box is hard: it holds exactly (QP tolerance)
        assert np.abs(X[1:]).max() <= 1.5 + 1e-7
    # the cost, recomputed here: trapezoid state cost, terminal penalty,
    # input cost, and w_state·Σ s_state + w_terminal·s_terminal
    h = ocp.h
    Qs = np.einsum("ij,jk,ik->i", X, np.eye(4), X)
    stage = h * (Qs[1:-1].sum() + 0.5 * (Qs[0] + Qs[-1])) + h * float((U**2).sum())
    cost = (
        stage
        + X[-1] @ ti.P @ X[-1]
        + weights[0] * s[:n_state].sum()
        + weights[1] * s[n_state:].sum()
    )
    assert sq.cost == pytest.approx(cost, rel=1e-9)


@pytest.mark.parametrize("penalty", ["component", "group"])
def test_the_condensed_certificate_is_the_softenings_own(penalty):
    """With a small L1 weight (w = 3: the state box's multipliers exceed
    it). 'group': the condensed path may return a hard solution only where
    the soft QP has zero slacks (the sum of a node's multipliers ≤ w), else
    Clarabel solves it, and both paths occur. 'component': the condensed
    path solves the soft QP itself (each row's multiplier bounded by w), or
    polishes Clarabel's solution of it, on every step, slacks included. Steps from states driven into the state
    box: condensed and Clarabel agree (cost to 1e-7 relative: Clarabel's
    accuracy) on every one."""
    ti, term = terminal("none")
    ocp = table_3_2_ocp(
        term,
        None,
        soft=(True, False),
        slack_weight=(3.0, 1e4),
        penalty=penalty,
    )
    sqp = SqpSolver(ocp)
    rng = np.random.default_rng(7)
    paths, positive = set(), False
    for _ in range(40):
        x = np.array([1.3, 2.0, 1.3, 2.0]) * rng.uniform(0.2, 1.1, 4)
        x *= rng.choice([-1.0, 1.0])
        z0 = ocp.compose(np.tile(x, (ocp.N + 1, 1)), np.zeros((ocp.N, 1)))
        f0, p0 = sqp.fast_steps, sqp.polished_steps
        sqp.fast_path = True
        a = sqp.solve(x, z0, 1)
        # (a Clarabel solution polished by the condensed solver counts as
        # condensed: the point is its exact KKT point)
        took = (
            "condensed" if sqp.fast_steps + sqp.polished_steps > f0 + p0 else "clarabel"
        )
        sqp.fast_path = False
        b = sqp.solve(x, z0, 1)
        assert a.usable and b.usable
        assert a.cost == pytest.approx(b.cost, rel=1e-7, abs=1e-9), took
        paths.add(took)
        positive |= took == "condensed" and ocp.slacks(a.z).max() > 1e-3
    if penalty == "group":
        assert paths == {"condensed", "clarabel"}
    else:
        assert paths == {"condensed"} and positive


@pytest.mark.parametrize("penalty", ["component", "group"])
def test_the_certificate_has_one_group_per_slack(penalty):
    """The condensed path's exact-penalty certificate sums, for each slack
    of the transcription, the multipliers of the rows that slack relaxes:
    one group per slack (N·n + n for 'component', N + 1 for 'group'), of 2
    rows (±, one component) or 2n rows (±, a node's or the box's n
    components), weighted by that slack's own weight."""
    ti, term = terminal("box")
    ocp = table_3_2_ocp(
        term,
        ti.P,
        soft=True,
        slack_weight=(7.0, 5.0),
        penalty=penalty,
    )
    sqp = SqpSolver(ocp)
    L = ocp.layout
    groups, weights = sqp._groups, sqp._group_w
    assert groups.shape[0] == L.state_slack_count + L.terminal_slack_count
    rows = (groups != 0).sum(axis=1)
    per = 2 if penalty == "component" else 2 * ocp.n
    assert (rows == per).all()
    np.testing.assert_array_equal(
        weights, [7.0] * L.state_slack_count + [5.0] * L.terminal_slack_count
    )


@pytest.mark.parametrize("kind", ["box", "none"])
def test_asymmetric_input_bounds_bind_where_they_are(kind):
    """u ∈ [−3, 12] (asymmetric): from a state that wants a large negative
    torque, the SQP's plan sits on the lower bound −3 (not on −12 nor −20),
    Ipopt on the same description agrees (costs to 1e-6 relative, as in
    test_sqp_agrees_with_ipopt), and the condensed path gives Clarabel's
    step; the same problem with [−20, 20] has a different, cheaper plan."""
    ti, term = terminal(kind)
    x0 = np.array([0.3, 0.0, 0.3, 2.0])  # the rotor spinning: brake it
    ocp = make_ocp(
        MODEL, np.eye(4), [[1.0]], 0.2, 20, ([-3.0], [12.0]), [1.5] * 4, term, ti.P
    )
    sq = SqpSolver(ocp).solve(x0, None, 50, 5e-7)
    ip = ipopt(ocp).solve(x0)
    assert sq.success and ip.success
    assert sq.U.min() == pytest.approx(-3.0, abs=1e-7) and sq.U.max() <= 12.0 + 1e-7
    np.testing.assert_allclose(sq.cost, ip.cost, rtol=1e-6)
    np.testing.assert_allclose(
        sq.U, ip.U, rtol=0, atol=2e-2 if sq.max_slack > 1e-5 else 5e-4
    )
    sym = make_ocp(MODEL, np.eye(4), [[1.0]], 0.2, 20, 20.0, [1.5] * 4, term, ti.P)
    wide = SqpSolver(sym).solve(x0, None, 50, 5e-7)
    assert wide.U.min() < -3.5 and wide.cost < sq.cost
    # the condensed path (active lower bounds) against Clarabel, one RTI step
    sqp = SqpSolver(ocp)
    z0 = ocp.shifted(sq.z, 1, ti.K, tail_states=False)
    x1 = x0 + np.array([0.01, -0.02, 0.0, 0.03])
    a = sqp.solve(x1, z0, 1)
    b = SqpSolver(ocp, qp_options=TIGHT_QP, fast_path=False).solve(x1, z0, 1)
    assert a.cost == pytest.approx(b.cost, rel=1e-9)
    np.testing.assert_allclose(a.U, b.U, rtol=0, atol=2e-5)  # TIGHT_QP's accuracy


def test_per_channel_bounds_of_a_two_input_model():
    """The two-link arm (m = 2) with u1 ∈ [−2, 5] and u2 ∈ [−6, 1]: each
    channel of the plan stays within its own bounds and reaches the ones
    that bind, to the QP's tolerance; Ipopt agrees on the cost."""
    from drake_ofnmpc.models.two_link import two_link_model

    model = two_link_model().prediction_model()
    n = model.n
    # only P is used (no terminal set): a given level skips the certificate
    ti = compute_terminal_ingredients(
        model, np.eye(n), np.eye(2), ([-2.0, -6.0], [5.0, 1.0]), alpha=1.0
    )
    ocp = make_ocp(
        model,
        np.eye(n),
        np.eye(2),
        0.2,
        20,
        ([-2.0, -6.0], [5.0, 1.0]),
        None,
        TerminalSet(),
        ti.P,
    )
    x0 = np.array([0.2, -0.2, 0.0, 0.0, 0.2, -0.2, 2.0, -2.0])  # rotors spinning
    sq = SqpSolver(ocp).solve(x0, None, 50, 5e-7)
    ip = ipopt(ocp).solve(x0)
    assert sq.success and ip.success
    U = sq.U.reshape(-1, 2)
    assert (U[:, 0] >= -2 - 1e-7).all() and (U[:, 0] <= 5 + 1e-7).all()
    assert (U[:, 1] >= -6 - 1e-7).all() and (U[:, 1] <= 1 + 1e-7).all()
    assert U[:, 0].min() == pytest.approx(-2.0, abs=1e-7)  # θ1' > 0: braked
    assert U[:, 1].max() == pytest.approx(1.0, abs=1e-7)  # θ2' < 0: braked
    np.testing.assert_allclose(sq.cost, ip.cost, rtol=1e-6)


@pytest.mark.parametrize(
    "x0", [[0.9, 0.0, 0.9, 0.0], [0.2, -0.3, 0.1, 0.4], [1.4, 2.0, -1.0, 3.0]]
)
def test_line_search_reaches_ipopts_solution_and_never_raises_the_merit(x0):
    """With the merit line search on, from the held-state guess (it meets
    X_0 = x0, so every step is searched): the accepted merits never rise
    at a fixed μ, and the solve ends at Ipopt's KKT point of the same NLP
    (cost to 1e-6 relative, as the full-step SQP in
    test_sqp_agrees_with_ipopt)."""
    ti, term = terminal("ellipsoid")
    ocp = table_3_2_ocp(term, ti.P)
    x0 = np.array(x0)
    ip = ipopt(ocp).solve(x0)
    sqp = SqpSolver(ocp)
    sqp.globalize = True
    sqp.trace = []
    sq = sqp.solve(x0, None, 100, 5e-7)
    assert ip.success and sq.success and sq.status == "converged", sq.status
    assert sq.cost == pytest.approx(ip.cost, rel=1e-6)
    assert sqp.trace, "the line search ran"
    for (_, _, _, a, mu_a), (_, _, _, b, mu_b) in zip(sqp.trace, sqp.trace[1:]):
        if mu_a == mu_b:
            assert b <= a * (1 + 1e-11) + 1e-11


@pytest.mark.parametrize(
    "x0",
    [
        [0.458, -0.503, -3.431, -5.0, 0.49, -0.52, 0.401, -0.272],
        [0.458, -0.499, -3.014, -4.095, 0.495, -0.524, 0.588, -0.417],
    ],
)
def test_line_search_converges_where_full_steps_cycle(x0):
    """Two states the two-link arm's output feedback meets while its
    estimates peak (velocity estimates saturated near −5; the hard problem
    far from feasible, slacks ~1e3, cost ~1e7). From the LQR rollout the
    full-step SQP cycles to the cap (100 iterations); with the merit line
    search it converges to Ipopt's KKT point of the same NLP (costs to 1e-8
    relative: measured 3e-10 and 7e-10, the cost's round-off at 1e7 being
    ~1e-10) with defects at round-off (bound 1e-8; measured 1e-12)."""
    from drake_ofnmpc import load_scenario
    from drake_ofnmpc.systems.diagrams import make_controller

    ctrl = make_controller(load_scenario("two_link_output_feedback"))
    x0 = np.array(x0)
    z0 = ctrl.lqr_rollout(x0)
    full = SqpSolver(ctrl.ocp, max_iterations=100, line_search=False)
    cyc = full.solve(x0, z0)
    assert cyc.status == "iteration_cap"
    ls = SqpSolver(ctrl.ocp, max_iterations=200, line_search=True)
    res = ls.solve(x0, z0, defect_check=True)
    ip = ipopt(ctrl.ocp, {"bound_relax_factor": 0.0, "tol": 1e-10}).solve(x0, z0)
    assert res.status == "converged" and ip.success
    assert res.max_defect < 1e-8
    assert res.cost == pytest.approx(ip.cost, rel=1e-8)
    assert ls.damped_steps > 0  # the line search did shorten steps


def test_clarabel_solutions_are_polished_to_the_exact_kkt_point():
    """A QP that goes to Clarabel (here by the hint that skips the
    condensed attempt) comes back polished: the condensed solver, started
    from the rows Clarabel's point holds and violates, returns the exact
    solution, equal to the condensed path's own to round-off (bound 1e-10;
    Clarabel's raw point is off by more than 1e-7 in the inputs that only
    the slack penalties pin down)."""
    ti, term = terminal("box")
    ocp = table_3_2_ocp(term, ti.P, soft=True)
    x0 = np.array([1.3, 2.0, 1.3, 2.0])  # beyond the state box: slacks > 0
    z0 = ocp.compose(np.tile(x0, (ocp.N + 1, 1)), np.zeros((ocp.N, 1)))
    direct = SqpSolver(ocp).solve(x0, z0, 1)
    hinted = SqpSolver(ocp)
    b = hinted.solve(x0, z0, 1, infeasible_hint=True)
    raw = SqpSolver(ocp, fast_path=False).solve(x0, z0, 1)
    assert hinted.qp_solves == 1 and hinted.polished_steps == 1
    assert ocp.slacks(direct.z).max() > 0.1
    np.testing.assert_allclose(b.z, direct.z, rtol=0, atol=1e-10)
    assert b.cost == pytest.approx(direct.cost, rel=1e-12)
    assert np.abs(raw.z - direct.z).max() > 1e-7


def test_the_qp_solvers_info_lines_stay_off_the_console(caplog):
    """Drake's INFO line for a QP the SQP retries ("Clarabel returns
    NumericalError") is held back while the QP solver runs; a warning is
    not, and the 'drake' logger's level is restored after."""
    import logging

    ti, term = terminal("box")
    ocp = table_3_2_ocp(term, ti.P, soft=True)
    sqp = SqpSolver(ocp, fast_path=False)  # every QP goes to the QP solver
    real = sqp._solver

    class Talking:
        def Solve(self, *args):
            logging.getLogger("drake").info("Clarabel returns NumericalError")
            logging.getLogger("drake").warning("a warning passes")
            return real.Solve(*args)

    sqp._solver = Talking()
    drake_log = logging.getLogger("drake")
    before = drake_log.level
    x0 = np.array([0.9, 0.0, 0.9, 0.0])
    with caplog.at_level(logging.INFO, logger="drake"):
        drake_log.setLevel(logging.INFO)
        res = sqp.solve(
            x0, ocp.compose(np.tile(x0, (ocp.N + 1, 1)), np.zeros((ocp.N, 1))), 1
        )
        assert drake_log.level == logging.INFO
    drake_log.setLevel(before)
    assert res.usable and sqp.qp_solves == 1
    said = [(r.levelno, r.getMessage()) for r in caplog.records if r.name == "drake"]
    assert (logging.WARNING, "a warning passes") in said
    assert not [m for lvl, m in said if lvl == logging.INFO]


# ------------------------------------------------------------ the budget
# Each test injects a clock (a list the test moves), so no assertion
# depends on the machine's speed.


def _soft_box_problem():
    """A QP step that needs dual active-set steps and, condensed or not,
    positive slacks: Table 3.2's OCP from beyond its softened state box."""
    ti, term = terminal("box")
    ocp = table_3_2_ocp(term, ti.P, soft=True)
    x0 = np.array([1.3, 2.0, 1.3, 2.0])
    z0 = ocp.compose(np.tile(x0, (ocp.N + 1, 1)), np.zeros((ocp.N, 1)))
    return ocp, x0, z0


class _Spy:
    """The QP solver, recording the time limit each call was given and
    solving without it (so that the result never depends on real time)."""

    def __init__(self, real, clock=None, cost=0.0):
        self.real, self.limits, self.clock, self.cost = real, [], clock, cost

    def solver_id(self):
        return self.real.solver_id()

    def Solve(self, prog, guess, options):
        mine = dict(options.options.get(self.real.solver_id().name(), {}))
        self.limits.append(mine.pop("time_limit", None))
        plain = SolverOptions()
        for k, v in mine.items():
            plain.SetOption(self.real.solver_id(), k, v)
        if self.clock is not None:
            self.clock[0] += self.cost  # what the call costs on the clock
        return self.real.Solve(prog, guess, plain)


def test_the_qp_solver_is_not_started_without_half_its_expected_time():
    """(Every QP to the QP solver: `fast_path=False`.) With 3 ms left and
    the QP solver expected to need 8 ms, the step that
    needs it is not started: the solve ends with status time_budget, no QP
    solved and nothing usable, and the expectation is discounted by
    QP_TIME_DECAY (so that one slow call cannot shut the QP solver out).
    With 5 ms left (more than half of 8) it runs and the solve succeeds."""
    ocp, x0, z0 = _soft_box_problem()
    now = [0.0]
    sqp = SqpSolver(ocp, clock=lambda: now[0], fast_path=False)
    sqp.memory.qp_solver_s = 0.008
    res = sqp.solve(x0, z0, 1, time_budget=0.003)
    assert res.status is SolveStatus.TIME_BUDGET and not res.usable
    assert res.iterations == 0 and sqp.qp_solves == 0
    assert sqp.memory.qp_solver_s == pytest.approx(0.008 * SqpSolver.QP_TIME_DECAY)
    sqp.memory.qp_solver_s = 0.008
    ok = sqp.solve(x0, z0, 1, time_budget=0.005)
    assert ok.usable and ok.status is SolveStatus.RTI_STEP and sqp.qp_solves == 1


def test_the_qp_solvers_own_time_limit_is_what_is_left_less_its_overhead():
    """(Every QP to the QP solver: `fast_path=False`.) Given its own limit
    (`qp_time_limit`), the QP solver gets half of what
    is left while its overhead is unmeasured, then what is left less
    QP_TIME_RESERVE times its expected overhead; without a budget, no limit;
    with an injected clock and the default setting, no limit either (its
    limit would count real seconds)."""
    ocp, x0, z0 = _soft_box_problem()
    now = [0.0]
    sqp = SqpSolver(ocp, clock=lambda: now[0], fast_path=False)
    assert sqp.qp_time_limit is False  # an injected clock
    spy = _Spy(sqp._solver)
    sqp._solver = spy
    sqp.solve(x0, z0, 1, time_budget=0.01)
    assert spy.limits == [None]
    sqp.qp_time_limit = True
    sqp.memory = type(sqp.memory)()
    sqp.solve(x0, z0, 1, time_budget=0.01)
    assert spy.limits[-1] == pytest.approx(0.005, rel=1e-12)
    over = sqp.memory.qp_overhead_s  # measured by that call (the clock is frozen)
    assert over is not None and over >= 0.0
    sqp.memory.qp_overhead_s = 0.001
    sqp.solve(x0, z0, 1, time_budget=0.01)
    expected = 0.01 - SqpSolver.QP_TIME_RESERVE * 0.001
    assert spy.limits[-1] == pytest.approx(expected, rel=1e-12)
    sqp.solve(x0, z0, 1)  # no budget
    assert spy.limits[-1] is None


def test_the_condensed_attempt_leaves_the_qp_solver_its_time(monkeypatch):
    """Each dual active-set step costs 1 ms on the injected clock and the QP
    solver is expected to need 4 ms: with a 10 ms budget the condensed
    attempt stops at 10 − 1.25·4 = 5 ms, and the QP solver (costing 3 ms)
    then solves the step within the budget. Without a budget the condensed
    attempt runs to its end and needs no QP solver."""
    import drake_ofnmpc.control.sqp as sqp_module

    ocp, x0, z0 = _soft_box_problem()
    now, steps = [0.0], [0]
    real = sqp_module.solve_dense_qp

    def costly(*args, stop=None, **kw):
        def paid():
            now[0] += 0.001
            steps[0] += 1
            return stop is not None and stop()

        return real(*args, stop=paid, **kw)

    monkeypatch.setattr(sqp_module, "solve_dense_qp", costly)
    free = SqpSolver(ocp, clock=lambda: now[0])
    a = free.solve(x0, z0, 1)
    assert a.usable and free.qp_solves == 0 and steps[0] > 5
    now[0], steps[0] = 0.0, 0
    sqp = SqpSolver(ocp, clock=lambda: now[0])
    sqp._solver = _Spy(sqp._solver, now, 0.003)
    sqp.memory.qp_solver_s = 0.004
    b = sqp.solve(x0, z0, 1, time_budget=0.01)
    assert steps[0] == 5 and sqp.qp_solves == 1
    assert b.usable and b.status is SolveStatus.RTI_STEP
    assert now[0] == pytest.approx(0.008, rel=1e-12)  # within the budget
    # the QP solver's solution, polished, is the condensed path's
    np.testing.assert_allclose(b.z, a.z, rtol=0, atol=1e-10)


def test_a_line_search_cut_by_the_budget_keeps_the_iterate():
    """The budget runs out during the first step's line search (the clock
    jumps past the deadline at the first merit evaluation): the step is not
    taken, since it was not shown to lower the merit, and the solve returns
    its starting iterate, usable, with status time_budget."""
    ocp, x0, _ = _soft_box_problem()
    x0 = np.array([0.9, 0.0, 0.9, 0.0])
    now = [0.0]
    sqp = SqpSolver(ocp, clock=lambda: now[0], line_search=True, max_iterations=50)
    real = sqp._merit_terms

    def late(z):
        now[0] = 1e9
        return real(z)

    sqp._merit_terms = late
    z0 = ocp.compose(np.tile(x0, (ocp.N + 1, 1)), np.zeros((ocp.N, 1)))
    res = sqp.solve(x0, z0, time_budget=1.0)
    assert res.status is SolveStatus.TIME_BUDGET and res.usable
    np.testing.assert_array_equal(res.z, z0)
    sqp._merit_terms = real
    now[0] = 0.0
    full = sqp.solve(x0, z0, time_budget=1.0)
    assert full.status is SolveStatus.CONVERGED and np.abs(full.z - z0).max() > 0.1


def test_measuring_the_qp_solvers_overhead_changes_no_solve():
    """`qp_timing` (what a controller measures at construction under a
    budget) calls the QP solver on the QP of a plan, twice, and leaves the
    solver as it was: no QP counted, its memory untouched, and the next
    solve bit for bit a fresh solver's."""
    ocp, x0, z0 = _soft_box_problem()
    sqp, fresh = SqpSolver(ocp, clock=lambda: 0.0), SqpSolver(ocp, clock=lambda: 0.0)
    before = dict(vars(sqp.memory))
    need, over = sqp.qp_timing(z0)
    # the frozen clock: the overhead is one iteration of the solver's own
    # clock, the expected time QP_ITERATIONS of them
    assert over > 0.0
    assert need == pytest.approx(SqpSolver.QP_ITERATIONS * over, rel=1e-12)
    assert sqp.qp_solves == 0 and vars(sqp.memory) == before
    a = sqp.solve(x0, z0, 1, infeasible_hint=True)
    b = fresh.solve(x0, z0, 1, infeasible_hint=True)
    np.testing.assert_array_equal(a.z, b.z)
