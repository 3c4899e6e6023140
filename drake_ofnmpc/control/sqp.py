"""Gauss–Newton SQP and real-time iteration for the multiple-shooting OCP.

The QP of every iteration has the OCP's own variables, costs and linear
constraints (built once, shared with the NLP by construction in
`MultipleShootingOCP._build`), plus, per interval, the dynamics linearised
at the current iterate (z̄):

    X_{k+1} − F_x,k X_k − F_u,k u_k = F(X̄_k, ū_k) − F_x,k X̄_k − F_u,k ū_k

with the exact RK4 Jacobians F_x, F_u (`rk4_linearise`). Each iteration updates
these coefficients in place (`UpdateCoefficients`) and solves the QP in the
absolute variables. The Hessian is the cost's own (exact: the cost is
quadratic); the curvature of the dynamics is dropped (Gauss–Newton). A fixed
point of the iteration (zero step) satisfies the NLP's KKT conditions
exactly, so iterating to ‖Δz‖∞ ≤ tol gives the converged solution; one
iteration from the shifted previous plan is the real-time iteration (RTI) of
Diehl et al. The ellipsoidal terminal constraint is kept exact in the QP, as a
rotated second-order cone (Clarabel handles it natively).

How each QP is solved (`fast_path`, on by default): first condensed onto
the inputs (`_condense`: the states eliminated with the same Jacobians) and
solved in U — the unconstrained minimiser if every bound holds, else the
dual active-set solver of `dense_qp.py`, accepted with a KKT certificate
and the exact-penalty condition, so that the point is the soft QP's
solution with all slacks zero. A soft terminal ellipsoid
that binds is handled there too, violated (its penalty's curvature kept)
or on its boundary (a one-dimensional search for its multiplier;
`_soft_ellipsoid_step`). With the `component` softening (L1 weights) the
active-set solver solves the soft QP itself, each softened row's
multiplier bounded by its weight (docs/theory.md §2). Only when that fails
(an iteration cap, a hard row infeasible, the `group` softening's
condition) does the full QP above go to the QP solver, whose solution is
then polished by the condensed solver from its active rows (`_polish`).
Both give the same solution (tests); the
condensed path takes ~0.2 ms against ~2.5 ms (docs/guide/speed.md).

Real-time iteration in two phases: `prepare(z0)` does all that needs only
the guess (linearisation, condensing, H⁻¹) and `solve(x0, prepared=...)`
the rest once the state is known (the feedback phase, ~0.1 ms); the
result is the same as `solve(x0, z0)`.

QP solver: Clarabel (interior point, accurate to ~1e-8), the default. OSQP is
selectable (warm-started from the iterate) but measured poor here: the L1
slack weight makes the QP ill-conditioned for ADMM (40 ms and 4e-5 error
near the origin, iteration limit from X(0) of Table 3.2, against 2.5 ms for
Clarabel).
"""

import contextlib
import copy
import dataclasses
import logging
import math
import time

import numpy as np
from pydrake.solvers import ClarabelSolver, OsqpSolver, SolutionResult, SolverOptions

from .dense_qp import solve_dense_qp
from .ocp import OcpResult, SolveStatus
from .prediction import rk4_linearise
from .transcription import MultipleShootingOCP

_INFEASIBLE = (
    SolutionResult.kInfeasibleConstraints,
    SolutionResult.kUnbounded,
    SolutionResult.kInfeasibleOrUnbounded,
    SolutionResult.kDualInfeasible,
)


def _own_times(result):
    """(the QP solver's own clock for the call, one of its iterations) [s],
    or (None, None) if it reports no time (Clarabel's and OSQP's details
    carry `solve_time`)."""
    details = result.get_solver_details()
    own = getattr(details, "solve_time", None)
    if own is None:
        return None, None
    its = getattr(details, "iterations", getattr(details, "iter", 1))
    return own, own / max(1, int(its))


def decayed_max(new: float, old: float | None) -> float:
    """An expected time after a measurement (the QP solver's, an rti
    preparation's).

    Parameters
    ----------
    new : float
        The time just measured [s].
    old : float or None
        The expectation before it (None: none yet).

    Returns
    -------
    float
        `new`, or `old` discounted by `SqpSolver.QP_TIME_DECAY` if that is
        larger.
    """
    return new if old is None else max(new, SqpSolver.QP_TIME_DECAY * old)


@contextlib.contextmanager
def _quiet_solver_info():
    """Drake logs a QP solver's numerical failure at INFO ("Clarabel returns
    NumericalError") on the console. The SQP retries such a QP and reports
    what happened on the diagnostics port, so the line is noise there:
    INFO from the 'drake' logger is held back while the QP solver runs
    (warnings and errors still pass)."""
    log = logging.getLogger("drake")
    level = log.level
    log.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        log.setLevel(level)


@dataclasses.dataclass
class RtiPreparation:
    """The part of an RTI step that does not depend on the current state:
    the linearisation at the guess z and its condensed form (`prepare`)."""

    z: np.ndarray
    F: np.ndarray
    c: np.ndarray
    condensed: tuple | None
    """(M, H, H⁻¹, G, g, W) of `SqpSolver._condense`, owned; None without
    the condensed path."""


@dataclasses.dataclass
class _Iterate:
    """Where `SqpSolver.solve`'s iterations are."""

    z: np.ndarray
    ok: bool = False
    status: SolveStatus = SolveStatus.SOLVER_FAILURE
    detail: str = "not run"
    it: int = 0
    cost: float | None = None


@dataclasses.dataclass
class SqpMemory:
    """What one solve leaves to speed up the next: it changes the path to a
    QP's solution (which active set to try first, which QP to try first),
    not the solution. A controller keeps one per Context."""

    active_guess: tuple | None = None
    """(active rows, saturated rows) of the last bounded condensed QP."""
    active_guess_soft: tuple | None = None
    """... of the last soft-ellipsoid condensed QP."""
    soft_last: bool = False
    """The last condensed step violated the soft terminal ellipsoid."""
    declined: bool = False
    """The last QP step needed the QP solver."""
    qp_solver_s: float | None = None
    """The wall time the QP solver is expected to need [s]: the largest of
    its recent calls, each older one discounted by `SqpSolver.QP_TIME_DECAY`
    per call; None: not measured yet. Under a time budget it sets how much
    of the rest of the budget the condensed attempt leaves to the QP solver
    (`SqpSolver._qp_step`)."""
    qp_overhead_s: float | None = None
    """The part of a call its own time limit cannot stop, expected the same
    way [s]: what its clock does not count (the program's conversion and
    set-up) and one of its iterations (the limit is checked between them)."""


class SqpSolver:
    """Gauss–Newton SQP on a `MultipleShootingOCP` (one QP, built once).

    Parameters
    ----------
    ocp : MultipleShootingOCP
        The transcription to solve.
    qp_options : dict or None
        Options of `qp_solver`.
    qp_solver : str
        The QP solver of the steps the condensed dual active-set method
        declines ('clarabel').
    fast_path : bool
        Solve the QPs condensed where they allow it (False: every QP goes to
        `qp_solver`).
    clock : callable
        Seconds, for the time budget (tests inject a fake one).
    max_iterations : int
        The iteration cap of a solve.
    tol : float
        The relative step tolerance: ‖Δz‖∞ ≤ tol·max(1, ‖z‖∞).
    line_search : bool
        Shorten each step by a line search on the exact-penalty merit
        (docs/theory.md §2).

    Raises
    ------
    ValueError
        `ocp` not a `MultipleShootingOCP`.
    """

    def __init__(
        self,
        ocp: MultipleShootingOCP,
        qp_options: dict | None = None,
        qp_solver: str = "clarabel",
        fast_path: bool = True,
        clock=time.perf_counter,
        max_iterations: int = 20,
        tol: float = 1e-8,
        line_search: bool = False,
    ):
        if not isinstance(ocp, MultipleShootingOCP):
            raise ValueError(
                f"SqpSolver: ocp must be a MultipleShootingOCP, got {type(ocp).__name__}"
            )
        self.ocp = ocp
        self.max_iterations = int(max_iterations)
        """Iteration cap of a solve (a solve's own argument overrides it)."""
        self.tol = float(tol)
        """Step tolerance, relative: ‖Δz‖∞ ≤ tol·max(1, ‖z‖∞)."""
        self.clock = clock
        """Seconds, for the time budget (tests inject a fake one)."""
        self._build_qp(ocp)
        self._init_qp_solver(qp_solver, qp_options)
        N = ocp.N
        self._vars = self.qp.decision_variables()
        # Cost data of the condensed QPs.
        self._Hx = ocp.node_weights
        self._Rbar = np.kron(np.eye(N), ocp.h * ocp.R)
        self.fast_path = bool(fast_path)
        """Solve each QP condensed first (unconstrained or active set, with
        a KKT certificate); False: always the full QP in the QP solver."""
        self.fast_steps = 0
        """QP steps solved in condensed form (no Clarabel call)."""
        self.active_set_steps = 0
        """... of which needed the active-set solver (some bound active)."""
        self.qp_solves = 0
        """QP steps solved by the QP solver (Clarabel or OSQP)."""
        self.qp_retries = 0
        """... of which needed the second attempt (`CLARABEL_RETRY`)."""
        self.polished_steps = 0
        """... whose solution the condensed solver made exact (`_polish`)."""
        self._last_cond = None
        self.memory = SqpMemory()
        """What earlier solves leave to speed up later ones (`SqpMemory`);
        a caller that keeps one per run swaps its own in."""
        self.soft_terminal_steps = 0
        """... condensed steps whose soft terminal ellipsoid is violated."""
        self.boundary_terminal_steps = 0
        """... condensed steps on the terminal ellipsoid's boundary."""
        self._init_condensing()
        self._init_constraint_rows()
        self._P_alpha = (
            np.asarray(ocp.terminal.P, float) / ocp.terminal.alpha
            if ocp.terminal.kind == "ellipsoid"
            else None
        )
        self._terminal_l1 = ocp.description.terminal_l1
        self._terminal_l2 = ocp.description.terminal_l2
        self.globalize = bool(line_search)
        """Converged and sqp modes: a backtracking line search on the
        exact-penalty merit J(z) + μ‖c(z)‖₁ (c: the shooting defects;
        `_line_search`); on by default in the controller
        (`ControllerConfig.sqp_line_search`)."""
        self.damped_steps = 0
        """Steps the line search shortened."""

        self.trace = None
        """A list to append (iteration, ‖Δz‖∞, t, merit, μ) to, per
        globalised step (diagnostics; None: off)."""
        self._mu = 0.0
        self._mu_since = 0
        self._init_budget(clock)

    def _init_budget(self, clock):
        """What a solve under a time budget keeps while it runs."""
        self._deadline = math.inf
        """The running solve's deadline on `clock` (inf: no budget)."""
        self._dense_stop = None
        """The condensed attempt's `stop` for the dual active set (None: none)."""
        self.timed_out = False
        """The last QP step stopped because the budget ran out."""
        self.qp_time_limit = clock is time.perf_counter
        """Under a budget, give the QP solver its own time limit. Its limit
        counts real seconds, so by default only with the real clock: with an
        injected one the QP solver runs unlimited, and a budget stops the
        solve only between its steps."""
        self._hit_limit = False

    def _build_qp(self, ocp):
        """The QP of a step: the OCP's program with the linearised shooting
        constraints (their data set by `_update_qp`) and the terminal
        ellipsoid in its exact convex form."""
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
            soft = ocp.soft_terminal
            ns = 1 if soft else 0
            A = np.zeros((2 + n, n + ns))
            A[2:, :n] = L.T
            if soft:
                A[0, n] = 1.0
            vars_e = np.concatenate([ocp.Xv[N], ocp.Tv]) if soft else ocp.Xv[N]
            b = np.zeros(2 + n)
            b[0] = 1.0
            b[1] = 1.0
            qp.AddRotatedLorentzConeConstraint(A, b, vars_e)

    def _init_qp_solver(self, qp_solver, qp_options):
        """The QP solver, its options and its retry options."""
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
        # A second attempt after a numerical failure (not an infeasibility):
        # stronger static regularisation and more equilibration passes.
        # Measured on the two-link arm's peaking samples (slacks ~1.6e3,
        # cost ~1.6e7), where Clarabel's defaults (1e-8, 10 passes) return
        # NumericalError and either change alone solves the same QP.
        self._retry_options = None
        if qp_solver == "clarabel":
            retry = {**self.CLARABEL_RETRY, **(qp_options or {})}
            self._retry_options = SolverOptions()
            for k, v in retry.items():
                self._retry_options.SetOption(self._solver.solver_id(), k, v)

    def reset(self):
        """Forgets what earlier solves left to speed up later ones (the
        active-set guesses, which softened-ellipsoid QP to try first): a
        new simulation then repeats an earlier one bit for bit."""
        self.memory = SqpMemory()

    CLARABEL_RETRY = {
        "static_regularization_constant": 1e-7,
        "equilibrate_max_iter": 50,
    }
    """Clarabel's options for the second attempt at a QP it failed
    numerically (a user's qp_options take precedence)."""

    MERIT_ETA = 1e-4
    """Armijo constant of the line search."""
    MERIT_MEMORY = 1
    """Non-monotone window: a trial is compared with the largest of the last
    few accepted merits (a watchdog against the Maratos effect)."""
    MIN_STEP = 2.0**-10
    STALL_WINDOW = 3
    STALL_TOL = 1e-10
    """Stationary: the merit (same μ) fell by at most STALL_TOL relative over
    the last STALL_WINDOW steps."""

    def _merit_terms(self, z):
        ocp = self.ocp
        xu = np.asarray(z, float)[: ocp.layout.inputs.stop]
        defect = float(np.abs(ocp.defects(xu)).sum())
        return ocp.cost_of(z), defect

    def _line_search(self, z, z_full, cost_full, merits, step_tol=0.0):
        """(t, cost at the accepted point or None, stationary): the longest step
        t ∈ {1, ½, ¼, …, 2⁻¹⁰} along Δ = z_full − z with
        φ(z + tΔ) ≤ max(recent φ) + η t D, φ = J + μ‖c‖₁ the exact-penalty
        merit, D = ∇J'Δ − μ‖c(z)‖₁ its directional derivative (the QP step
        satisfies the linearised defects, so ‖c‖₁ decreases at rate ‖c(z)‖₁),
        and μ raised when needed so that D ≤ −½μ‖c(z)‖₁ + … (Nocedal and
        Wright, eq. 18.36). t = 0 when no trial decreases the merit: the
        iterate is kept, so the merit never increases. J is quadratic along
        the segment (the slacks enter linearly and stay ≥ 0), so ∇J'Δ and
        Δ'∇²JΔ come from J at z, z + Δ/2 and z + Δ. stationary: the merit
        does not change along Δ beyond round-off, or has not moved over the
        last STALL_WINDOW steps at a point whose defects are within
        `step_tol` (‖c‖₁): the solve has converged. t = None when the
        running budget ends before a trial is accepted."""
        d = z_full - z
        if self._past_deadline():
            return None, None, False
        J0, c0 = self._merit_terms(z)
        J1 = self.ocp.cost_of(z_full)
        Jh = self.ocp.cost_of(z + 0.5 * d)
        h = J1 - 2.0 * Jh + J0  # J(z + tΔ) = J0 + g t + h t²
        g = J1 - J0 - h
        # round-off of J's evaluation (a dense quadratic form): merit
        # differences below it cannot be told apart
        noise = 1e-11 * max(1.0, abs(J0))
        feasible = c0 <= 1e-12 * max(1.0, float(np.abs(z).max()))
        if not feasible:
            need = (g + max(h, 0.0)) / (0.5 * c0)
            if need > self._mu:
                self._mu = min(max(need, 2.0 * self._mu, 1.0), 1e12)
                self._mu_since = len(merits)  # merits from here on share μ
        mu = self._mu
        phi0 = J0 + mu * c0
        merits.append(phi0)
        ref = max(merits[-self.MERIT_MEMORY :])
        D = g - mu * c0
        # stalled: the merit has not moved over the last few steps, at a
        # point that meets the dynamics to the step tolerance (a stall of an
        # infeasible iterate is no KKT point: it goes on to the cap)
        stalled = (
            c0 <= step_tol
            and len(merits) - 1 - self._mu_since >= self.STALL_WINDOW
            and merits[-1 - self.STALL_WINDOW] - phi0
            <= self.STALL_TOL * max(1.0, abs(phi0))
        )
        if abs(g) + mu * c0 <= noise or stalled:
            # the merit is stationary to its evaluation's accuracy along the
            # step: a KKT point whose QP solutions move only in a flat
            # direction (positive slacks of the L1 penalty leave one)
            return 1.0, cost_full, True
        if D >= 0.0:  # not a descent direction (noise, or μ at its cap)
            D = -abs(D)
        t = 1.0
        while t >= self.MIN_STEP:
            if self._past_deadline():
                return None, None, False
            zt = z_full if t == 1.0 else z + t * d
            Jt, ct = self._merit_terms(zt)
            if math.isfinite(Jt) and math.isfinite(ct):
                if Jt + mu * ct <= ref + self.MERIT_ETA * t * D + noise:
                    return t, (cost_full if t == 1.0 else None), False
            t *= 0.5
        return 0.0, None, False

    def _iterate(
        self, run, x0, prepared, max_iterations, tol, time_budget, t0, infeasible_hint
    ):
        """The SQP iterations of `solve`, recorded in `run` as they go (so
        that an exception leaves the last accepted iterate)."""
        ocp, merits = self.ocp, []
        self._deadline = t0 + time_budget  # (inf: none)
        # the merit's penalty parameter starts afresh: a solve depends on
        # its arguments, never on the solves before it
        self._mu = 0.0
        self._mu_since = 0
        longest, t_iter = 0.0, t0
        while run.it < max_iterations:
            run.it += 1
            it, z = run.it, run.z
            z_new, cost, detail, step = self._step(
                it, z, x0, prepared if it == 1 else None, infeasible_hint
            )
            if z_new is None:
                # the budget ran out inside the QP: the last accepted
                # iterate stands, if there is one
                run.status = (
                    SolveStatus.TIME_BUDGET
                    if self.timed_out
                    else SolveStatus.SOLVER_FAILURE
                )
                run.ok = run.ok and self.timed_out
                if self.timed_out:
                    run.it -= 1  # (iterations count the QPs solved)
                if not run.ok:
                    run.detail = detail
                return
            run.cost, run.detail = cost, detail
            # relative to the iterate's size: Clarabel's QP solutions
            # carry ~1e-9 relative noise (inputs at ±20 N·m moved by
            # 2–9e-8 from one exact fixed point to the next). A test per
            # entry was measured worse: on the two-link arm's peaking
            # samples (slacks ~1e4) it turned converged samples into
            # iteration caps whose last iterates depend on round-off.
            step_tol = tol * max(1.0, float(np.abs(z_new).max()))
            if (
                max_iterations > 1
                and step > step_tol
                and self.globalize
                and np.array_equal(z[: ocp.n], x0)
            ):
                z_new, run.cost, stop = self._globalised(
                    z, z_new, run.cost, merits, step_tol, (it, step)
                )
                if stop is not None:
                    run.ok, run.status = True, stop
                    return
            run.z, run.ok = z_new, True
            if step <= step_tol:
                run.status = SolveStatus.CONVERGED
                return
            now = self.clock()
            # stop when the next iteration, as long as the longest one
            # so far, would end past the budget (an anytime method; inside
            # a QP the steps check the deadline themselves)
            longest = max(longest, now - t_iter)
            t_iter = now
            if it < max_iterations and now - t0 + longest > time_budget:
                run.status = SolveStatus.TIME_BUDGET
                return
        run.status = (
            SolveStatus.ITERATION_CAP if max_iterations > 1 else SolveStatus.RTI_STEP
        )

    def _step(self, it, z, x0, prepared, infeasible_hint):
        """One SQP step from z: (z_new, cost or None, "", ‖Δz‖∞), or (None,
        None, why, inf) when the QP fails or returns non-finite values. The
        first step uses `prepared` if given. A solution that needed slacks
        predicts an infeasible hard QP: then the condensed solver (hard
        constraints) is skipped, but for a solve under a budget, where its
        attempt is bounded (`_condensed_stop`)."""
        if prepared is not None:
            F, c, cond = prepared.F, prepared.c, prepared.condensed
        else:
            (F, c), cond = self._linearise(z), None
        if math.isfinite(self._deadline):
            # under a budget the hint is not followed: the condensed
            # attempt is bounded to leave the QP solver its time anyway,
            # and skipping it would keep a run on the QP solver
            try_condensed = self.fast_path
        elif it == 1:
            try_condensed = self.fast_path and not infeasible_hint
        else:
            try_condensed = self.fast_path and not self.needs_full_qp(z)
        z_new, cost, detail = self._qp_step(F, c, x0, z, try_condensed, cond)
        if z_new is None:
            return None, None, detail, math.inf
        step = float(np.abs(z_new - z).max())  # z is finite
        if not math.isfinite(step):
            return None, None, "QP returned non-finite values", math.inf
        return z_new, cost, detail, step

    def _globalised(self, z, z_new, cost, merits, step_tol, where):
        """The step z → z_new shortened by the line search on the
        exact-penalty merit (converged modes, from iterates that meet the
        linear constraints: a warm start's X_0 is the old prediction, so its
        first step is the full one, the RTI step).

        Returns (the accepted iterate, its cost or None, None) or, when the
        search ends the solve, (z, cost or None, CONVERGED at a stationary
        point — z_new only moves along the flat direction —, NO_DESCENT, or
        TIME_BUDGET when the budget ends the search).
        `where` is (iteration, ‖Δz‖∞) for the trace."""
        t, cost, stationary = self._line_search(z, z_new, cost, merits, step_tol)
        if t is None:  # the budget ran out: the iterate stands
            return z, None, SolveStatus.TIME_BUDGET
        if self.trace is not None:
            self.trace.append((*where, t, merits[-1], self._mu))
        if stationary:
            return z, None, SolveStatus.CONVERGED
        if t == 0.0:
            return z, cost, SolveStatus.NO_DESCENT
        if t < 1.0:
            self.damped_steps += 1
            return z + t * (z_new - z), cost, None
        return z_new, cost, None

    def _qp_step(self, F, c, x0, z, try_condensed, cond=None):
        """(z_new, cost or None, "") of the QP linearised by (F, c) at z, or
        (None, None, why) when the QP solver fails: condensed first (if
        `try_condensed`), else the full QP in the QP solver, retried once
        with `CLARABEL_RETRY` after a numerical failure."""
        self._last_cond = cond
        self.timed_out = False
        step_cost = None
        if try_condensed:
            self._dense_stop = self._condensed_stop()
            step_cost = self._condensed_step(F, c, x0, cond)
            self._dense_stop = None
        if step_cost is not None:
            self.fast_steps += 1
            self.memory.declined = False
            return step_cost[0], step_cost[1], ""
        self.memory.declined = True
        self._x0.evaluator().set_bounds(x0, x0)
        self._update_qp(F, c)
        result = self._timed_solve(z, self._options)
        if (
            result is not None
            and not result.is_success()
            and not self._hit_limit
            and self._retry_options is not None
            and result.get_solution_result() not in _INFEASIBLE
        ):
            retry = self._timed_solve(z, self._retry_options)
            if retry is not None:
                result = retry
                self.qp_retries += 1
        if result is None:
            self.timed_out = True
            return None, None, "time budget: no time left for the QP solver"
        if not result.is_success():
            self.timed_out = self._hit_limit  # (its time limit, not a failure)
            return None, None, f"QP failed: {result.get_solution_result()}"
        z_new = np.asarray(result.GetSolution(self._vars), float)
        # X_0 = x0 holds to Clarabel's accuracy; make it exact
        z_new[: self.ocp.n] = x0
        if self.fast_path:
            polished = self._polish(F, c, x0, z_new)
            if polished is not None:
                # its active set is the next step's guess: try condensed
                self.polished_steps += 1
                self.memory.declined = False
                return polished[0], polished[1], ""
        return z_new, None, ""

    QP_TIME_DECAY = 0.9
    """Per call, the factor on the QP solver's earlier wall times in its
    expected time (`SqpMemory.qp_solver_s`): a slow call counts at once,
    and is forgotten over some tens of calls."""
    QP_TIME_RESERVE = 1.25
    """Under a budget, the condensed attempt stops this multiple of the QP
    solver's expected time before the deadline, so that the QP solver can
    still run if the attempt declines (half of what is left while no call
    has been measured); the QP solver's own time limit leaves this multiple
    of its expected overhead."""

    QP_ITERATIONS = 20
    """The interior-point iterations a hard QP of a step is taken to need
    before any has been timed in a run (measured: 16–22 for Clarabel on
    the two-link arm's peaking and cold-start QPs, 9–11 at the origin)."""

    def qp_timing(self, z):
        """The QP solver's expected time and overhead before a run has
        timed a call (`SqpMemory.qp_solver_s`, `qp_overhead_s`), from the
        QP of the plan z (the lesser of two calls: the first is a cold
        one): the overhead is a call's wall time less its own clock's plus
        one of its iterations, the expected time that overhead plus
        `QP_ITERATIONS` iterations. (None, None) if the QP solver reports
        no time. Counts no QP solve and leaves `memory` as it was.

        Parameters
        ----------
        z : numpy.ndarray
            A plan (e.g. the saturated LQR law's rollout at the origin).

        Returns
        -------
        tuple of (float or None)
            Seconds on `clock`: (expected time, overhead).
        """
        ocp = self.ocp
        x0 = np.asarray(z[: ocp.n], float)
        F, c = self._linearise(np.asarray(z, float))
        self._x0.evaluator().set_bounds(x0, x0)
        self._update_qp(F, c)
        out = None
        for _ in range(2):
            start = self.clock()
            with _quiet_solver_info():
                result = self._solver.Solve(self.qp, z, self._options)
            wall = self.clock() - start
            own, per = _own_times(result)
            if own is None:
                return None, None
            tail = max(0.0, wall - own) + per
            timing = (tail + (self.QP_ITERATIONS - 1) * per, tail)
            out = timing if out is None else min(out, timing)
        return out

    def _past_deadline(self) -> bool:
        """The running solve's budget is spent (never without a budget)."""
        return math.isfinite(self._deadline) and self.clock() >= self._deadline

    def _condensed_stop(self):
        """The condensed attempt's `stop` under the running budget (None:
        no budget): the time at which the QP solver's expected time
        (`QP_TIME_RESERVE` of it) is what is left; the deadline itself if
        the QP solver would not fit anyway."""
        if not math.isfinite(self._deadline):
            return None
        clock, deadline = self.clock, self._deadline
        left = deadline - clock()
        need = self.memory.qp_solver_s
        reserve = 0.5 * left if need is None else self.QP_TIME_RESERVE * need
        until = deadline - reserve if left > reserve else deadline
        return lambda: clock() >= until

    def _timed_solve(self, z, options):
        """The QP solver's result from the guess z, within the running
        budget, or None (not called: what is left is under half its expected
        time). Its own time limit is what is left less `QP_TIME_RESERVE`
        times its expected overhead (`SqpMemory.qp_overhead_s`), half of
        what is left while none has been measured. Its wall time and
        overhead update `SqpMemory` (a call stopped by its limit doubles
        the expected time instead: it needed more than it was given)."""
        memory, clock = self.memory, self.clock
        start = clock()
        limit = math.inf
        if math.isfinite(self._deadline):
            left = self._deadline - start
            need, over = memory.qp_solver_s, memory.qp_overhead_s
            limit = 0.5 * left if over is None else left - self.QP_TIME_RESERVE * over
            if limit <= 0.0 or (need is not None and left < 0.5 * need):
                # not tried: its expectation is discounted all the same, so
                # that one slow call (a cold first one) cannot shut it out
                if need is not None:
                    memory.qp_solver_s = self.QP_TIME_DECAY * need
                return None
            if self.qp_time_limit:
                options = copy.copy(options)
                mine = options.options.get(self._solver.solver_id().name(), {})
                if "time_limit" in mine:
                    limit = min(limit, float(mine["time_limit"]))
                options.SetOption(self._solver.solver_id(), "time_limit", limit)
            else:
                limit = math.inf
        with _quiet_solver_info():
            result = self._solver.Solve(self.qp, z, options)
        self.qp_solves += 1
        wall = clock() - start
        own, per = _own_times(result)
        self._hit_limit = own is not None and own >= limit and not result.is_success()
        if self._hit_limit:
            # it needs more than it was given, by how much is unknown:
            # twice that (the condensed attempt then leaves it more)
            memory.qp_solver_s = 2.0 * max(wall, memory.qp_solver_s or 0.0)
        else:
            memory.qp_solver_s = decayed_max(wall, memory.qp_solver_s)
        if own is not None and not (self._hit_limit and memory.qp_overhead_s):
            # (a call its limit stopped tells one iteration's time poorly:
            # its own clock then counts its set-up over few iterations)
            tail = max(0.0, wall - own)
            if not self._hit_limit:
                tail += per
            memory.qp_overhead_s = decayed_max(tail, memory.qp_overhead_s)
        return result

    def _polish(self, F, c, x0, z):
        """The QP solver's solution z made exact: the condensed QP solved
        again from the rows z holds at equality and the softened rows it
        violates (a guess a repair or two from the truth), accepted only
        with the active-set solver's KKT certificate; (z, cost) or None.
        An interior point's solution is accurate to its tolerances only
        (1e-3 in the inputs that only linear slack penalties pin down, at
        Clarabel's defaults); the polished one to round-off, whatever the
        path to it. Only where the terminal ellipsoid does not bind at z
        (the condensed QP without it then has the same solution)."""
        ocp = self.ocp
        t = ocp.terminal
        n, N = ocp.n, ocp.N
        X = z[ocp.layout.states].reshape(N + 1, n)
        if t.kind == "ellipsoid" and X[-1] @ self._P_alpha @ X[-1] > 1.0 - 1e-6:
            return None
        cond = self._last_cond
        if cond is None:
            cond = self._condense(F, c)
        M, H, Hinv, G, g, W = cond
        if Hinv is None:
            return None
        U = z[ocp.layout.inputs]
        C, lo, _, _, _ = self._condensed_constraints(M, x0)
        sl = C @ U - lo
        band = 1e-6 * (1.0 + np.abs(lo))
        active = np.flatnonzero(np.abs(sl) <= band)
        sat = None
        if self._row_w is not None:
            sat = np.flatnonzero((sl < -band) & np.isfinite(self._row_w))
        out = self._bounded_qp(
            M, H, Hinv, G @ x0 + g, x0, soft=False, guess=(active, sat), polish=True
        )
        if out is None:
            return None
        Up, Xp, s_rows = out
        if t.kind == "ellipsoid" and Xp[-1] @ self._P_alpha @ Xp[-1] > 1.0:
            return None
        return self._condensed_result(x0, Up, Xp, 0.0, s_rows, W)

    def _linearise(self, z):
        """Dynamics linearised at z: X_{k+1} = Fx_k X_k + Fu_k u_k + c_k,
        returned as (F = [Fx Fu] (N, n, n + m), c (N, n))."""
        ocp = self.ocp
        N, n, m = ocp.N, ocp.n, ocp.m
        XU = self._xu
        XU[:, :n] = z[ocp.layout.states][: N * n].reshape(N, n)
        XU[:, n:] = z[ocp.layout.inputs].reshape(N, m)
        Xp, F = rk4_linearise(ocp.model, XU[:, :n], XU[:, n:], ocp.h, ocp.substeps)
        c = Xp - (F @ XU[:, :, None])[:, :, 0]
        return F, c

    def _update_qp(self, F, c):
        """Writes the linearisation into the QP's equality constraints."""
        n, N = self.ocp.n, self.ocp.N
        A = np.concatenate(
            [-F[:, :, :n], np.broadcast_to(np.eye(n), (N, n, n)), -F[:, :, n:]], axis=2
        )
        for k in range(N):
            self._dyn[k].evaluator().UpdateCoefficients(A[k], c[k])

    def _condense(self, F, c):
        """The equality-constrained part of the QP in the inputs alone.

        With X_0 = x0 the dynamics give X_k = M_k [x0; U; 1], M_0 = [I 0 0],
        M_{k+1} = Fx_k M_k + R_k, R_k = [0 (Fu_k in column block k) c_k].
        The recursion is a composition of affine maps, evaluated as a
        parallel prefix (log2 N batched products instead of N small ones).
        The cost Σ X_k'H_k X_k + h Σ u_k'R u_k becomes
        U'HU + 2U'(G x0 + g) + const, with v = [x0; U; 1]:
        Σ_{k≥1} X_k'H_k X_k + h Σ u_k'R u_k = v'Wv. Returns
        (M (N·n × nc), H, H⁻¹ (None if singular), G, g, W); H, G, g are
        views into W."""
        ocp = self.ocp
        n, m, N = ocp.n, ocp.m, ocp.N
        # A: the accumulated Fx products; B = [x0 | U | 1] columns of the
        # affine parts (the x0 block is added at the end).
        A = F[:, :, :n].copy()
        B = self._rhs
        B[:] = 0.0
        B.reshape(-1)[self._bu_flat] = F[:, :, n:].reshape(-1)
        B[:, :, -1] = c
        d = 1
        while d < N:
            B[d:] += A[d:] @ B[:-d]  # the right side is evaluated first
            A[d:] = A[d:] @ A[:-d]
            d *= 2
        B[:, :, :n] += A  # the x0 columns: (Fx_k ⋯ Fx_0) · I
        M = B.reshape(N * n, -1)  # a view of the work buffer: use before the next call
        HM = (self._Hx[1:] @ B).reshape(N * n, -1)
        W = M.T @ HM
        iu = slice(n, n + N * m)
        W[iu, iu] += self._Rbar  # now v'Wv = Σ_{k≥1} X_k'H_k X_k + h Σ u'Ru
        H = W[iu, iu]
        try:  # H ⪰ hR̄ ≻ 0: the inverse serves every solve of this QP
            Hinv = np.linalg.inv(H)
        except np.linalg.LinAlgError:
            Hinv = None
        return M, H, Hinv, W[iu, :n], W[iu, -1], W

    def _init_condensing(self):
        ocp = self.ocp
        n, m, N = ocp.n, ocp.m, ocp.N
        self._rhs = np.zeros((N, n, n + N * m + 1))
        k, i, j = np.meshgrid(np.arange(N), np.arange(n), np.arange(m), indexing="ij")
        # flat positions of Fu_k in B[k, :, block k]
        self._bu_flat = np.ravel_multi_index(
            (k.reshape(-1), i.reshape(-1), (n + k * m + j).reshape(-1)),
            self._rhs.shape,
        )
        self._xu = np.zeros((N, n + m))
        self._v = np.zeros(n + N * m + 1)
        self._v[-1] = 1.0
        # the bounds of X_1..X_N (the terminal box folded into X_N) and of U
        lo_x = np.full((N, n), -np.inf)
        hi_x = np.full((N, n), np.inf)
        if ocp.x_lo is not None:
            lo_x[:] = ocp.x_lo
            hi_x[:] = ocp.x_hi
        if ocp.terminal.kind == "box":
            hi_x[-1] = np.minimum(hi_x[-1], ocp.terminal.box)
            lo_x[-1] = np.maximum(lo_x[-1], -ocp.terminal.box)
        self._lo_x, self._hi_x = lo_x.reshape(-1), hi_x.reshape(-1)
        self._u_lo, self._u_hi = np.tile(ocp.u_lo, N), np.tile(ocp.u_hi, N)

    def prepare(self, z0) -> RtiPreparation:
        """The preparation phase of an RTI step.

        Everything but what needs the current state; ``solve(...,
        prepared=...)`` does the rest, the feedback phase. The result is the
        same as solving from `z0` directly.

        Parameters
        ----------
        z0 : numpy.ndarray
            The guess (a decision vector).

        Returns
        -------
        RtiPreparation
            The linearisation at `z0` and its condensed form.
        """
        z = np.array(z0, float)
        F, c = self._linearise(z)
        cond = None
        if self.fast_path:
            M, H, Hinv, G, g, W = self._condense(F, c)
            cond = (M.copy(), H, Hinv, G, g, W)  # M: a view of the work buffer
        return RtiPreparation(z, F, c, cond)

    def _condensed_step(self, F, c, x0, condensed=None):
        """(z, cost): the QP's solution from its condensed form, or None.

        The condensed QP in U: minimise U'HU + 2U'q subject to the input
        bounds and the state and terminal-box bounds written in U (slacks at
        zero). First the unconstrained minimiser is tried; if it violates a
        bound, the dual active-set solver (`dense_qp`). Its KKT point is the
        solution of the soft QP with all slacks zero exactly when every
        slack's group of multipliers sums to at most the slack weight (the
        exact-penalty condition); the ellipsoidal terminal set is checked at
        the result. Otherwise (the hard QP infeasible, the penalty condition
        fails, the ellipsoid binds) None: the caller solves the full QP with
        Clarabel. R ≻ 0 makes the condensed QP strictly convex, so the point
        returned is the QP's unique solution, as Clarabel would return it."""
        ocp = self.ocp
        cond = condensed if condensed is not None else self._condense(F, c)
        self._last_cond = cond  # (for `_polish`, if this step declines)
        M, H, Hinv, G, g, W = cond
        if Hinv is None:
            return None
        q = G @ x0 + g
        t = ocp.terminal
        soft_ellipsoid = t.kind == "ellipsoid" and ocp.soft_terminal
        terms = hi = None
        if soft_ellipsoid and self.memory.soft_last and not self._terminal_l2:
            # the last step violated the ellipsoid: try that QP first (its
            # solution, when it stays violated, is the soft QP's solution
            # whatever the plain QP would give); kept for the boundary search
            terms = self._ellipsoid_terms(M, x0)
            hi = self._penalised_qp(M, H, q, x0, self._terminal_l1, terms)
            if hi is not None and hi[2] > 0.0:
                self.soft_terminal_steps += 1
                return self._condensed_result(x0, *hi, W)
        self.memory.soft_last = False
        out = self._bounded_qp(M, H, Hinv, q, x0, soft=False)
        if out is None:
            return None
        Uf, X, s_rows = out
        if t.kind == "ellipsoid" and X[-1] @ t.P @ X[-1] > t.alpha:
            if not soft_ellipsoid:
                return None
            g0 = float(X[-1] @ t.P @ X[-1]) / t.alpha - 1.0
            if terms is None:
                terms = self._ellipsoid_terms(M, x0)
            out = self._soft_ellipsoid_step(M, H, q, x0, g0, terms, hi)
            if out is None:
                return None
            return self._condensed_result(x0, *out, W)
        return self._condensed_result(x0, Uf, X, 0.0, s_rows, W)

    def _condensed_result(self, x0, U, X, s_term, s_rows, W):
        """(z, cost) of a condensed step: inputs U, node states X_1..X_N
        (N, n), the terminal ellipsoid's slack s_term, the slacks of the
        state and terminal-box rows s_rows (None: all zero)."""
        ocp = self.ocp
        n, N = ocp.n, ocp.N
        v = self._v
        v[:n] = x0
        v[n:-1] = U
        z = np.zeros(ocp.nz)
        z[:n] = x0
        z[n : (N + 1) * n] = X.reshape(-1)
        z[ocp.layout.inputs] = U
        # the QP's cost there: v'Wv (nodes 1..N and inputs) and node 0
        cost = float(v @ (W @ v) + x0 @ (self._Hx[0] @ x0))
        if s_term > 0.0:
            z[ocp.layout.terminal_slack] = s_term
            cost += self._terminal_l1 * s_term + self._terminal_l2 * s_term**2
        if s_rows is not None:  # L1 only (`_row_w`)
            z[ocp.layout.slacks.start : ocp.layout.slacks.start + s_rows.size] = s_rows
            cost += float(self._group_w @ s_rows)
        self.memory.soft_last = s_term > 0.0
        return z, cost

    def _ellipsoid_terms(self, M, x0):
        """(Γ_N'(P/α)Γ_N, Γ_N'(P/α)X̄_N) with X_N = Γ_N U + X̄_N: the
        penalty μ·X_N'(P/α)X_N in U, the same for every μ of a step."""
        n = self.ocp.n
        GN = M[-n:, n:-1]
        XbN = M[-n:, :n] @ x0 + M[-n:, -1]
        PG = self._P_alpha @ GN
        return GN.T @ PG, PG.T @ XbN

    def _penalised_qp(self, M, H, q, x0, mu, terms):
        """The condensed QP with μ·(X_N'(P/α)X_N − 1) added to its cost
        (`terms`: `_ellipsoid_terms`), under the input and (hard) state
        bounds: (U, X (N, n), g, s_rows) with g = X_N'(P/α)X_N − 1 and the
        rows' slacks (`_bounded_qp`), or None (no certified solution, or a
        state bound whose multipliers break the exact-penalty condition)."""
        curvature, linear = terms
        H2 = H + mu * curvature
        q2 = q + mu * linear
        try:
            H2inv = np.linalg.inv(H2)
        except np.linalg.LinAlgError:
            return None
        out = self._bounded_qp(M, H2, H2inv, q2, x0, soft=True)
        if out is None:
            return None
        U, X, s_rows = out
        return U, X, float(X[-1] @ self._P_alpha @ X[-1]) - 1.0, s_rows

    def _bounded_qp(self, M, H, Hinv, q, x0, soft: bool, guess=None, polish=False):
        """min U'HU + 2q'U under the input bounds and the state and
        terminal-box bounds written in U: (U, X (N, n), s_rows) or None.
        With `_row_w` the softened rows carry their L1 penalty (the soft QP
        itself, solved by the bounded-multiplier dual active set) and s_rows
        are their slacks (None if all zero); otherwise they are hard, and
        None is returned when no certified solution exists or a slack
        group's multipliers exceed its weight (the soft QP would have that
        slack positive). The
        unconstrained minimiser first; if it violates a bound, the dual
        active-set solver, seeded with the rows active in the last solve of
        the same QP (`soft`: the soft-ellipsoid QP's own guess), since the
        row layout is fixed and the active set rarely changes from one
        sample to the next (`guess`: (active rows, saturated rows) instead;
        `polish`: the guess's repairs only, no dual active-set iterations).
        """
        ocp = self.ocp
        n, N = ocp.n, ocp.N
        U = -(Hinv @ q)
        v = self._v
        v[:n] = x0
        v[n:-1] = U
        X = M @ v
        if not self._within_bounds(X, U):
            if self._dense_stop is not None and self._dense_stop():
                return None
            C, lo, groups, Gam, Xf = self._condensed_constraints(M, x0)
            # Cap: a long active-set run means (near) infeasibility, which
            # Clarabel handles.
            if guess is None:
                guess = (
                    self.memory.active_guess_soft if soft else self.memory.active_guess
                )
            rw = self._row_w
            out = solve_dense_qp(
                2.0 * H,
                2.0 * q,
                C,
                lo,
                max_iter=0 if polish else 2 * U.size + 10,
                guess=None if guess is None else guess[0],
                Hinv=0.5 * Hinv,
                upper=rw,
                saturated=None if guess is None else guess[1],
                stop=self._dense_stop,
            )
            if out is None:
                return None
            U, lam, _ = out
            if rw is None:
                active, sat = np.flatnonzero(lam > 0.0), None
            else:
                sat = np.flatnonzero(lam >= rw)
                active = np.flatnonzero((lam > 0.0) & (lam < rw))
            if soft:
                self.memory.active_guess_soft = (active, sat)
            else:
                self.memory.active_guess = (active, sat)
            X = Xf + Gam @ U
            self.active_set_steps += 1
            if rw is not None:
                if sat.size:  # the slacks of the violated rows
                    viol = np.zeros(lo.size)
                    viol[sat] = (lo[sat] - C[sat] @ U).clip(0.0)
                    return U, X.reshape(N, n), groups @ viol
            elif groups is not None and (groups @ lam > self._group_w).any():
                return None
        return U, X.reshape(N, n), None

    def _soft_ellipsoid_step(self, M, H, q, x0, g0, terms, hi=None):
        """The condensed QP when the softened terminal ellipsoid is violated
        by the plain QP's solution: (U, X (N, n), s, s_rows) or None.

        The soft terminal constraint ‖L'X_N‖² ≤ 1 + s, s ≥ 0 with weight w
        (LL' = P/α) adds w·max(0, g), g = X_N'(P/α)X_N − 1, to the QP's
        cost. Its minimiser with w·g in place of that term (a QP in U with
        the curvature w·Γ_N'(P/α)Γ_N kept) is the soft QP's solution
        whenever it leaves g > 0: max(0, g) ≥ g everywhere, with equality
        there. If it lands inside (g ≤ 0) while the plain QP's solution is
        outside (g0 > 0, given), the solution lies on the boundary g = 0
        with a multiplier μ ∈ (0, w): the QP with μ·g added has a solution
        g(μ) that is continuous and non-increasing in μ, and the root of
        g(μ) = 0 (safeguarded secant, Illinois) is the hard-ellipsoid
        problem's KKT point with multiplier μ ≤ w, hence the soft problem's
        solution with s = 0. s = 0 is returned for it; None if no root is
        found to |g| ≤ 1e-10. hi: the μ = w solution when the caller has it."""
        w = self._terminal_l1
        if hi is None:
            hi = self._penalised_qp(M, H, q, x0, w, terms)
        if hi is None:
            return None
        if hi[2] > 0.0:
            if self._terminal_l2:
                # w1·s + w2·s² is not w1·max(0, g): the full QP decides
                return None
            self.soft_terminal_steps += 1
            return hi
        if not g0 > 0.0:
            return None

        # The secant runs on φ = 1 − 1/‖L'X_N‖ = 1 − (1 + g)^(−1/2) (as in
        # Moré & Sorensen's trust-region iteration) against log μ: the
        # multiplier ranges over decades below w, and where input bounds
        # bind g(μ) is flat over most of them. Bracket [a, b] in log μ with
        # φ > 0 at a (μ → 0: the plain QP's g0) and φ ≤ 0 at b (μ = w).
        def phi(g):
            return 1.0 - 1.0 / math.sqrt(max(1.0 + g, 1e-300))

        a, fa, b, fb = math.log(w) - 30.0, phi(g0), math.log(w), phi(hi[2])
        side = 0
        for _ in range(60):
            t_mu = b - fb * (b - a) / (fb - fa)
            if not a < t_mu < b:
                t_mu = 0.5 * (a + b)
            mu = math.exp(t_mu)
            out = self._penalised_qp(M, H, q, x0, mu, terms)
            if out is None:
                return None
            g = out[2]
            if abs(g) <= 1e-10:
                self.boundary_terminal_steps += 1
                return out[0], out[1], 0.0, out[3]
            f = phi(g)
            if f > 0.0:
                a, fa = t_mu, f
                if side == 1:
                    fb *= 0.5  # Illinois: the retained end's value halved
                side = 1
            else:
                b, fb = t_mu, f
                if side == -1:
                    fa *= 0.5
                side = -1
            if b - a <= 1e-13:
                break
        return None

    def needs_full_qp(self, z) -> bool:
        """Whether the next QP is likely to need the QP solver.

        A hint: it changes the time taken, and the result only to the QP
        solver's accuracy where its solution cannot be polished. True when the
        plan carries a state-box or terminal-box slack above the feasibility
        tolerance and (where the condensed path produces those slacks itself)
        the last QP step needed the QP solver too.

        Parameters
        ----------
        z : numpy.ndarray
            The plan (a decision vector).

        Returns
        -------
        bool
            The hint.
        """
        ocp = self.ocp
        if self._row_w is not None and not self.memory.declined:
            return False
        sl = ocp.slacks(z)
        if ocp.terminal.kind == "ellipsoid" and ocp.Tv is not None:
            sl = sl[:-1]  # the condensed path handles the soft ellipsoid
        return bool(sl.size and sl.max() > ocp.feasibility_tol)

    def _within_bounds(self, X, U):
        """Every input, state and terminal-box bound holds (False on NaN)."""
        x = X.reshape(-1)
        return bool(
            (x >= self._lo_x).all()
            and (x <= self._hi_x).all()
            and (U >= self._u_lo).all()
            and (U <= self._u_hi).all()
        )

    def _condensed_constraints(self, M, x0):
        """Rows C U ≥ lo of the hard QP in U, the matrix that sums the
        multipliers of each slack's rows (None for hard constraints), and
        the node states' map X = Xf + Γ U (from the condensing M at x0). The
        row layout is fixed (`_init_constraint_rows`): only the state rows
        change with the linearisation."""
        n = self.ocp.n
        Gam = M[:, n:-1]
        Xf = M[:, :n] @ x0 + M[:, -1]
        C, lo = self._C, self._lo
        nu = Gam.shape[1]
        r = 2 * nu
        il, ih = self._rows_lo, self._rows_hi
        if il.size:  # Γ_i U ≥ lo_i − X̄_i
            np.take(Gam, il, axis=0, out=C[r : r + il.size])
            np.subtract(self._bound_lo, Xf[il], out=lo[r : r + il.size])
            r += il.size
        if ih.size:  # −Γ_i U ≥ X̄_i − hi_i
            np.negative(Gam[ih], out=C[r : r + ih.size])
            np.subtract(Xf[ih], self._bound_hi, out=lo[r : r + ih.size])
            r += ih.size
        if self._box_rows:
            n = self.ocp.n
            box = self.ocp.terminal.box
            C[r : r + n] = Gam[-n:]
            np.negative(Gam[-n:], out=C[r + n : r + 2 * n])
            np.subtract(-box, Xf[-n:], out=lo[r : r + n])
            np.add(-box, Xf[-n:], out=lo[r + n : r + 2 * n])
        return C, lo, self._groups, Gam, Xf

    def _init_constraint_rows(self):
        """Buffers for `_condensed_constraints`: rows ±I (inputs), +Γ_i and
        −Γ_i for the node-state entries i with a finite lower and upper
        bound, ±Γ_N (terminal box), and the slack groups: which rows each
        slack covers (its multipliers' sum must stay below its L1 weight)."""
        ocp = self.ocp
        n, m, N = ocp.n, ocp.m, ocp.N
        nu = N * m
        if ocp.x_lo is not None:
            lo_t, hi_t = np.tile(ocp.x_lo, N), np.tile(ocp.x_hi, N)
            self._rows_lo = np.flatnonzero(np.isfinite(lo_t))
            self._rows_hi = np.flatnonzero(np.isfinite(hi_t))
            self._bound_lo, self._bound_hi = lo_t[self._rows_lo], hi_t[self._rows_hi]
        else:
            self._rows_lo = self._rows_hi = np.zeros(0, int)
        self._box_rows = ocp.terminal.kind == "box"
        nl, nh = self._rows_lo.size, self._rows_hi.size
        rows = 2 * nu + nl + nh + 2 * n * self._box_rows
        self._C = np.zeros((rows, nu))
        self._lo = np.zeros(rows)
        self._C[:nu] = np.eye(nu)
        self._C[nu : 2 * nu] = -np.eye(nu)
        self._lo[:nu] = np.tile(ocp.u_lo, N)  # U ≥ u_lo
        self._lo[nu : 2 * nu] = -np.tile(ocp.u_hi, N)  # −U ≥ −u_hi
        self._groups = None
        self._group_w = np.zeros(0)
        self._row_w = None
        """Per row, the bound on its multiplier (∞: hard), when the condensed
        path solves the soft QP itself ('component' softening, L1 only);
        None: it solves the hard QP and declines when a slack is needed."""
        if not ocp.soft:
            return
        # the softened entries (a hard entry's rows stay hard constraints)
        per = ocp.penalty == "component"
        L = ocp.layout
        groups = []
        S = ocp.soft_idx
        if L.state_slack_count:
            # slack of each node-state entry k·n + j (−1: hard)
            owner = np.full(N * n, -1)
            for k in range(N):
                owner[k * n + S] = k * S.size + np.arange(S.size) if per else k
            block = np.zeros((L.state_slack_count, rows))
            for r0, idx in ((2 * nu, self._rows_lo), (2 * nu + nl, self._rows_hi)):
                own = owner[idx]
                soft_rows = np.flatnonzero(own >= 0)
                block[own[soft_rows], r0 + soft_rows] = 1.0
            groups.append(block)
        if self._box_rows and ocp.soft_terminal:
            g = np.eye(n) if per else np.ones((1, n))
            block = np.zeros((g.shape[0], rows))
            r = 2 * nu + nl + nh
            block[:, r : r + n] = g
            block[:, r + n : r + 2 * n] = g
            groups.append(block)
        self._groups = np.concatenate(groups) if groups else np.zeros((0, rows))
        # each slack's L1 weight (the ellipsoid's slack has no rows here)
        w, w2 = ocp.slack_l1, ocp.slack_l2
        if ocp.terminal.kind == "ellipsoid" and ocp.Tv is not None:
            w, w2 = w[:-1], w2[:-1]
        self._group_w = w
        if per and w.size and not w2.any():
            # one slack per row (a component's lower and upper rows share
            # one, but never bind together): the soft QP is the L1 penalty
            # QP, whose multipliers are bounded by the rows' weights
            self._row_w = np.full(rows, np.inf)
            owned = self._groups.any(axis=0)
            self._row_w[owned] = (self._groups.T @ w)[owned]

    def solve(
        self,
        x0,
        z0=None,
        max_iterations: int | None = None,
        tol: float | None = None,
        time_budget: float = math.inf,
        defect_check: bool = True,
        infeasible_hint: bool = False,
        prepared: RtiPreparation | None = None,
    ) -> OcpResult:
        """Iterates from a guess until the step is small, the cap or the budget.

        Stops when ‖Δz‖∞ ≤ tol·max(1, ‖z‖∞), after `max_iterations` QPs, or when
        `time_budget` is spent. ``max_iterations = 1`` is the RTI step. Never
        raises on solver failure.

        Parameters
        ----------
        x0 : array_like
            The initial state of the horizon, shape (n,).
        z0 : numpy.ndarray or None
            The guess; None (or not finite): x0 at every node, zero inputs.
        max_iterations : int or None
            The cap; None: the solver's.
        tol : float or None
            The step tolerance; None: the solver's.
        time_budget : float
            Wall seconds for the solve (on `clock`).
        defect_check : bool
            Measure the solution's dynamics defect (`OcpResult.max_defect`).
        infeasible_hint : bool
            The hard problem is expected infeasible (e.g. the previous solution
            needed slacks), so the first QP goes straight to the QP solver. It
            changes the time taken, never the solution.
        prepared : RtiPreparation or None
            ``prepare(z0)`` done beforehand (`z0` is then ignored); the first
            iteration uses its linearisation.

        Returns
        -------
        OcpResult
            The solution, its status and its statistics.
        """
        ocp = self.ocp
        max_iterations = (
            self.max_iterations if max_iterations is None else max_iterations
        )
        tol = self.tol if tol is None else tol
        x0 = np.asarray(x0, float).reshape(ocp.n)
        if not ocp.valid_state(x0):
            # never hand a non-finite or overflowing state to the QP solvers
            return ocp.invalid_state_result()
        z0 = prepared.z if prepared is not None else z0
        if z0 is None or not np.isfinite(z0).all():
            z0 = ocp.compose(np.tile(x0, (ocp.N + 1, 1)), np.zeros((ocp.N, ocp.m)))
            prepared = None
        t0 = self.clock()
        run = _Iterate(np.array(z0, float))
        qp0 = self.qp_solves
        try:
            self._iterate(
                run, x0, prepared, max_iterations, tol, time_budget, t0, infeasible_hint
            )
        except Exception as err:  # never crash the loop
            run.ok, run.status = False, SolveStatus.SOLVER_FAILURE
            run.detail = f"exception: {err}"
        res = ocp.make_result(
            run.z,
            run.status,
            run.it,
            self.clock() - t0,
            usable=run.ok,
            detail="" if run.ok else run.detail,
            defect_check=defect_check,
            cost=run.cost,
            owned=True,
        )
        res.qp_solver_calls = self.qp_solves - qp0
        return res


class RtiSolver(SqpSolver):
    """The real-time iteration: one Gauss–Newton QP per solve.

    From the guess (the shifted previous plan), in two phases (`prepare`
    before the state is known, ``solve(..., prepared=...)`` after). Its status
    is RTI_STEP when the QP is solved.

    Parameters
    ----------
    ocp : MultipleShootingOCP
        The transcription to solve.
    qp_options : dict or None
        Options of `qp_solver`.
    qp_solver : str
        The QP solver of the steps the condensed dual active-set method
        declines ('clarabel').
    fast_path : bool
        Solve the QPs condensed where they allow it (False: every QP goes to
        `qp_solver`).
    clock : callable
        Seconds, for the time budget (tests inject a fake one).
    max_iterations : int
        The iteration cap of a solve.
    tol : float
        The relative step tolerance: ‖Δz‖∞ ≤ tol·max(1, ‖z‖∞).
    line_search : bool
        Shorten each step by a line search on the exact-penalty merit
        (docs/theory.md §2).
    """

    def solve(
        self,
        x0,
        z0=None,
        time_budget: float = math.inf,
        defect_check: bool = False,
        infeasible_hint: bool = False,
        prepared: RtiPreparation | None = None,
        **_ignored,
    ) -> OcpResult:
        """One QP at an initial state, from the guess or its preparation.

        Its one QP stops, with nothing usable, if `time_budget` runs out
        inside it (docs/theory.md §2, *Deadline*).

        Parameters
        ----------
        x0 : array_like
            The initial state of the horizon, shape (n,).
        z0 : numpy.ndarray or None
            The guess; None (or not finite): x0 at every node, zero inputs.
        time_budget : float
            Wall seconds for the solve.
        defect_check : bool
            As `SqpSolver.solve`.
        infeasible_hint : bool
            As `SqpSolver.solve`.
        prepared : RtiPreparation or None
            ``prepare(z0)`` done beforehand.
        **_ignored
            Arguments of the other solvers' ``solve``, not used.

        Returns
        -------
        OcpResult
            The step's result.
        """
        return SqpSolver.solve(
            self,
            x0,
            z0,
            1,
            self.tol,
            time_budget,
            defect_check=defect_check,
            infeasible_hint=infeasible_hint,
            prepared=prepared,
        )
