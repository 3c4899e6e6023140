"""The NMPC against a reference controller that shares nothing with it: the
optimal control problem of docs/theory.md §2 posed here, directly, on a
`MathematicalProgram` from the thesis's equations (tests/reference.py),
with the terminal ingredients of §3 computed here by scipy, and solved by
Ipopt. The controller's converged mode (our SQP on the package's
transcription) must give the same first input and optimal cost."""

import numpy as np
import pytest
from pydrake.solvers import IpoptSolver, MathematicalProgram, SolverOptions
from reference import thesis_plant, thesis_plant_jacobian
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov

from drake_ofnmpc import NmpcController, load_scenario
from drake_ofnmpc.control.controller import DIAGNOSTICS


def qih_penalty(p, Q, R, kappa_fraction):
    """§3: K from the Riccati equation of the linearisation at 0, κ, and P
    from the Lyapunov equation of A_K + κI."""
    A = thesis_plant_jacobian(np.zeros(4), p.J_l, p.J_r, p.Mgl, p.k)
    B = np.array([[0.0], [0.0], [0.0], [1.0 / p.J_r]])
    S = solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ S)
    AK = A - B @ K
    kappa = kappa_fraction * -np.max(np.linalg.eigvals(AK).real)
    Ak = AK + kappa * np.eye(4)
    return solve_continuous_lyapunov(Ak.T, -(Q + K.T @ R @ K))


def reference_ocp(x0, scenario, penalty):
    with np.errstate(all="ignore"):  # numpy's object loops warn spuriously
        return _reference_ocp(x0, scenario, penalty)


def _reference_ocp(x0, scenario, penalty):
    """(u_0, optimal cost, max terminal slack) of §2's OCP: RK4 multiple
    shooting on N intervals, trapezoid state cost, exact input cost,
    X_N'PX_N, |u| ≤ u_max, the state box at nodes 1..N and the terminal
    box, softened with L1 weight w by one slack per constraint component
    (penalty 'component') or one per node and one for the terminal box
    ('group')."""
    c, p = scenario.controller, scenario.plant
    Q, R = np.array(c.Q, float), np.array(c.R, float)
    P = qih_penalty(p, Q, R, c.kappa_fraction)
    N, h, M = c.N, c.Tp / c.N, c.rk4_substeps
    xmax, box, w = np.array(c.x_max), np.array(c.terminal_box), c.slack_weight
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(N + 1, 4, "X")
    U = prog.NewContinuousVariables(N, 1, "U")
    per = 4 if penalty == "component" else 1
    s = prog.NewContinuousVariables(N, per, "s")
    sT = prog.NewContinuousVariables(per, "sT")

    def f(x, u):
        return np.array(thesis_plant(0.0, x, u, p.J_l, p.J_r, p.Mgl, p.k))

    for k in range(N):
        x, u, hh = X[k], U[k, 0], h / M
        for _ in range(M):
            k1 = f(x, u)
            k2 = f(x + hh / 2 * k1, u)
            k3 = f(x + hh / 2 * k2, u)
            k4 = f(x + hh * k3, u)
            x = x + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        for j in range(4):
            prog.AddConstraint(X[k + 1, j] - x[j] == 0)
    prog.AddBoundingBoxConstraint(x0, x0, X[0])
    prog.AddBoundingBoxConstraint(-c.u_max, c.u_max, U.reshape(-1))
    prog.AddBoundingBoxConstraint(0.0, np.inf, np.append(s.reshape(-1), sT))
    for k in range(1, N + 1):
        for j in range(4):
            sk = s[k - 1, j % per]
            prog.AddLinearConstraint(X[k, j] - sk <= xmax[j])
            prog.AddLinearConstraint(X[k, j] + sk >= -xmax[j])
    for j in range(4):
        prog.AddLinearConstraint(X[N, j] - sT[j % per] <= box[j])
        prog.AddLinearConstraint(X[N, j] + sT[j % per] >= -box[j])
    cost = 0
    for k in range(N):
        cost += h / 2 * (X[k] @ Q @ X[k] + X[k + 1] @ Q @ X[k + 1])
        cost += h * U[k] @ R @ U[k]
    prog.AddQuadraticCost(cost + X[N] @ P @ X[N], is_convex=True)
    prog.AddLinearCost(w * (s.sum() + sT.sum()))
    guess = np.zeros(prog.num_vars())
    prog.SetDecisionVariableValueInVector(X, np.tile(x0, (N + 1, 1)), guess)
    opts = SolverOptions()
    for key, v in {
        "tol": 1e-10,
        "print_level": 0,
        "sb": "yes",
        "max_iter": 500,
        # exact bounds: Ipopt's default relaxes s ≥ 0 to s ≥ −1e-8, which
        # the weight 1e4 on 21 slacks turns into a cost of −2.1e-3
        "bound_relax_factor": 0.0,
    }.items():
        opts.SetOption(IpoptSolver.id(), key, v)
    result = IpoptSolver().Solve(prog, guess, opts)
    assert result.is_success(), result.get_solution_result()
    return (
        result.GetSolution(U)[0],
        result.get_optimal_cost(),
        float(np.max(result.GetSolution(sT))),
    )


@pytest.mark.parametrize(
    "x0",
    [
        [0.3, 0.0, 0.3, 0.0],
        [0.5, -0.5, 0.6, 0.2],
        [-0.7, 0.4, -0.2, 1.0],
        [0.9, 0.0, 0.9, 0.0],  # the thesis's X(0): needs the terminal slack
    ],
)
@pytest.mark.parametrize("penalty", ["component", "group"])
def test_first_input_and_cost_match_the_reference_ocp(x0, penalty):
    sc = load_scenario("state_feedback", [f"controller.penalty={penalty}"])
    u_ref, cost_ref, slack_ref = reference_ocp(np.array(x0), sc, penalty)
    ctrl = NmpcController(sc.controller, sc.system_model().prediction_model())
    ctx = ctrl.CreateDefaultContext()
    plan, meta = ctrl.plan_and_meta(ctx)
    u, _, _, diag, *_ = ctrl.compute(np.array(x0), plan, meta)
    d = dict(zip(DIAGNOSTICS, diag))
    assert d["success"] == 1
    # both solvers converge (SQP step 1e-8, Ipopt tol 1e-10, its slacks at
    # ~1e-12 each); measured |Δu| ≤ 4.3e-7 (|u| = 0.11) where the hard
    # problem is feasible and 2.1e-6 (|u| = 14.8) where slacks leave the L1
    # penalty a flat direction, relative cost ≤ 3.7e-8: bounds ≥ 10× that
    assert abs(u[0] - u_ref) < 5e-6 * max(1.0, abs(u_ref)), (u, u_ref)
    assert d["cost"] == pytest.approx(cost_ref, rel=4e-7)
    assert (d["hard_feasible"] == 1) == (slack_ref < sc.controller.feasibility_tol)
