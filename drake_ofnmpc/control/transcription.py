"""Multiple-shooting transcription of the finite-horizon OCP (eq 3.2, docs/theory.md §2).

Discretisation
--------------
- The horizon Tp is split into N intervals of length h = Tp/N; the input is
  constant on each interval (u_0 … u_{N−1}).
- Decision variables: the node states X_0 … X_N, the inputs, and (when the
  constraints are soft) slacks. X_0 is data: it is fixed by a bounding box
  whose bounds are updated in place to the current state every sample.
- Dynamics (multiple shooting): X_{k+1} = F(X_k, u_k), F = M steps of the
  classical RK4 scheme of length h/M. Local error O((h/M)^5), so the discrete
  prediction converges to the continuous one at fourth order in M
  (tests/test_transcription.py measures it).
- Stage cost: trapezoidal quadrature on the nodes,
  ∫ X'QX dτ ≈ Σ_k h/2 (X_k'QX_k + X_{k+1}'QX_{k+1}), and h u_k'Ru_k exactly
  (u is constant on the interval). Second order in h, and quadratic in the
  decision variables, so the cost is one QuadraticCost built once.
- Terminal penalty: X_N' P X_N (any PSD matrix; the QIH P by default).
- Input bounds u_lo ≤ u_k ≤ u_hi per channel (|u_k| ≤ u_max by default):
  hard, always (bounding boxes).
- State bounds |X_kj| ≤ x_max_j at k = 1 … N and the terminal set
  (box |X_Nj| ≤ b_j, or ellipsoid X_N'P_αX_N ≤ α): hard, or softened with
  slacks s ≥ 0 and an L1 penalty ρ Σ s: by default one slack per
  constraint component (s_kj, and s_j of the terminal box: the exact
  penalty), or (`penalty='group'`) one per node and one for the terminal
  set. The hard problem is feasible
  at a solution iff every slack is zero (to `feasibility_tol`).

The program is built once; `solve` updates X_0's bounds and the initial
guess in place. The object holds no state between solves that influences a
result: a solve depends only on its arguments.
"""

import dataclasses
import math

import numpy as np
from pydrake.solvers import (
    MathematicalProgram,
)

from .. import validation as V
from ..models.interface import PredictionModel
from ..validation import MAX_MAGNITUDE
from .config import PENALTIES
from .layout import DecisionLayout
from .nlp import NlpSolver
from .prediction import rk4_batch, rk4_step
from .warm_start import shifted_plan


@dataclasses.dataclass
class TerminalSet:
    """kind 'box' (half-widths `box`), 'ellipsoid' (X'PX ≤ alpha) or 'none'."""

    kind: str = "none"
    box: np.ndarray | None = None
    P: np.ndarray | None = None
    alpha: float = math.inf

    def __post_init__(self):
        o = "TerminalSet"
        V.choice(o, "kind", self.kind, ("box", "ellipsoid", "none"))
        if self.kind == "box":
            if self.box is None:
                raise ValueError(f"{o}.box = None: kind 'box' needs half-widths")
            self.box = V.vector(o, "box", self.box, positive=True, min_positive=1e-6)
        elif self.kind == "ellipsoid":
            if self.P is None:
                raise ValueError(f"{o}.P = None: kind 'ellipsoid' needs P")
            self.P = V.matrix(o, "P", self.P, definite="positive")
            self.alpha = V.positive(o, "alpha", self.alpha)


@dataclasses.dataclass
class OcpResult:
    """One solve. `z` is the full decision vector (warm start of the next)."""

    success: bool
    """The solve met its criterion (an SQP fixed point, the NLP solver's
    own success, or, for one real-time iteration, its QP solved)."""
    hard_feasible: bool
    max_slack: float
    cost: float
    iterations: int
    status: str
    X: np.ndarray
    U: np.ndarray
    z: np.ndarray
    wall_s: float
    max_defect: float = math.nan
    """Largest dynamics defect |X_{k+1} − F(X_k, u_k)| of the solution."""
    qp_solver_calls: int = 0
    """SQP: QPs that went to the QP solver (the rest were solved condensed)."""
    usable: bool | None = None
    """z is the solution of the last QP solved (finite), so its inputs may
    be applied, even if `success` is false (iteration cap, time budget).
    None: the same as `success`."""

    def __post_init__(self):
        if self.usable is None:
            self.usable = bool(self.success)


class MultipleShootingOCP:
    """The finite-horizon OCP of eq 3.2 as one MathematicalProgram."""

    def __init__(
        self,
        model: PredictionModel,
        Q,
        R,
        Tp: float,
        N: int,
        u_max,
        x_max=None,
        terminal: TerminalSet | None = None,
        terminal_penalty=None,
        substeps: int = 1,
        soft: bool = True,
        slack_weight: float = 1e4,
        feasibility_tol: float = 1e-5,
        solver: str = "ipopt",
        solver_options: dict | None = None,
        build_nlp: bool = True,
        penalty: str = "component",
    ):
        o = "MultipleShootingOCP"
        V.choice(o, "penalty", penalty, PENALTIES)
        if not isinstance(model, PredictionModel):
            raise ValueError(
                f"{o}: model must be a PredictionModel, got {type(model).__name__}"
            )
        n, m = model.n, model.m
        Q = V.matrix(o, "Q", Q, n, definite="semi")
        R = V.matrix(o, "R", R, m, definite="positive")
        Tp = V.positive(o, "Tp", Tp)
        N = V.integer(o, "N", N, 1, V.MAX_HORIZON_NODES)
        substeps = V.integer(o, "substeps", substeps, 1, V.MAX_RK4_STEPS)
        if N * substeps > V.MAX_RK4_STEPS:
            raise ValueError(
                f"{o}: N × substeps = {N} × {substeps} must be ≤ {V.MAX_RK4_STEPS}"
            )
        # u_max: one bound for every channel, or (lower, upper) per channel
        if isinstance(u_max, (tuple, list)) and len(u_max) == 2:
            u_lo, u_hi = V.input_bounds(o, 1.0, m, u_max[0], u_max[1])
        else:
            u_lo, u_hi = V.input_bounds(o, u_max, m)
        if x_max is not None:
            x_max = V.vector(o, "x_max", x_max, n, positive=True, min_positive=1e-6)
        if terminal is not None and not isinstance(terminal, TerminalSet):
            raise ValueError(
                f"{o}: terminal must be a TerminalSet, got {type(terminal).__name__}"
            )
        if terminal_penalty is not None:
            terminal_penalty = V.matrix(
                o, "terminal_penalty", terminal_penalty, n, definite="semi"
            )
        # soft / slack_weight: one value for both constraint groups, or a
        # pair (state box, terminal set)
        soft_pair = tuple(soft) if isinstance(soft, (tuple, list)) else (soft, soft)
        weight_pair = (
            tuple(slack_weight)
            if isinstance(slack_weight, (tuple, list))
            else (slack_weight, slack_weight)
        )
        if len(soft_pair) != 2 or len(weight_pair) != 2:
            raise ValueError(
                f"{o}.soft/slack_weight: one value or a pair (state box, terminal set)"
            )
        for v in soft_pair:
            V.flag(o, "soft", v)
        for v in weight_pair:
            V.positive(o, "slack_weight", v, hi=1e8)
        V.number(o, "feasibility_tol", feasibility_tol, 0.0, 1.0, lo_open=True)
        V.flag(o, "build_nlp", build_nlp)
        if solver_options is not None and not isinstance(solver_options, dict):
            raise ValueError(
                f"{o}.solver_options = {V.show(solver_options)}: must be a dict"
            )
        self.model, self.n, self.m, self.N = model, n, m, int(N)
        self.Tp, self.h, self.substeps = float(Tp), float(Tp) / N, int(substeps)
        self.Q = np.asarray(Q, dtype=float).reshape(n, n)
        self.R = np.asarray(R, dtype=float).reshape(m, m)
        self.u_lo, self.u_hi = u_lo, u_hi
        """Each input channel's bounds, u_lo ≤ u_k ≤ u_hi (m each)."""
        self.x_max = None if x_max is None else np.asarray(x_max, float).reshape(n)
        self.terminal = terminal or TerminalSet()
        self.P = (
            np.zeros((n, n))
            if terminal_penalty is None
            else np.asarray(terminal_penalty, float).reshape(n, n)
        )
        self.soft_state, self.soft_terminal = (bool(v) for v in soft_pair)
        self.soft = self.soft_state or self.soft_terminal  # any group softened
        self.state_slack_weight, self.terminal_slack_weight = (
            float(v) for v in weight_pair
        )
        self.feasibility_tol = float(feasibility_tol)
        self.penalty = penalty
        """'component': one slack per softened constraint component (the
        exact L1 penalty); 'group': one per node of the state box and one
        for the terminal set (docs/theory.md §2)."""
        self.solver_name = solver
        self.nlp = None
        self.nlp_solver = None
        self._build()
        if build_nlp:
            self._build_nlp()
            self.nlp_solver = NlpSolver(solver, solver_options or {})

    # ----------------------------------------------------------------- build
    def _build(self):
        """Decision variables, costs and the linear constraints shared by the
        NLP and the QP of the SQP: z = [vec X, vec U, s_state, s_term]."""
        n, m, N, h = self.n, self.m, self.N, self.h
        prog = MathematicalProgram()
        # Flat, then reshaped row-major: z[:(N+1)n] is X node by node
        # (a matrix of variables would be stored column-major).
        self.Xv = prog.NewContinuousVariables((N + 1) * n, "X").reshape(N + 1, n)
        self.Uv = prog.NewContinuousVariables(N * m, "u").reshape(N, m)
        # X_0 is data: a bounding box updated in place every sample.
        self._x0_binding = prog.AddBoundingBoxConstraint(
            np.zeros(n), np.zeros(n), self.Xv[0]
        )
        prog.AddBoundingBoxConstraint(
            np.tile(self.u_lo, N),
            np.tile(self.u_hi, N),
            self.Uv.reshape(-1),
        )
        # Quadratic cost: trapezoid on states, exact on inputs; one small
        # binding per node (Drake evaluates each binding with AutoDiff over its
        # own variables, so one dense cost over all of z costs O(nz³)).
        self._Hx = []
        for k in range(N + 1):
            Hk = (0.5 * h if k in (0, N) else h) * self.Q
            if k == N:
                Hk = Hk + self.P
            self._Hx.append(Hk)
            if np.any(Hk):
                prog.AddQuadraticCost(2.0 * Hk, np.zeros(n), self.Xv[k], is_convex=True)
        for k in range(N):
            prog.AddQuadraticCost(
                2.0 * h * self.R, np.zeros(m), self.Uv[k], is_convex=True
            )
        # Soft state constraints |X_kj| ≤ x_max_j + s: one slack per
        # component s_kj (penalty 'component'), or one per node s_k ('group').
        self.Sv = None
        self.Tv = None
        per = self.penalty == "component"
        ones = np.eye(n) if per else np.ones((n, 1))  # slack of each row
        if self.x_max is not None:
            if self.soft_state:
                self.Sv = prog.NewContinuousVariables(N * (n if per else 1), "s_state")
                Sk = self.Sv.reshape(N, -1)
                I = np.eye(n)
                for k in range(1, N + 1):
                    xs = np.concatenate([self.Xv[k], Sk[k - 1]])
                    prog.AddLinearConstraint(
                        np.hstack([I, -ones]), np.full(n, -np.inf), self.x_max, xs
                    )
                    prog.AddLinearConstraint(
                        np.hstack([I, ones]), -self.x_max, np.full(n, np.inf), xs
                    )
                prog.AddBoundingBoxConstraint(0, np.inf, self.Sv)
                prog.AddLinearCost(
                    self.state_slack_weight * np.ones(self.Sv.size), 0.0, self.Sv
                )
            else:
                for k in range(1, N + 1):
                    prog.AddBoundingBoxConstraint(-self.x_max, self.x_max, self.Xv[k])
        term = self.terminal
        self._ellipsoid_binding = None
        if term.kind == "box":
            b = np.asarray(term.box, float).reshape(n)
            if self.soft_terminal:
                self.Tv = prog.NewContinuousVariables(n if per else 1, "s_term")
                I = np.eye(n)
                xs = np.concatenate([self.Xv[N], self.Tv])
                prog.AddLinearConstraint(
                    np.hstack([I, -ones]), np.full(n, -np.inf), b, xs
                )
                prog.AddLinearConstraint(
                    np.hstack([I, ones]), -b, np.full(n, np.inf), xs
                )
                prog.AddBoundingBoxConstraint(0, np.inf, self.Tv)
                prog.AddLinearCost(
                    self.terminal_slack_weight * np.ones(self.Tv.size), 0.0, self.Tv
                )
            else:
                prog.AddBoundingBoxConstraint(-b, b, self.Xv[N])
        elif term.kind == "ellipsoid":
            if self.soft_terminal:
                self.Tv = prog.NewContinuousVariables(1, "s_term")
                prog.AddBoundingBoxConstraint(0, np.inf, self.Tv)
                prog.AddLinearCost(
                    self.terminal_slack_weight * np.ones(1), 0.0, self.Tv
                )
        elif term.kind != "none":
            raise ValueError(
                f"terminal.kind = {term.kind!r}: must be 'box', 'ellipsoid' or 'none'"
            )
        self.node_weights = np.array(self._Hx)
        """H_k of the state cost Σ_k X_k'H_k X_k (trapezoid weights times Q,
        plus P at k = N), (N + 1, n, n)."""
        self._H_dense = np.zeros(((N + 1) * n, (N + 1) * n))
        for k in range(N + 1):
            self._H_dense[k * n : (k + 1) * n, k * n : (k + 1) * n] = self._Hx[k]
        self.nz = prog.num_vars()
        self.layout = DecisionLayout(
            n,
            self.m,
            N,
            0 if self.Sv is None else self.Sv.size,
            0 if self.Tv is None else self.Tv.size,
        )
        """Where each part of a plan sits in z (`DecisionLayout`)."""
        L = self.layout
        # z = [vec X, vec U, slacks] in creation order: contiguous blocks.
        ix = np.array(
            [prog.FindDecisionVariableIndices(self.Xv[k]) for k in range(N + 1)]
        )
        iu = np.array([prog.FindDecisionVariableIndices(self.Uv[k]) for k in range(N)])
        it = (
            prog.FindDecisionVariableIndices(self.Tv)
            if self.Tv is not None
            else np.zeros(0, int)
        )
        if not (
            self.nz == L.nz
            and np.array_equal(ix.reshape(-1), np.arange(L.states.stop))
            and np.array_equal(iu.reshape(-1), np.arange(L.inputs.start, L.inputs.stop))
            and np.array_equal(np.asarray(it, int), L.terminal_slack)
        ):
            raise RuntimeError("unexpected decision-variable order")
        self.base_program = prog  # shared part; NLP and QP are clones of it
        # the L1 weight of each slack, in the order of z[layout.slacks]
        self._slack_w = np.concatenate(
            [
                np.full(L.state_slack_count, self.state_slack_weight),
                np.full(L.terminal_slack_count, self.terminal_slack_weight),
            ]
        )

    def _build_nlp(self):
        """The NLP: the shared part plus the nonlinear constraints."""
        n, N = self.n, self.N
        prog = self.base_program.Clone()
        self.nlp = prog
        dyn_vars = np.concatenate([self.Xv.reshape(-1), self.Uv.reshape(-1)])
        # Dynamics defects: one vectorised constraint with the exact RK4
        # Jacobian (symbolic RK4 expressions evaluate ~20x slower).
        binding = prog.AddConstraint(
            self._defects, np.zeros(N * n), np.zeros(N * n), dyn_vars, "rk4_defects"
        )
        binding.evaluator().SetGradientSparsityPattern(self._defect_sparsity())
        term = self.terminal
        if term.kind == "ellipsoid":
            Pa = np.asarray(term.P, float).reshape(n, n) / term.alpha
            xN = self.Xv[N]
            with np.errstate(all="ignore"):  # numpy's object loops warn spuriously
                quad = xN.dot(Pa).dot(xN)
            if self.soft_terminal:
                # X_N'(P/α)X_N − s ≤ 1: the slack is a relative violation.
                prog.AddConstraint(quad - self.Tv[0], -np.inf, 1.0)
            else:
                prog.AddConstraint(quad, -np.inf, 1.0)
        self._x0_nlp = self.find_x0_binding(prog)

    def find_x0_binding(self, prog):
        """The bounding box that fixes X_0 in `prog` (a clone of the base)."""
        ids = [v.get_id() for v in self.Xv[0]]
        for b in prog.bounding_box_constraints():
            if [v.get_id() for v in b.variables()] == ids:
                return b
        raise RuntimeError("X_0 bounding box not found")

    def defects_and_jacobian(self, X, U):
        """c = X_{k+1} − F(X_k, u_k) stacked (N·n) and its Jacobian w.r.t.
        [vec(X), vec(U)] (row-major), dense."""
        n, m, N = self.n, self.m, self.N
        Xp, Fx, Fu = rk4_batch(self.model, X[:-1], U, self.h, self.substeps, jac=True)
        c = (X[1:] - Xp).reshape(-1)
        J = np.zeros((N * n, (N + 1) * n + N * m))
        for k in range(N):
            r = slice(k * n, (k + 1) * n)
            J[r, k * n : (k + 1) * n] = -Fx[k]
            J[r, (k + 1) * n : (k + 2) * n] = np.eye(n)
            J[r, (N + 1) * n + k * m : (N + 1) * n + (k + 1) * m] = -Fu[k]
        return c, J

    def _defects(self, v):
        n, m, N = self.n, self.m, self.N
        if v.dtype == object:
            from pydrake.autodiffutils import (
                ExtractGradient,
                ExtractValue,
                InitializeAutoDiff,
            )

            val = ExtractValue(v).reshape(-1)
            X = val[: (N + 1) * n].reshape(N + 1, n)
            U = val[(N + 1) * n :].reshape(N, m)
            c, J = self.defects_and_jacobian(X, U)
            G = ExtractGradient(v)
            if G.shape != (J.shape[1], J.shape[1]) or not np.array_equal(
                G, np.eye(J.shape[1])
            ):
                J = J @ G
            return InitializeAutoDiff(c, J).reshape(-1)
        X = v[: (N + 1) * n].reshape(N + 1, n)
        U = v[(N + 1) * n :].reshape(N, m)
        Xp = rk4_batch(self.model, X[:-1], U, self.h, self.substeps)
        return (X[1:] - Xp).reshape(-1)

    def defects(self, xu) -> np.ndarray:
        """c = X_{k+1} − F(X_k, u_k) stacked (N·n) at xu = [vec X, vec U]."""
        return self._defects(np.asarray(xu, float))

    def _defect_sparsity(self):
        n, m, N = self.n, self.m, self.N
        pattern = []
        for k in range(N):
            for i in range(n):
                row = k * n + i
                pattern += [(row, k * n + j) for j in range(n)]
                pattern.append((row, (k + 1) * n + i))
                for j in range(m):
                    pattern.append((row, (N + 1) * n + k * m + j))
        return pattern

    # ----------------------------------------------------------- helpers
    def split(self, z):
        """(X (N+1, n), U (N, m)) copies from the decision vector z."""
        return self.layout.split(z)

    def slacks(self, z):
        """All slacks (state slacks, then the terminal one)."""
        return np.asarray(z, float)[self.layout.slacks].copy()

    def predict(self, x0, U):
        """Node states of the discrete model from x0 under inputs U (N, m)."""
        X = np.empty((self.N + 1, self.n))
        X[0] = x0
        for k in range(self.N):
            X[k + 1] = rk4_step(
                self.model.f, X[k], np.asarray(U[k], float), self.h, self.substeps
            )
        return X

    def compose(self, X, U) -> np.ndarray:
        """Decision vector from node states and inputs (slacks set to the
        smallest feasible values)."""
        z = np.zeros(self.nz)
        z[self.layout.states] = np.asarray(X).reshape(-1)
        z[self.layout.inputs] = np.asarray(U).reshape(-1)
        if self.Sv is not None:
            over = (np.abs(np.asarray(X)[1:]) - self.x_max).clip(0.0)
            z[self.layout.state_slacks] = (
                over.reshape(-1) if self.penalty == "component" else over.max(axis=1)
            )
        if self.Tv is not None:
            z[self.layout.terminal_slack] = self._terminal_violation(X[-1])
        return z

    def _terminal_violation(self, xN):
        t = self.terminal
        if t.kind == "box":
            over = (np.abs(xN) - t.box).clip(0.0)
            return over if self.penalty == "component" else over.max(keepdims=True)
        if t.kind == "ellipsoid":
            return np.array([max(0.0, xN @ t.P @ xN / t.alpha - 1.0)])
        return np.zeros(0)

    def shifted(self, z, shift: int, tail_gain=None, tail_states=True):
        """Warm start: the plan z shifted by `shift` intervals, its states
        kept (the RTI linearisation point); the tail is extended with
        u = −K X clipped to U (K = tail_gain; zero if None) and its states
        simulated. tail_states=False holds the last state over the new tail
        instead: the Gauss–Newton QP linearises interval k at (X_k, u_k)
        only, so X_N of the guess never enters it (the SQP's first QP is
        the same either way). The state slacks shift with the plan, zero
        for the new tail (a guess only: the condensed QP fixes them,
        Clarabel starts from its own interior point)."""
        return shifted_plan(self, z, shift, tail_gain, tail_states)

    def cost_of(self, z) -> float:
        z = np.asarray(z, float)
        nx = (self.N + 1) * self.n
        x = z[:nx]
        U = z[self.layout.inputs].reshape(self.N, self.m)
        c = float(x @ (self._H_dense @ x))
        c += self.h * float(((U @ self.R) * U).sum())
        return c + float(self._slack_w @ z[self.layout.slacks].clip(0.0))

    # ------------------------------------------------------------- solve
    def solve(self, x0, z0=None) -> OcpResult:
        """Solves from the current state x0 with initial guess z0 (None: the
        state held constant and u = 0). Never raises on solver failure."""
        x0 = np.asarray(x0, float).reshape(self.n)
        if self.nlp is None:
            raise RuntimeError("this OCP was built without its NLP (build_nlp=False)")
        if not np.isfinite(x0).all() or np.abs(x0).max() > MAX_MAGNITUDE:
            z = self.compose(np.zeros((self.N + 1, self.n)), np.zeros((self.N, self.m)))
            return self.make_result(z, False, "invalid initial state", 0, 0.0)
        self._x0_nlp.evaluator().set_bounds(x0, x0)
        if z0 is None:
            z0 = self.compose(np.tile(x0, (self.N + 1, 1)), np.zeros((self.N, self.m)))
        z0 = np.array(z0, float)
        z0[self.layout.node(0)] = x0
        ok, z, status, iterations, wall = self.nlp_solver.solve(self.nlp, z0)
        return self.make_result(z, ok, status, iterations, wall, defect_check=True)

    def max_defect(self, z) -> float:
        X, U = self.split(z)
        Xp = rk4_batch(
            self.model, X[:-1], U.reshape(self.N, self.m), self.h, self.substeps
        )
        return float(np.max(np.abs(X[1:] - Xp)))

    def make_result(
        self,
        z,
        ok,
        status,
        iterations,
        wall,
        defect_check=False,
        cost=None,
        owned=False,
        converged=None,
    ):
        """OcpResult from a solver's z; non-finite values mark failure.
        ok: z is usable; converged: the solve met its criterion (None: = ok).
        cost: the cost at z when the caller already has it. owned: z is a
        fresh array the result may keep (X and U are then views of it)."""
        z = np.asarray(z, float)
        if not np.isfinite(z).all():
            ok = False
            status = status + " (non-finite solution)"
            z = np.where(np.isfinite(z), z, 0.0)
        if owned:
            X = z[self.layout.states].reshape(self.N + 1, self.n)
            U = z[self.layout.inputs].reshape(self.N, self.m)
        else:
            X, U = self.split(z)
        slack = z[self.layout.slacks]
        max_slack = float(slack.max()) if slack.size else 0.0
        if not ok:
            hard = False
        elif self.soft:
            hard = max_slack <= self.feasibility_tol
        else:
            hard = True
        converged = ok if converged is None else (converged and ok)
        return OcpResult(
            success=bool(converged),
            usable=bool(ok),
            hard_feasible=bool(hard),
            max_slack=max_slack,
            cost=(self.cost_of(z) if cost is None else float(cost)) if ok else math.nan,
            iterations=int(iterations),
            status=status,
            X=X,
            U=np.asarray(U).reshape(self.N, self.m),
            z=z,
            wall_s=wall,
            max_defect=self.max_defect(z) if ok and defect_check else math.nan,
        )
