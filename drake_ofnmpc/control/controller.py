"""Sampled-data QIH-NMPC as a Drake discrete-update system (eq 3.2, docs/theory.md §2).

At t_0 = 0 (initialization event) and every t_i = iδ (periodic event, offset
δ) the controller reads `estimated_state`, solves the OCP warm-started from
its previous plan shifted by δ, and writes u_i = u*_0 into discrete state.
The `control` port publishes that state: u is held on [t_i, t_i + δ) — a true
zero-order hold with no direct feedthrough.

Ports::

                        ┌────────────────┐
    estimated_state ───►│ NmpcController ├──► control      (u, held)
                        │                ├──► diagnostics  (see DIAGNOSTICS)
                        └────────────────┘

Everything a run carries lives in the Context: what determines an update
in its discrete state (the held u, the last plan, its age, the last valid
state), and in a per-Context cache entry (`RunMemory`, Drake's way for a
logger's log) the sample records and two speed-ups that change only the
path to the same QP solution, not the solution: the condensed QP's
active-set guess and the rti preparation (used only for the plan it was
made from). Two Simulators on one diagram, or two runs of one, never
share or carry anything; `solve_log(context)` gives a run's records. A
cloned Context gives the same update to round-off — 1e-12,
tests/test_controller.py; measured 1.8e-15 on 2 of 13 active-set samples
— but for the wall-clock entries of the diagnostics (`sample_time`,
`feedback_time`, `over_budget`). The initialization event empties the
memory, so a diagram simulated again repeats the earlier run bit for bit
(tests/test_controller.py). The records never feed back into behaviour.

Event order at a sample t_i (Drake: unrestricted updates, then publishes):
the update reads `estimated_state` at t_i and writes the new u into the
discrete state; a logger or other system that publishes at t_i (a
periodic publish event) sees the u computed at t_i, while a system
evaluating `control` during the integration step that ends at t_i sees
the previous u.

Failures never raise mid-simulation and never emit NaN: if a solve fails (or
the state is not finite) the controller applies the shifted previous plan
while it lasts, else the LQR law saturated to U, and says so on
`diagnostics`.
"""

import dataclasses
import math
import time
import weakref

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer

from .. import validation as V
from ..models.interface import PredictionModel
from ..validation import MAX_MAGNITUDE as MAX_STATE
from .config import ControllerConfig
from .nlp import NlpOcpSolver
from .ocp import OcpDescription, SolveStatus, symmetric_state_bound
from .prediction import rk4_step
from .sqp import RtiSolver, SqpMemory, SqpSolver, decayed_max
from .terminal import TerminalIngredients, compute_terminal_ingredients
from .threads import no_collection_pause, one_blas_thread
from .transcription import MultipleShootingOCP

SAMPLE_STATUS = (
    "converged",  # SQP fixed point ‖Δz‖∞ ≤ sqp_tolerance, or the NLP solver's success
    "rti_step",  # rti mode: the sample's one QP solved (the mode's criterion)
    "iteration_cap",  # sqp_max_iterations reached first (its u is applied)
    "time_budget",  # the sample's time_budget spent first: the last iterate's u
    "solver_failure",  # QP/NLP failed or returned non-finite values: fallback
    "injected_failure",  # a fault window (FaultConfig) declared it failed: fallback
    "invalid_input",  # estimated_state not finite or beyond 1e6: last valid used
    "no_descent",  # converged modes: the line search found no merit decrease
    # before convergence; the last accepted iterate's u is applied
)
"""Codes of the `status` diagnostic, one per sample (index = code)."""

CONVERGED_MAX_ITERATIONS = 200
"""The SQP's iteration cap in the converged mode (and at cold starts of the
sqp mode): a safety net, not a budget. Measured with the line search on
the two-link arm's peaking samples: up to 66 iterations (linear progress
at a large penalty parameter), where Ipopt takes 18–32."""

DIAGNOSTICS = (
    "success",  # 1 iff status is converged or rti_step (the mode's criterion)
    "status",  # index into SAMPLE_STATUS
    "hard_feasible",  # 1 if every slack ≤ feasibility_tol
    "max_slack",  # largest slack of the solution
    "cost",  # V estimate: optimal cost of the solved problem (NaN on failure)
    "iterations",  # QP or NLP iterations (−1: not reported)
    "fallback",  # 0 none, 1 shifted plan, 2 saturated LQR
    "invalid_state",  # 1 if estimated_state was not finite (last valid used)
    "over_budget",  # 1 if the sample took longer than its budget (δ if none)
    "measurement_fault",  # the `measurement_fault` input at t_i (0 if unconnected)
    "qp_solver_calls",  # SQP modes: QPs sent to Clarabel (0: all solved condensed)
    "sample_time",  # wall time of the whole sample [s] (with the next preparation)
    "feedback_time",  # wall time from reading X̂ to u [s] (rti split: feedback only)
    "max_abs_u_plan",  # max |U| of the solution applied, before any clip (NaN: fallback)
)
"""Layout of the `diagnostics` port."""
# indices into the diagnostics vector
_D_SUCCESS = DIAGNOSTICS.index("success")
_D_STATUS = DIAGNOSTICS.index("status")
_D_HARD_FEASIBLE = DIAGNOSTICS.index("hard_feasible")
_D_MAX_SLACK = DIAGNOSTICS.index("max_slack")
_D_COST = DIAGNOSTICS.index("cost")
_D_ITERATIONS = DIAGNOSTICS.index("iterations")
_D_FALLBACK = DIAGNOSTICS.index("fallback")
_D_INVALID_STATE = DIAGNOSTICS.index("invalid_state")
_D_OVER_BUDGET = DIAGNOSTICS.index("over_budget")
_D_MEASUREMENT_FAULT = DIAGNOSTICS.index("measurement_fault")
_D_QP_SOLVER_CALLS = DIAGNOSTICS.index("qp_solver_calls")
_D_SAMPLE_TIME = DIAGNOSTICS.index("sample_time")
_D_FEEDBACK_TIME = DIAGNOSTICS.index("feedback_time")
_D_MAX_ABS_U_PLAN = DIAGNOSTICS.index("max_abs_u_plan")


@dataclasses.dataclass
class SolveRecord:
    t: float
    x: np.ndarray
    u: np.ndarray
    diagnostics: np.ndarray
    wall_s: float
    """The whole sample (with the rti preparation of the next one)."""
    status: str
    feedback_s: float = math.nan
    """From reading X̂ to u (equal to wall_s without the rti split)."""


class RunMemory:
    """What one run of a controller carries besides its discrete state,
    kept per Context (a cache entry): the sample records and the speed-ups
    of its solves. Copied with the Context; emptied by the initialization
    event."""

    def __init__(self, sqp: bool, prep_s: float = 0.0, qp_s=None, qp_overhead_s=None):
        self.records: list[SolveRecord] = []
        """One `SolveRecord` per sample, in order."""
        self.prep_plan = None
        """The plan the kept rti preparation was made for."""
        self.prep = None
        """That preparation (`RtiPreparation`)."""
        self._qp_timing = dict(qp_solver_s=qp_s, qp_overhead_s=qp_overhead_s)
        self.sqp = SqpMemory(**self._qp_timing) if sqp else None
        """The SQP's active-set guesses and expected QP solver times
        (`SqpMemory`; None: no SQP)."""
        self._prep_s0 = float(prep_s)
        self.prep_s = self._prep_s0
        """The wall time an rti preparation is expected to take [s] (the
        largest of the recent ones, discounted as `SqpMemory.qp_solver_s`),
        kept out of the solve's share of a sample's budget."""

    def clear(self):
        """Forgets the records and the speed-ups (a new run)."""
        self.records.clear()
        self.prep_plan = self.prep = None
        self.prep_s = self._prep_s0
        if self.sqp is not None:
            self.sqp = SqpMemory(**self._qp_timing)


def _status_code(invalid, injected, ok, res) -> str:
    """The sample's `SAMPLE_STATUS` code."""
    if invalid:
        return "invalid_input"
    if injected:
        return "injected_failure"
    if not ok:
        return (
            "time_budget" if res.status is SolveStatus.TIME_BUDGET else "solver_failure"
        )
    return res.status.value  # a usable solution: the solver's status


def _record_solve(diag, code, ok, res, fallback) -> None:
    """Writes what the solve gave into the sample's diagnostics row."""
    diag[_D_STATUS] = SAMPLE_STATUS.index(code)
    diag[_D_SUCCESS] = float(code in ("converged", "rti_step"))
    diag[_D_HARD_FEASIBLE] = float(ok and res.hard_feasible)
    diag[_D_MAX_SLACK] = res.max_slack if ok else math.nan
    diag[_D_COST] = res.cost if ok else math.nan
    diag[_D_ITERATIONS] = res.iterations
    diag[_D_FALLBACK] = fallback
    diag[_D_QP_SOLVER_CALLS] = res.qp_solver_calls
    diag[_D_MAX_ABS_U_PLAN] = float(np.abs(res.U).max()) if ok else math.nan


_TERMINAL_CACHE: dict = {}
"""id(model) -> (a weak reference to it, {what the ingredients depend on:
TerminalIngredients}); an entry goes with its model."""


def _terminal_for(config, model):
    """The terminal ingredients the config asks for (its level as
    ``config.terminal_alpha`` says; a box terminal set samples it), computed
    once per model, weights, bounds, κ fraction and level choice (a run's
    state-feedback twin and a study's cases share them). Each controller
    gets its own copy."""
    Q, R = config.weights(model.n, model.m)
    x_lo, x_hi = config.state_bounds(model.n)
    u_bounds = config.input_bounds(model.m)
    x_max = symmetric_state_bound(x_lo, x_hi)
    alpha = config.terminal_alpha if config.terminal_set == "ellipsoid" else "sampled"
    key = repr(
        (
            np.asarray(Q, float).tolist(),
            np.asarray(R, float).tolist(),
            np.asarray(u_bounds, float).tolist(),
            None if x_max is None else np.asarray(x_max, float).tolist(),
            float(config.kappa_fraction),
            alpha,
        )
    )
    key += repr((id(model.dynamics), id(model.symbolic)))  # (fields replaced)
    entry = _TERMINAL_CACHE.get(id(model))
    if entry is None or entry[0]() is not model:
        entry = (weakref.ref(model), {})
        _TERMINAL_CACHE[id(model)] = entry
        weakref.finalize(model, _TERMINAL_CACHE.pop, id(model), None)
    per_model = entry[1]
    if key not in per_model:
        per_model[key] = compute_terminal_ingredients(
            model, Q, R, u_bounds, x_max, config.kappa_fraction, alpha=alpha
        )
    return dataclasses.replace(per_model[key])


def _solver_for(config, ocp, clock):
    """The solver of the OCP the config names: Ipopt's NLP, or the SQP
    (its rti variant in rti mode)."""
    solver = config.effective_solver
    if solver != "sqp":
        return NlpOcpSolver(ocp, solver, dict(config.solver_options))
    kind = RtiSolver if config.mode == "rti" else SqpSolver
    return kind(
        ocp,
        dict(config.solver_options),
        fast_path=bool(config.condensed_qp),
        clock=clock,
        max_iterations=config.sqp_max_iterations,
        tol=config.sqp_tolerance,
        line_search=bool(config.sqp_line_search),
    )


class NmpcController(LeafSystem):
    """Sampled-data NMPC on a Drake MathematicalProgram built once.

    A discrete-update system: every δ it reads the estimated state X̂,
    solves the finite-horizon OCP (docs/theory.md §2) and holds the first
    input until the next sample (zero-order hold); its `diagnostics` port
    reports each sample (`DIAGNOSTICS`, status codes `SAMPLE_STATUS`).

    Parameters
    ----------
    config : ControllerConfig
        The controller's settings.
    model : PredictionModel
        The model it predicts with.
    terminal : TerminalIngredients or None
        The terminal penalty and set; None: computed from the config, the
        level as ``config.terminal_alpha`` says.
    name : str or None
        The system's name; None: 'nmpc'.
    clock : callable
        Seconds, for the time budget and the timing diagnostics (default
        `time.perf_counter`; tests inject a fake one, so that no assertion
        depends on the machine's speed).

    Raises
    ------
    ValueError
        A config or model of the wrong type, or a config field that does not
        fit the model, named.
    """

    def __init__(
        self,
        config: ControllerConfig,
        model: PredictionModel,
        terminal: TerminalIngredients | None = None,
        name: str | None = None,
        clock=time.perf_counter,
    ):
        LeafSystem.__init__(self)
        self.clock = clock
        if not isinstance(config, ControllerConfig):
            raise ValueError(
                f"NmpcController: config must be a ControllerConfig, got "
                f"{type(config).__name__}"
            )
        if not isinstance(model, PredictionModel):
            raise ValueError(
                f"NmpcController: model must be a PredictionModel, got "
                f"{type(model).__name__}"
            )
        config.validate(n=model.n, m=model.m)
        self.config = config
        self.model = model
        n, m = model.n, model.m
        self.n, self.m = n, m
        self.terminal = (
            terminal if terminal is not None else _terminal_for(config, model)
        )
        self.description = OcpDescription.from_config(config, model, self.terminal)
        """What the OCP is (`OcpDescription`); `ocp` its transcription."""
        self.ocp = MultipleShootingOCP(self.description)
        self.solver = _solver_for(config, self.ocp, clock)
        """The OCP's solver (`NlpOcpSolver`, `SqpSolver` or `RtiSolver`):
        ``solve(x0, guess) -> OcpResult``."""
        self.sqp = self.solver if isinstance(self.solver, SqpSolver) else None
        self._shift = config.shift
        self._budget = config.budget
        """Wall-clock budget of a sample [s] (inf: none)."""
        self._deadline = self._budget if math.isfinite(self._budget) else config.delta
        """A sample longer than this is flagged over_budget."""
        self._rti_split = (
            self.sqp is not None and config.mode == "rti" and config.rti_preparation
        )
        self._timing0 = self._timing_at_start()
        self._memory = self._new_memory()
        """The memory of `compute` calls made without a Context."""
        self._memory_entry = self.DeclareCacheEntry(
            "run_memory",
            ValueProducer(
                allocate=lambda: Value[object](self._new_memory()),
                calc=lambda context, value: None,
            ),
            prerequisites_of_calc={self.nothing_ticket()},
        )
        self.force_failure = False
        """Test hook: when True every solve is treated as failed."""
        self.failure_window = (0.0, 0.0)
        """[start, end): solves at these times are treated as failed."""

        self._declare_ports_and_events(config)
        self.set_name(V.system_name("NmpcController", name, "nmpc"))

    def _declare_ports_and_events(self, config):
        """The ports, the discrete state groups and the sample events."""
        n, m = self.n, self.m
        self._x_port = self.DeclareVectorInputPort("estimated_state", n)
        # Optional: a sensor's fault flag, reported on the diagnostics port.
        self._fault_port = self.DeclareVectorInputPort("measurement_fault", 1)
        self._u_index = self.DeclareDiscreteState(m)
        self._tau = float(config.delay)
        # u computed at t_i, waiting to be applied at t_i + τ (only if τ > 0)
        self._pending_index = self.DeclareDiscreteState(m) if self._tau > 0 else None
        self._plan_index = self.DeclareDiscreteState(self.ocp.nz)
        # meta = [plan_valid, plan_age, have_last_x, last_x (n)]
        self._meta_index = self.DeclareDiscreteState(3 + n)
        self._diag_index = self.DeclareDiscreteState(len(DIAGNOSTICS))
        self._u_port = self.DeclareStateOutputPort("control", self._u_index)
        self._diag_port = self.DeclareStateOutputPort("diagnostics", self._diag_index)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            config.delta, config.delta, self._update
        )
        if self._tau > 0:
            # Applies the pending input at t_i + τ. With τ = δ this coincides
            # with the next solve; each handler writes only its own groups, so
            # the input applied at t_{i+1} is the one computed at t_i.
            self.DeclarePeriodicUnrestrictedUpdateEvent(
                config.delta, self._tau, self._apply_pending
            )

    def Clone(self):
        """A new controller with the same configuration, model, terminal
        ingredients, fault window and name (Drake's C++ Clone cannot copy a
        Python system: this one builds it afresh)."""
        c = NmpcController(
            dataclasses.replace(self.config),
            self.model,
            self.terminal,
            self.get_name(),
            clock=self.clock,
        )
        c.failure_window = tuple(self.failure_window)
        return c

    # ---------------------------------------------------------------- ports
    def get_input_port_estimated_state(self):
        """The input port of the state (or its estimate) the OCP starts from."""
        return self._x_port

    def get_input_port_measurement_fault(self):
        """The optional input port of the sensor's fault flag (1: the
        measurement is missing; the controller keeps its safe input)."""
        return self._fault_port

    def get_output_port_control(self):
        """The output port of the held input u (m wide)."""
        return self._u_port

    def get_output_port_diagnostics(self):
        """The output port of the last sample's diagnostics (`DIAGNOSTICS`)."""
        return self._diag_port

    # --------------------------------------------------------------- logic
    def lqr_input(self, x) -> np.ndarray:
        """The saturated LQR law at a state.

        Parameters
        ----------
        x : array_like
            The state, shape (n,).

        Returns
        -------
        numpy.ndarray
            clip(−Kx, u_lo, u_hi), shape (m,).
        """
        u = -self.terminal.K @ np.asarray(x, float)
        return np.clip(u, self.ocp.u_lo, self.ocp.u_hi)

    BUDGET_MARGIN = 0.1
    """The share of a sample's budget kept back from its solve: the solver
    checks the clock between steps (a dual active-set step, a QP solver
    iteration, a line-search trial, ~0.05–0.5 ms on the two-link arm), so
    it may end that much past its own deadline, and what follows the solve
    (the rti preparation) may take longer than expected."""

    def _new_memory(self) -> RunMemory:
        return RunMemory(self.sqp is not None, *self._timing0)

    def _timing_at_start(self):
        """Under a budget, what a run expects before it has measured
        anything: (the wall time of one rti preparation, 0 without the
        split; the QP solver's expected time and overhead,
        `SqpSolver.qp_timing`), all from the plan at the origin. The same
        calls warm the code paths a first sample takes. (0, None, None)
        without a budget."""
        if self.sqp is None or not math.isfinite(self._budget):
            return 0.0, None, None
        z = self.lqr_rollout(np.zeros(self.n))
        return (self._preparation_time(z), *self.sqp.qp_timing(z))

    def _preparation_time(self, z) -> float:
        """The wall time of one preparation of plan z (the larger of a
        second and a third call: the first is a cold one); 0 without a
        preparation phase."""
        if not self._rti_split:
            return 0.0
        times = []
        for _ in range(3):
            start = self.clock()
            self.sqp.prepare(z)
            times.append(max(0.0, self.clock() - start))
        return max(times[1:])

    def lqr_rollout(self, x) -> np.ndarray:
        """A plan under the saturated LQR law (the cold start under a time budget).

        Parameters
        ----------
        x : array_like
            The initial state, shape (n,).

        Returns
        -------
        numpy.ndarray
            The decision vector of the plan: X_{k+1} the prediction model's RK4
            step from X_k under u_k = clip(−K X_k).
        """
        ocp = self.ocp
        X = np.empty((ocp.N + 1, self.n))
        U = np.empty((ocp.N, self.m))
        X[0] = x
        for k in range(ocp.N):
            U[k] = self.lqr_input(X[k])
            X[k + 1] = rk4_step(self.model.f, X[k], U[k], ocp.h, ocp.substeps)
            if not np.isfinite(X[k + 1]).all():
                X[k + 1 :] = X[k]
                U[k:] = 0.0
                break
        return ocp.compose(X, U)

    def compute(self, x, plan, meta, u_during=None, fail=False, memory=None):
        """One sample, as the discrete update computes it.

        Runs with one BLAS thread (`threads.one_blas_thread`) and no garbage
        collection (`threads.no_collection_pause`). A pure function of
        its arguments, but for the path its solver takes to the solution
        (`memory`).

        Parameters
        ----------
        x : array_like
            The (estimated) state read at the sample, shape (n,).
        plan, meta : numpy.ndarray
            The discrete state, as `plan_and_meta` returns it.
        u_during : array_like or None
            The input acting while the sample is computed (for delay
            compensation).
        fail : bool
            Treat this solve as failed (an injected solver failure).
        memory : RunMemory or None
            The run's speed-ups, updated (a Context's: `run_memory`); None:
            the controller's own, shared by every call without one.

        Returns
        -------
        u : numpy.ndarray
            The input to hold, shape (m,).
        plan, meta : numpy.ndarray
            The new discrete state.
        diagnostics : numpy.ndarray
            The sample's row of `DIAGNOSTICS`.
        wall : float
            The sample's time on the clock [s].
        status : int
            The sample's status code (`SAMPLE_STATUS`).
        """
        memory = self._memory if memory is None else memory
        if self.sqp is not None:
            self.sqp.memory = memory.sqp
        with one_blas_thread(), no_collection_pause():
            return self._compute(x, plan, meta, u_during, fail, memory)

    def _compute(self, x, plan, meta, u_during, fail, memory):
        """One sample: (u, new plan, new meta, diagnostics, record info).

        fail: treat this solve as failed (fault injection).
        u_during: the input that acts over the delay [t_i, t_i + τ) (used by
        the delay compensation). A pure function of its arguments (the OCP
        object is a workspace whose bounds and guess are overwritten at every
        call; the rti preparation kept for the next call is a function of the
        plan it returns, and is used only for that same plan)."""
        t0 = self.clock()  # the whole sample: shift, solve, fallbacks
        n, cfg = self.n, self.config
        x = np.asarray(x, float).reshape(n)
        plan_valid, plan_age, have_last = bool(meta[0]), int(meta[1]), bool(meta[2])
        last_x = np.asarray(meta[3 : 3 + n], float)
        invalid = not np.isfinite(x).all() or np.abs(x).max() > MAX_STATE
        if invalid:
            x = last_x if have_last else np.zeros(n)
        x_measured = x
        if self._tau > 0 and cfg.delay_compensation and u_during is not None:
            # Solve for the state at t_i + τ, when u_i will act.
            steps = max(1, math.ceil(self._tau / self.ocp.h * self.ocp.substeps))
            x = rk4_step(self.model.f, x, np.asarray(u_during, float), self._tau, steps)
        diag = np.zeros(len(DIAGNOSTICS))
        diag[_D_INVALID_STATE] = float(invalid)
        z0, prep, iterations = self._guess(x, plan, plan_valid, memory)
        # the previous solution needed slacks: the hard QP is likely infeasible
        hint = bool(
            plan_valid and self.sqp is not None and self.sqp.needs_full_qp(plan)
        )
        # the rti preparation of the next sample comes out of the budget
        # too, and BUDGET_MARGIN of it covers the solver's last steps
        # between two of its checks of the clock
        reserve = memory.prep_s if self._rti_split else 0.0
        share = self._budget * (1.0 - self.BUDGET_MARGIN) - reserve
        res = self.solver.solve(
            x,
            z0,
            max_iterations=iterations,
            time_budget=share - (self.clock() - t0),
            defect_check=False,
            infeasible_hint=hint,
            prepared=prep,
        )
        injected = bool(self.force_failure or fail)
        ok = res.usable and not injected
        if ok:
            u = np.minimum(np.maximum(res.U[0], self.ocp.u_lo), self.ocp.u_hi)
            new_plan = res.z
            new_meta_plan = (1.0, 0.0)
            fallback = 0
        else:
            u, fallback, new_meta_plan = self._fallback(x, plan, plan_valid, plan_age)
            new_plan = plan
            if not (plan_valid or injected) and res.status is SolveStatus.TIME_BUDGET:
                # a cold start out of time: the saturated LQR law's rollout
                # (whose first input u is) becomes the plan, so that the
                # next sample starts warm from it instead of cold again
                new_plan, new_meta_plan = z0, (1.0, 0.0)
        if not np.isfinite(u).all():  # cannot happen; never emit NaN
            u = np.zeros(self.m)
            fallback = 2
        code = _status_code(invalid, injected, ok, res)
        _record_solve(diag, code, ok, res, fallback)
        feedback = self.clock() - t0
        if self._rti_split:
            self._prepare_next(memory, new_plan, new_meta_plan[0] > 0.5, plan)
        wall = self.clock() - t0
        diag[_D_SAMPLE_TIME] = wall
        diag[_D_FEEDBACK_TIME] = feedback
        diag[_D_OVER_BUDGET] = float(wall > self._deadline)
        new_meta = np.concatenate(
            [new_meta_plan, [1.0 if (have_last or not invalid) else 0.0], x_measured]
        )
        return u, new_plan, new_meta, diag, wall, code

    def _prepare_next(self, memory, new_plan, valid, plan):
        """The rti preparation of the next sample, for `new_plan` (a
        fallback keeps `plan`, whose preparation is kept already), timed
        into `RunMemory.prep_s`."""
        if valid and new_plan is not plan:
            t_prep = self.clock()
            self._keep_preparation(
                memory, new_plan, self.sqp.prepare(self._warm_start(new_plan))
            )
            t_prep = self.clock() - t_prep
            memory.prep_s = decayed_max(t_prep, memory.prep_s)
        else:
            # no preparation this sample: its expectation is discounted all
            # the same, so that one slow one cannot keep the solves short
            memory.prep_s *= SqpSolver.QP_TIME_DECAY

    def _guess(self, x, plan, plan_valid, memory):
        """(z0, rti preparation or None, iteration cap or None) of a sample:
        the shifted plan (and its preparation in rti), or at a cold start the
        saturated LQR law's rollout (rti: one RTI step from it, refined by
        the next samples' steps)."""
        cfg, split = self.config, self._rti_split
        prep = self._preparation_for(memory, plan) if (split and plan_valid) else None
        z0 = None
        if plan_valid and prep is None:
            z0 = self._warm_start(plan)
            if split:  # no preparation was made for this plan: make it now
                prep = self._keep_preparation(memory, plan, self.sqp.prepare(z0))
        if not plan_valid and self.sqp is not None:
            z0, prep = self.lqr_rollout(x), None
        iterations = None
        if self.sqp is not None and cfg.mode != "rti":
            iterations = (
                cfg.sqp_max_iterations
                if cfg.mode == "sqp" and plan_valid
                else max(CONVERGED_MAX_ITERATIONS, cfg.sqp_max_iterations)
            )
        return z0, prep, iterations

    def _fallback(self, x, plan, plan_valid, plan_age):
        """(u, fallback code, (plan_valid, plan_age)) of a failed sample: the
        shifted previous plan while it lasts, else the saturated LQR law."""
        age = plan_age + 1
        idx = self._shift * age
        if plan_valid and idx < self.ocp.N:
            _, U = self.ocp.split(plan)
            u = np.clip(
                np.asarray(U).reshape(self.ocp.N, self.m)[idx],
                self.ocp.u_lo,
                self.ocp.u_hi,
            )
            return u, 1, (1.0, float(age))
        return self.lqr_input(x), 2, (0.0, 0.0)

    def _warm_start(self, plan):
        """The guess for the next solve: `plan` shifted by one sample."""
        return self.ocp.shifted(
            plan,
            self._shift,
            self.terminal.K,
            tail_states=self.sqp is None,  # the NLP solvers use all of it
        )

    @staticmethod
    def _preparation_for(memory, plan):
        """The rti preparation made for `plan`, if the last one was."""
        key = memory.prep_plan
        if key is not None and key.shape == np.shape(plan) and (key == plan).all():
            return memory.prep
        return None

    @staticmethod
    def _keep_preparation(memory, plan, prep):
        """Keeps `prep` (the preparation phase for the sample after the one
        that returned `plan`) until a call with another plan."""
        memory.prep_plan = np.array(plan, float)
        memory.prep = prep
        return prep

    def _input_during_delay(self, context):
        """The input acting on [t_i, t_i + τ): the held u if τ < δ; with
        τ = δ the pending one, applied at this same instant."""
        if self._tau >= self.config.delta * (1 - 1e-12):
            return context.get_discrete_state(self._pending_index).get_value()
        return context.get_discrete_state(self._u_index).get_value()

    def run_memory(self, context) -> RunMemory:
        """The memory of the run a Context holds (its records and speed-ups).

        Parameters
        ----------
        context : pydrake.systems.framework.Context
            This system's context, or the root context of a diagram that
            holds it.

        Returns
        -------
        RunMemory
            That Context's own memory (not a copy).
        """
        own = context
        try:
            self.ValidateContext(context)
        except RuntimeError:
            own = self.GetMyContextFromRoot(context)
        return self._memory_entry.get_mutable_cache_entry_value(
            own
        ).GetMutableValueOrThrow()

    def solve_log(self, context) -> list[SolveRecord]:
        """The sample records of the run a Context holds.

        Parameters
        ----------
        context : pydrake.systems.framework.Context
            This system's context, or the root context of a diagram that
            holds it.

        Returns
        -------
        list of SolveRecord
            One record per sample since the last initialization, in order
            (the Context's own list: copy it to keep it past the next run).
        """
        return self.run_memory(context).records

    def _initialize(self, context, state):
        self.run_memory(context).clear()  # a new run starts afresh
        return self._update(context, state)

    def _update(self, context, state):
        x = self._x_port.Eval(context)
        plan = context.get_discrete_state(self._plan_index).get_value()
        meta = context.get_discrete_state(self._meta_index).get_value()
        u_during = self._input_during_delay(context) if self._tau > 0 else None
        t = context.get_time()
        fail = V.in_window(t, *self.failure_window)
        memory = self.run_memory(context)
        u, plan, meta, diag, wall, status = self.compute(
            x, plan, meta, u_during, fail, memory
        )
        if self._fault_port.HasValue(context):
            diag[_D_MEASUREMENT_FAULT] = float(self._fault_port.Eval(context)[0])
        ds = state.get_mutable_discrete_state()
        target = self._u_index if self._tau == 0 else self._pending_index
        ds.get_mutable_vector(target).SetFromVector(u)
        ds.get_mutable_vector(self._plan_index).SetFromVector(plan)
        ds.get_mutable_vector(self._meta_index).SetFromVector(meta)
        ds.get_mutable_vector(self._diag_index).SetFromVector(diag)
        memory.records.append(
            SolveRecord(
                context.get_time(),
                np.array(x),
                u.copy(),
                diag.copy(),
                wall,
                status,
                float(diag[_D_FEEDBACK_TIME]),
            )
        )
        return EventStatus.Succeeded()

    def _apply_pending(self, context, state):
        pending = context.get_discrete_state(self._pending_index).get_value()
        state.get_mutable_discrete_state().get_mutable_vector(
            self._u_index
        ).SetFromVector(pending)
        return EventStatus.Succeeded()

    def plan_and_meta(self, context):
        """The discrete state a context holds, as `compute` takes it.

        Parameters
        ----------
        context : pydrake.systems.framework.Context
            This system's context.

        Returns
        -------
        plan, meta : numpy.ndarray
            Copies of the plan and of its bookkeeping.
        """
        return (
            context.get_discrete_state(self._plan_index).CopyToVector(),
            context.get_discrete_state(self._meta_index).CopyToVector(),
        )

    def plan_from_context(self, context):
        """The plan a context holds.

        Parameters
        ----------
        context : pydrake.systems.framework.Context
            This system's context.

        Returns
        -------
        X : numpy.ndarray
            The predicted states, shape (N + 1, n).
        U : numpy.ndarray
            The planned inputs, shape (N, m).
        """
        return self.ocp.split(context.get_discrete_state(self._plan_index).get_value())
