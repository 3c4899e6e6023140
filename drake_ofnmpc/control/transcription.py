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
- State bounds lo_j ≤ X_kj ≤ hi_j at k = 1 … N, per component (±inf: a
  side without a bound), and the terminal set (box |X_Nj| ≤ b_j, or
  ellipsoid X_N'P_αX_N ≤ α): hard, or softened, component by component as
  the description says, with slacks s ≥ 0 and the penalty w1·s + w2·s²:
  by default one slack per softened component (s_kj, and s_j of the
  terminal box: the exact L1 penalty), or (`penalty='group'`) one per node
  and one for the terminal set. The hard problem is feasible at a solution
  iff every slack is zero (to `feasibility_tol`).

The program is built once; the solvers update X_0's bounds and the initial
guess of their clones in place. The object holds no state between solves
that influences a result: a solve depends only on its arguments.
"""

import math

import numpy as np
from pydrake.solvers import (
    MathematicalProgram,
)

from ..validation import MAX_MAGNITUDE
from .layout import DecisionLayout
from .ocp import OcpDescription, OcpResult, SolveStatus, TerminalSet
from .prediction import rk4_batch, rk4_step
from .warm_start import shifted_plan

__all__ = ["MultipleShootingOCP", "OcpResult", "TerminalSet"]


class MultipleShootingOCP:
    """The transcription of an `OcpDescription` into one MathematicalProgram.

    Variables, costs and linear constraints (eq 3.2). It only transcribes;
    the solvers (`NlpOcpSolver`, `SqpSolver`, `RtiSolver`) add what they need
    to a clone of `base_program` (the NLP its nonlinear defects, the SQP its
    linearised ones) and solve it.

    Parameters
    ----------
    description : OcpDescription
        What to transcribe.

    Raises
    ------
    ValueError
        `description` not an `OcpDescription`.
    """

    def __init__(self, description: OcpDescription):
        if not isinstance(description, OcpDescription):
            raise ValueError(
                "MultipleShootingOCP: description must be an OcpDescription, got "
                f"{type(description).__name__}"
            )
        d = description
        self.description = d
        self.model, self.n, self.m, self.N = d.model, d.n, d.m, d.nodes
        self.Tp, self.h, self.substeps = d.horizon, d.interval, d.substeps
        self.Q, self.R = np.array(d.Q), np.array(d.R)
        self.u_lo, self.u_hi = np.array(d.u_lower), np.array(d.u_upper)
        """Each input channel's bounds, u_lo ≤ u_k ≤ u_hi (m each)."""
        self.x_lo = None if d.x_lower is None else np.array(d.x_lower)
        self.x_hi = None if d.x_upper is None else np.array(d.x_upper)
        """Each state component's bounds at nodes 1 … N (±inf: none), or None."""
        self.terminal = d.terminal
        self.P = (
            np.zeros((self.n, self.n))
            if d.terminal_penalty is None
            else np.array(d.terminal_penalty)
        )
        self.soft_idx = np.array(d.soft_states, int)
        """The softened state components."""
        self.soft_terminal = d.soft_terminal
        self.soft = d.soft
        self.feasibility_tol = d.feasibility_tol
        self.penalty = d.penalty
        """'component': one slack per softened constraint component (the
        exact L1 penalty); 'group': one per node of the state bounds and one
        for the terminal set (docs/theory.md §2)."""
        self._build()

    # ----------------------------------------------------------------- build
    def _build(self):
        """Decision variables, costs and the linear constraints shared by the
        NLP and the QP of the SQP: z = [vec X, vec U, s_state, s_term]."""
        n, m, N = self.n, self.m, self.N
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
        self._add_costs(prog)
        # State bounds at nodes 1 … N. Hard components: a bounding box.
        # Softened ones, lo_j − s ≤ X_kj ≤ hi_j + s: one slack per component
        # s_kj (penalty 'component'), or one per node s_k ('group').
        self.Sv = None
        self.Tv = None
        per = self.penalty == "component"
        self._add_state_bounds(prog, per)
        self._add_terminal_set(prog, per)
        self.node_weights = np.array(self._Hx)
        """H_k of the state cost Σ_k X_k'H_k X_k (trapezoid weights times Q,
        plus P at k = N), (N + 1, n, n)."""
        self._H_dense = np.zeros(((N + 1) * n, (N + 1) * n))
        for k in range(N + 1):
            self._H_dense[k * n : (k + 1) * n, k * n : (k + 1) * n] = self._Hx[k]
        self._check_layout(prog)
        self.base_program = prog  # shared part; NLP and QP are clones of it
        self._slack_weights(per)

    def _add_costs(self, prog):
        """The quadratic cost, node by node."""
        n, m, N, h = self.n, self.m, self.N, self.h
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

    def _add_state_bounds(self, prog, per):
        """The state bounds at nodes 1 … N, hard and softened (`per`: one slack per
        component)."""
        N, d = self.N, self.description
        if self.x_lo is not None:
            hard = list(d.hard_states)
            if hard:
                for k in range(1, N + 1):
                    prog.AddBoundingBoxConstraint(
                        self.x_lo[hard], self.x_hi[hard], self.Xv[k][hard]
                    )
            S = self.soft_idx
            if S.size:
                ns = S.size if per else 1
                self.Sv = prog.NewContinuousVariables(N * ns, "s_state")
                Sk = self.Sv.reshape(N, ns)
                I = np.eye(S.size)
                ones = I if per else np.ones((S.size, 1))
                lo, hi = self.x_lo[S], self.x_hi[S]
                up, dn = np.isfinite(hi), np.isfinite(lo)
                for k in range(1, N + 1):
                    xs = np.concatenate([self.Xv[k][S], Sk[k - 1]])
                    if up.any():  # X_kj − s ≤ hi_j
                        prog.AddLinearConstraint(
                            np.hstack([I, -ones])[up],
                            np.full(up.sum(), -np.inf),
                            hi[up],
                            xs,
                        )
                    if dn.any():  # X_kj + s ≥ lo_j
                        prog.AddLinearConstraint(
                            np.hstack([I, ones])[dn],
                            lo[dn],
                            np.full(dn.sum(), np.inf),
                            xs,
                        )
                prog.AddBoundingBoxConstraint(0, np.inf, self.Sv)
                w1 = np.tile(d.state_l1[S], N) if per else np.full(N, d.state_l1[S[0]])
                w2 = np.tile(d.state_l2[S], N) if per else np.full(N, d.state_l2[S[0]])
                prog.AddLinearCost(w1, 0.0, self.Sv)
                if w2.any():
                    prog.AddQuadraticCost(
                        2.0 * np.diag(w2), np.zeros(w2.size), self.Sv, is_convex=True
                    )

    def _add_terminal_set(self, prog, per):
        """The terminal set (box or ellipsoid's slack) and its slacks' cost."""
        n, N, d = self.n, self.N, self.description
        term = self.terminal
        if term.kind == "box":
            b = np.asarray(term.box, float).reshape(n)
            if self.soft_terminal:
                self.Tv = prog.NewContinuousVariables(n if per else 1, "s_term")
                I = np.eye(n)
                ones = I if per else np.ones((n, 1))
                xs = np.concatenate([self.Xv[N], self.Tv])
                prog.AddLinearConstraint(
                    np.hstack([I, -ones]), np.full(n, -np.inf), b, xs
                )
                prog.AddLinearConstraint(
                    np.hstack([I, ones]), -b, np.full(n, np.inf), xs
                )
            else:
                prog.AddBoundingBoxConstraint(-b, b, self.Xv[N])
        elif term.kind == "ellipsoid" and self.soft_terminal:
            self.Tv = prog.NewContinuousVariables(1, "s_term")
        if self.Tv is not None:
            prog.AddBoundingBoxConstraint(0, np.inf, self.Tv)
            nt = self.Tv.size
            prog.AddLinearCost(np.full(nt, d.terminal_l1), 0.0, self.Tv)
            if d.terminal_l2 > 0:
                prog.AddQuadraticCost(
                    2.0 * d.terminal_l2 * np.eye(nt),
                    np.zeros(nt),
                    self.Tv,
                    is_convex=True,
                )

    def _check_layout(self, prog):
        """Sets `nz` and `layout`; checks that z is [vec X, vec U, slacks]."""
        n, N = self.n, self.N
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

    def _slack_weights(self, per):
        """The L1 and L2 weights of each slack, in the order of z[layout.slacks]."""
        N, d, L = self.N, self.description, self.layout
        S = self.soft_idx
        ns = L.state_slack_count
        if per:
            sw1, sw2 = np.tile(d.state_l1[S], N), np.tile(d.state_l2[S], N)
        else:
            sw1 = np.full(ns, d.state_l1[S[0]] if S.size else 0.0)
            sw2 = np.full(ns, d.state_l2[S[0]] if S.size else 0.0)
        nt = L.terminal_slack_count
        self.slack_l1 = np.concatenate([sw1[:ns], np.full(nt, d.terminal_l1)])
        """L1 weight of every slack, in the order of z[layout.slacks]."""
        self.slack_l2 = np.concatenate([sw2[:ns], np.full(nt, d.terminal_l2)])
        """L2 weight (of s²) of every slack."""
        self._has_l2 = bool(self.slack_l2.any())

    def find_x0_binding(self, prog):
        """The bounding box that fixes X_0 in a clone of the base program.

        Parameters
        ----------
        prog : pydrake.solvers.MathematicalProgram
            A clone of `base_program`.

        Returns
        -------
        pydrake.solvers.Binding
            The binding of X_0's bounding box in `prog`.
        """
        ids = [v.get_id() for v in self.Xv[0]]
        for b in prog.bounding_box_constraints():
            if [v.get_id() for v in b.variables()] == ids:
                return b
        raise RuntimeError("X_0 bounding box not found")

    def defects_and_jacobian(self, X, U):
        """The dynamics defects and their Jacobian, dense.

        Parameters
        ----------
        X : numpy.ndarray
            Node states, shape (N + 1, n).
        U : numpy.ndarray
            Inputs, shape (N, m).

        Returns
        -------
        c : numpy.ndarray
            X_{k+1} − F(X_k, u_k) stacked, shape (N·n,).
        J : numpy.ndarray
            Its Jacobian with respect to [vec(X), vec(U)] (row-major).
        """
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

    def defect_evaluator(self, v):
        """The defects as a MathematicalProgram constraint function.

        Parameters
        ----------
        v : numpy.ndarray
            [vec X, vec U], in floats or AutoDiffXd.

        Returns
        -------
        numpy.ndarray
            The defects at v, of v's scalar type (with the exact RK4 Jacobian for
            AutoDiffXd).
        """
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
        """The dynamics defects at a stacked point.

        Parameters
        ----------
        xu : numpy.ndarray
            [vec X, vec U].

        Returns
        -------
        numpy.ndarray
            X_{k+1} − F(X_k, u_k) stacked, shape (N·n,).
        """
        return self.defect_evaluator(np.asarray(xu, float))

    def defect_sparsity(self):
        """The sparsity of the defects' Jacobian.

        Returns
        -------
        list of tuple
            (row, column) pairs of its structural nonzeros.
        """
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
        """The node states and inputs of a decision vector.

        Parameters
        ----------
        z : numpy.ndarray
            A decision vector of this transcription.

        Returns
        -------
        X : numpy.ndarray
            Node states, shape (N + 1, n) (a copy).
        U : numpy.ndarray
            Inputs, shape (N, m) (a copy).
        """
        return self.layout.split(z)

    def slacks(self, z):
        """The slacks of a decision vector.

        Parameters
        ----------
        z : numpy.ndarray
            A decision vector of this transcription.

        Returns
        -------
        numpy.ndarray
            Every slack: the state slacks, then the terminal one (a copy).
        """
        return np.asarray(z, float)[self.layout.slacks].copy()

    def predict(self, x0, U):
        """The node states of the discrete model under given inputs.

        Parameters
        ----------
        x0 : array_like
            The initial state, shape (n,).
        U : numpy.ndarray
            Inputs, shape (N, m).

        Returns
        -------
        numpy.ndarray
            Node states, shape (N + 1, n).
        """
        X = np.empty((self.N + 1, self.n))
        X[0] = x0
        for k in range(self.N):
            X[k + 1] = rk4_step(
                self.model.f, X[k], np.asarray(U[k], float), self.h, self.substeps
            )
        return X

    def compose(self, X, U) -> np.ndarray:
        """A decision vector from node states and inputs.

        Parameters
        ----------
        X : numpy.ndarray
            Node states, shape (N + 1, n).
        U : numpy.ndarray
            Inputs, shape (N, m).

        Returns
        -------
        numpy.ndarray
            The decision vector, its slacks set to the smallest feasible values.
        """
        z = np.zeros(self.nz)
        z[self.layout.states] = np.asarray(X).reshape(-1)
        z[self.layout.inputs] = np.asarray(U).reshape(-1)
        if self.Sv is not None:
            Xs = np.asarray(X)[1:, self.soft_idx]
            over = np.maximum(
                Xs - self.x_hi[self.soft_idx], self.x_lo[self.soft_idx] - Xs
            )
            over = over.clip(0.0)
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
        """A warm start: a plan shifted by some intervals.

        Its states are kept (the RTI linearisation point); the tail is extended
        with u = −K X clipped to the input bounds, and its states simulated. The
        state slacks shift with the plan, zero for the new tail (a guess only:
        the condensed QP fixes them, Clarabel starts from its own interior
        point).

        Parameters
        ----------
        z : numpy.ndarray
            A decision vector of this transcription.
        shift : int
            The number of intervals to shift by.
        tail_gain : numpy.ndarray or None
            K of the tail's law; None: u = 0.
        tail_states : bool
            False: hold the last state over the new tail instead of simulating
            it. The Gauss–Newton QP linearises interval k at (X_k, u_k) only, so
            X_N of the guess never enters it (the SQP's first QP is the same
            either way).

        Returns
        -------
        numpy.ndarray
            The shifted decision vector.
        """
        return shifted_plan(self, z, shift, tail_gain, tail_states)

    def cost_of(self, z) -> float:
        """The objective at a decision vector.

        Parameters
        ----------
        z : numpy.ndarray
            A decision vector of this transcription.

        Returns
        -------
        float
            The stage costs, the terminal penalty and the slacks' penalty.
        """
        z = np.asarray(z, float)
        nx = (self.N + 1) * self.n
        x = z[:nx]
        U = z[self.layout.inputs].reshape(self.N, self.m)
        c = float(x @ (self._H_dense @ x))
        c += self.h * float(((U @ self.R) * U).sum())
        sl = z[self.layout.slacks].clip(0.0)
        c += float(self.slack_l1 @ sl)
        if self._has_l2:
            c += float(self.slack_l2 @ (sl * sl))
        return c

    def max_defect(self, z) -> float:
        """The largest dynamics defect at a decision vector.

        Parameters
        ----------
        z : numpy.ndarray
            A decision vector of this transcription.

        Returns
        -------
        float
            max |X_{k+1} − F(X_k, u_k)|.
        """
        X, U = self.split(z)
        Xp = rk4_batch(
            self.model, X[:-1], U.reshape(self.N, self.m), self.h, self.substeps
        )
        return float(np.max(np.abs(X[1:] - Xp)))

    def make_result(
        self,
        z,
        status: SolveStatus,
        iterations,
        wall,
        usable=None,
        detail="",
        defect_check=False,
        cost=None,
        owned=False,
    ) -> OcpResult:
        """An `OcpResult` from a solver's point; non-finite values mark failure.

        Parameters
        ----------
        z : numpy.ndarray
            A decision vector of this transcription.
        status : SolveStatus
            How the solve ended.
        iterations : int
            The solver's iterations.
        wall : float
            Its wall time [s].
        usable : bool or None
            Whether z may be applied; None: as the status says (converged, an
            rti step, an iteration cap or no descent).
        detail : str
            The solver's own words.
        defect_check : bool
            Measure `max_defect`.
        cost : float or None
            The cost at z, when the caller already has it.
        owned : bool
            z is a fresh array the result may keep (X and U are then views of
            it).

        Returns
        -------
        OcpResult
            The result.
        """
        status = SolveStatus(status)
        if usable is None:
            usable = status in _USABLE
        z = np.asarray(z, float)
        if not np.isfinite(z).all():
            if usable:
                status = SolveStatus.SOLVER_FAILURE
            usable = False
            detail = (detail + " " if detail else "") + "(non-finite solution)"
            z = np.where(np.isfinite(z), z, 0.0)
        if owned:
            X = z[self.layout.states].reshape(self.N + 1, self.n)
            U = z[self.layout.inputs].reshape(self.N, self.m)
        else:
            X, U = self.split(z)
        slack = z[self.layout.slacks]
        max_slack = float(slack.max()) if slack.size else 0.0
        ok = bool(usable)
        hard = ok and (not self.soft or max_slack <= self.feasibility_tol)
        return OcpResult(
            success=ok and status in _CONVERGED,
            usable=ok,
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
            detail=detail,
        )

    def invalid_state_result(self) -> OcpResult:
        """The result of a solve refused for its initial state.

        Returns
        -------
        OcpResult
            Status INVALID_INITIAL_STATE: x0 not finite or beyond the state limit (no
            solver sees it).
        """
        z = self.compose(np.zeros((self.N + 1, self.n)), np.zeros((self.N, self.m)))
        return self.make_result(z, SolveStatus.INVALID_INITIAL_STATE, 0, 0.0)

    @staticmethod
    def valid_state(x0) -> bool:
        """Whether an initial state may be solved from.

        Parameters
        ----------
        x0 : array_like
            The initial state.

        Returns
        -------
        bool
            x0 is finite and within the package's state limit.
        """
        return bool(np.isfinite(x0).all() and np.abs(x0).max() <= MAX_MAGNITUDE)


_CONVERGED = (SolveStatus.CONVERGED, SolveStatus.RTI_STEP)
_USABLE = _CONVERGED + (SolveStatus.ITERATION_CAP, SolveStatus.NO_DESCENT)
