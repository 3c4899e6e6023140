"""Gauss–Newton SQP and real-time iteration for the multiple-shooting OCP.

The QP of every iteration has the OCP's own variables, costs and linear
constraints (built once, shared with the NLP by construction in
`MultipleShootingOCP._build`), plus, per interval, the dynamics linearised
at the current iterate (z̄):

    X_{k+1} − F_x,k X_k − F_u,k u_k = F(X̄_k, ū_k) − F_x,k X̄_k − F_u,k ū_k

with the exact RK4 Jacobians F_x, F_u (`rk4_batch`). Each iteration updates
these coefficients in place (`UpdateCoefficients`) and solves the QP in the
absolute variables. The Hessian is the cost's own (exact: the cost is
quadratic); the curvature of the dynamics is dropped (Gauss–Newton). A fixed
point of the iteration (zero step) satisfies the NLP's KKT conditions
exactly, so iterating to ‖Δz‖∞ ≤ tol gives the converged solution; one
iteration from the shifted previous plan is the real-time iteration (RTI) of
Diehl et al. The ellipsoidal terminal constraint is kept exact in the QP, as a
rotated second-order cone (Clarabel handles it natively).

QP solver: Clarabel (interior point, accurate to ~1e-8), the default. OSQP is
selectable (warm-started from the iterate) but measured poor here: the L1
slack weight makes the QP ill-conditioned for ADMM (40 ms and 4e-5 error
near the origin, iteration limit from X(0) of Table 3.2, against 2.5 ms for
Clarabel, of which 0.8 ms is the linearisation).
"""

import math
import time

import numpy as np
from pydrake.solvers import ClarabelSolver, OsqpSolver, SolverOptions

from .transcription import MultipleShootingOCP, OcpResult, rk4_batch


class SqpSolver:
    """SQP / RTI on a `MultipleShootingOCP` (one QP, built once)."""

    def __init__(
        self,
        ocp: MultipleShootingOCP,
        qp_options: dict | None = None,
        qp_solver: str = "clarabel",
    ):
        self.ocp = ocp
        n, m, N = ocp.n, ocp.m, ocp.N
        qp = ocp.base_program.Clone()
        self.qp = qp
        self._x0 = ocp.find_x0_binding(qp)
        self._dyn = []
        I = np.eye(n)
        for k in range(N):
            A = np.hstack([-I, I, np.zeros((n, m))])
            vars_k = np.concatenate([ocp.Xv[k], ocp.Xv[k + 1], ocp.Uv[k]])
            self._dyn.append(qp.AddLinearEqualityConstraint(A, np.zeros(n), vars_k))
        if ocp.terminal.kind == "ellipsoid":
            # Exact convex form in the QP (no linearisation): with
            # P/α = L L', the rotated Lorentz cone (1 + s)·1 ≥ ‖L'X_N‖².
            t = ocp.terminal
            L = np.linalg.cholesky(np.asarray(t.P, float) / t.alpha)
            ns = 1 if ocp.soft else 0
            A = np.zeros((2 + n, n + ns))
            A[2:, :n] = L.T
            if ocp.soft:
                A[0, n] = 1.0
            vars_e = np.concatenate([ocp.Xv[N], ocp.Tv]) if ocp.soft else ocp.Xv[N]
            b = np.zeros(2 + n)
            b[0] = 1.0
            b[1] = 1.0
            qp.AddRotatedLorentzConeConstraint(A, b, vars_e)
        if qp_solver == "clarabel":
            self._solver = ClarabelSolver()
        elif qp_solver == "osqp":
            self._solver = OsqpSolver()
        else:
            raise ValueError(f"qp_solver = {qp_solver!r}: must be 'clarabel' or 'osqp'")
        self._options = SolverOptions()
        defaults = (
            {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True, "max_iter": 20000}
            if qp_solver == "osqp"
            else {}
        )
        for k, v in {**defaults, **(qp_options or {})}.items():
            self._options.SetOption(self._solver.solver_id(), k, v)
        self._vars = qp.decision_variables()

    def _linearise(self, z):
        ocp = self.ocp
        n, m, N = ocp.n, ocp.m, ocp.N
        X, U = ocp.split(z)
        U = U.reshape(N, m)
        Xp, Fx, Fu = rk4_batch(ocp.model, X[:-1], U, ocp.h, ocp.substeps, jac=True)
        # All N blocks at once, then one in-place update per interval.
        A = np.concatenate([-Fx, np.broadcast_to(np.eye(n), (N, n, n)), -Fu], axis=2)
        b = Xp - np.einsum("kij,kj->ki", Fx, X[:-1]) - np.einsum("kij,kj->ki", Fu, U)
        for k in range(N):
            self._dyn[k].evaluator().UpdateCoefficients(A[k], b[k])

    def solve(
        self,
        x0,
        z0=None,
        max_iterations: int = 20,
        tol: float = 1e-8,
        time_budget: float = math.inf,
    ) -> OcpResult:
        """Iterates from z0 until ‖Δz‖∞ ≤ tol, `max_iterations` QPs, or the
        time budget [s] is spent. max_iterations = 1 is the RTI step.
        Never raises on solver failure."""
        ocp = self.ocp
        x0 = np.asarray(x0, float).reshape(ocp.n)
        if z0 is None:
            z0 = ocp.compose(np.tile(x0, (ocp.N + 1, 1)), np.zeros((ocp.N, ocp.m)))
        z = np.array(z0, float)
        self._x0.evaluator().set_bounds(x0, x0)
        t0 = time.perf_counter()
        ok, status, it = False, "not run", 0
        step = math.inf
        try:
            while it < max_iterations:
                self._linearise(z)
                result = self._solver.Solve(self.qp, z, self._options)
                it += 1
                if not result.is_success():
                    ok = False
                    status = f"QP failed: {result.get_solution_result()}"
                    break
                z_new = np.asarray(result.GetSolution(self._vars), float)
                if not np.all(np.isfinite(z_new)):
                    ok, status = False, "QP returned non-finite values"
                    break
                step = float(np.max(np.abs(z_new - z)))
                z = z_new
                ok = True
                if step <= tol:
                    status = "converged"
                    break
                if time.perf_counter() - t0 > time_budget:
                    status = "time budget reached"
                    break
            else:
                status = "iteration cap" if max_iterations > 1 else "rti step"
        except Exception as err:  # never crash the loop
            ok, status = False, f"exception: {err}"
        wall = time.perf_counter() - t0
        return ocp.make_result(z, ok, status, it, wall, defect_check=True)
