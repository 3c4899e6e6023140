"""`ControllerConfig`: the sampled-data QIH-NMPC's settings (docs/theory.md §2, §3; Table 3.2)."""

import dataclasses
import math
import typing

import numpy as np

from .. import validation as V
from .ocp import PENALTIES
from .solver_options import check_solver_options

SolverOption = typing.Union[int, float, str]

TERMINAL_SETS = ("box", "ellipsoid", "none")
SOLVERS = ("sqp", "ipopt", "nlopt")
MODES = ("converged", "rti", "sqp")


@dataclasses.dataclass
class ControllerConfig:
    """Sampled-data QIH-NMPC settings (eq 3.2, docs/theory.md §2, §3).

    What depends on the model's size defaults to what the model implies:
    Q = I_n, R = I_m, no state bounds, the QIH ellipsoid as terminal set.
    The thesis's values (Table 3.2, section 3.6) are in its scenario files
    (drake_ofnmpc/scenarios/)."""

    Q: list[list[float]] | None = None
    """State weight of the stage cost X'QX (n × n, positive semidefinite);
    null: the identity I_n."""
    R: list[list[float]] | None = None
    """Input weight of the stage cost u'Ru (m × m, positive definite); null:
    the identity I_m."""
    Tp: float = 0.2
    """Prediction horizon [s]."""
    N: int = 20
    """Number of piecewise-constant input intervals over Tp."""
    delta: float = 0.01
    """Sampling period δ [s]; must be an integer multiple of Tp/N, ≤ Tp."""
    rk4_substeps: int = 1
    """RK4 steps per interval in the prediction (multiple shooting)."""
    u_max: float = 20.0
    """Input bound |u_i| ≤ u_max [N·m] on every channel (hard), unless
    u_lower / u_upper give the channel's own bounds."""
    u_lower: list[float] | None = None
    """Lower bound of each input channel (m entries, each < 0); null: −u_max."""
    u_upper: list[float] | None = None
    """Upper bound of each input channel (m entries, each > 0); null: u_max."""
    x_max: list[float] | None = None
    """State bounds |X_j| ≤ x_max[j] at the nodes after the initial one
    (null: none), unless x_lower / x_upper give each component's own."""
    x_lower: list[float] | None = None
    """Lower bound of each state component at nodes 1 … N (n entries, each
    < 0; -.inf: none); null: −x_max."""
    x_upper: list[float] | None = None
    """Upper bound of each state component at nodes 1 … N (n entries, each
    > 0; .inf: none); null: x_max."""
    terminal_set: str = "ellipsoid"
    """'ellipsoid' (the QIH region Ω_α), 'box' (thesis section 3.6: needs
    terminal_box), or 'none'."""
    terminal_box: list[float] | None = None
    """Half-widths of the terminal box |X_j(t+Tp)| ≤ terminal_box[j] (n
    entries; required by terminal_set 'box')."""
    terminal_penalty: bool = True
    """Add the QIH terminal penalty X'PX."""
    kappa_fraction: float = 0.5
    """κ = kappa_fraction · (−max Re λ(A − BK)), in (0, 1)."""
    terminal_alpha: str | float = "certified"
    """Level α of the terminal ellipsoid Ω_α (docs/theory.md §3.1):
    'certified' (proved: the decrease condition and the bounds hold on it),
    'falsified' (where a local search first finds a violation: an upper
    bound, not a proof), 'sampled' (a quick estimate), or a number > 0."""
    soft_constraints: bool = True
    """Soften state and terminal constraints with an exact L1 penalty."""
    slack_weight: float = 1.0e4
    """L1 weight of the slacks (exact-penalty weight)."""
    soft_state: bool | None = None
    """Soften the state box (null: as soft_constraints)."""
    soft_terminal: bool | None = None
    """Soften the terminal set (null: as soft_constraints)."""
    soft_state_components: list[int] | None = None
    """Indices of the state components whose bounds are softened when the
    state bounds are soft (null: all); the others stay hard."""
    slack_l2_weight: float = 0.0
    """L2 weight of every slack (w2·s² beside the L1 term; 0: none)."""
    state_slack_weight: float | None = None
    """L1 weight of the state-box slacks (null: slack_weight)."""
    terminal_slack_weight: float | None = None
    """L1 weight of the terminal slack (null: slack_weight)."""
    penalty: str = "component"
    """How soft constraints are penalised: 'component', one slack per
    softened constraint component, Σ w·s (the standard exact L1 penalty:
    equal to the hard problem wherever that is feasible and w exceeds its
    multipliers); 'group', one slack per node of the state box and one for
    the terminal set (an L∞ penalty within each; docs/theory.md §2)."""
    feasibility_tol: float = 1.0e-5
    """Max slack below which the hard problem counts as feasible."""
    mode: str = "converged"
    """Solve mode: 'converged' (reference), 'rti' or 'sqp' (fast paths)."""
    solver: str = "sqp"
    """Solver for mode 'converged': 'sqp' (Gauss–Newton SQP on Clarabel QPs,
    to sqp_tolerance; default: ~10x faster than Ipopt here), 'ipopt'
    (the independent reference) or 'nlopt'."""
    solver_options: dict[str, SolverOption] = dataclasses.field(default_factory=dict)
    """Options passed to the solver (names as the solver knows them): Ipopt's
    in mode 'converged' with solver 'ipopt' (its console output always off:
    `print_level` sets the level of its log file), NLopt's with 'nlopt',
    else Clarabel's for the SQP's QPs; checked against the solver's own
    option list at load (`solver_options.py`)."""
    condensed_qp: bool = True
    """SQP modes: solve each QP condensed first (numpy, with a KKT
    certificate; sqp.py) and send it to Clarabel through MathematicalProgram
    only when that cannot certify it; False: every QP goes to Clarabel (same
    solutions, ~4x slower per sample)."""
    rti_preparation: bool = True
    """rti mode: split each sample into a feedback phase (from X̂ to u: the
    condensed solve at the new state) and a preparation phase for the next
    sample (warm-start shift, RK4 linearisation, condensing), run right
    after u is computed, so the latency from measurement to u is only the
    feedback phase. Same inputs as without the split (tests/test_modes.py);
    the diagnostics port reports both times."""
    sqp_max_iterations: int = 10
    """SQP: iteration cap."""
    sqp_tolerance: float = 1.0e-8
    """SQP: step tolerance, relative to the iterate's size: ‖Δz‖∞ ≤
    sqp_tolerance·max(1, ‖z‖∞)."""
    sqp_line_search: bool = True
    """SQP (converged and sqp modes): shorten steps by a backtracking line
    search on the exact-penalty merit (docs/theory.md §2), so the merit
    never rises. false: full steps, which cycle on some of the two-link
    arm's peaking samples (iteration caps)."""
    time_budget: float | None = None
    """Wall-clock budget of one sample [s], the first included (null: δ in
    modes 'sqp' and 'rti'; none in mode 'converged', the reference, whose
    result must not depend on the machine's speed). Every step of the
    solve keeps to it, the first QP included (docs/theory.md §2,
    *Deadline*): when it runs out the sample applies the last iterate
    (status time_budget), or, if no QP was solved, the shifted plan (the
    saturated LQR law at a cold start). At most 100·δ."""
    delay: float = 0.0
    """Computation delay τ ∈ [0, δ] [s]: u_i, computed from the state at t_i,
    is applied from t_i + τ (the previous input is held until then)."""
    delay_compensation: bool = False
    """Predict the state over the delay with the model before solving."""

    def validate(self, n: int | None = None, m: int | None = None) -> None:
        """Checks every field; raises on the first bad one (docs/limits.md).

        Parameters
        ----------
        n, m : int or None
            The model's numbers of states and inputs, which the sizes of Q, R and
            the bounds must match; None: not checked.

        Raises
        ------
        ValueError
            Naming the field, its value and what is allowed.
        """
        o = "ControllerConfig"
        nx = n
        if self.Q is not None:
            nx = V.matrix(o, "Q", self.Q, n, definite="semi").shape[0]
        for sized in (self.x_max, self.x_lower, self.x_upper, self.terminal_box):
            if nx is None and isinstance(sized, (list, tuple)):
                nx = len(sized)  # no model given: the first sized field says n
        if self.R is not None:
            V.matrix(o, "R", self.R, m, definite="positive")
        delta = self._validate_horizon(o)
        V.input_bounds(o, self.u_max, m, self.u_lower, self.u_upper)
        x_lo, _ = V.state_bounds(o, nx, self.x_max, self.x_lower, self.x_upper)
        self._validate_terminal(o, nx)
        self._validate_softening(o, nx, x_lo)
        self._validate_solver(o, delta)

    def _validate_horizon(self, o) -> float:
        """Tp, δ, N and the RK4 substeps; returns δ."""
        Tp = V.positive(o, "Tp", self.Tp)
        delta = V.positive(o, "delta", self.delta)
        N = V.integer(o, "N", self.N, 1, V.MAX_HORIZON_NODES)
        sub = V.integer(o, "rk4_substeps", self.rk4_substeps, 1, V.MAX_RK4_STEPS)
        if N * sub > V.MAX_RK4_STEPS:
            raise ValueError(
                f"{o}.N × rk4_substeps = {N} × {sub}: must be ≤ {V.MAX_RK4_STEPS}"
            )
        h = Tp / N
        ratio = delta / h
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise ValueError(
                f"{o}.delta = {V.show(self.delta)}: must be an integer multiple of "
                f"the interval length Tp/N = {h:g} s (Tp = {Tp:g}, N = {N})"
            )
        if round(ratio) > N:
            raise ValueError(
                f"{o}.delta = {V.show(self.delta)}: must not exceed the horizon "
                f"Tp = {Tp:g}"
            )
        return delta

    def _validate_terminal(self, o, nx):
        """The terminal set, its penalty and its level."""
        V.choice(o, "terminal_set", self.terminal_set, TERMINAL_SETS)
        if self.terminal_set == "box":  # (sized by the model only when used)
            if self.terminal_box is None:
                raise ValueError(
                    f"{o}.terminal_box = null: terminal_set 'box' needs the box's "
                    "half-widths, one per state (or terminal_set: ellipsoid)"
                )
            V.vector(
                o,
                "terminal_box",
                self.terminal_box,
                nx,
                positive=True,
                min_positive=1e-6,
            )
        V.flag(o, "terminal_penalty", self.terminal_penalty)
        V.number(o, "kappa_fraction", self.kappa_fraction, 0.0, 1.0, True, True)
        from .terminal import check_alpha_choice

        check_alpha_choice(o, "terminal_alpha", self.terminal_alpha)

    def _validate_softening(self, o, nx, x_lo):
        """Which constraints are soft, and their weights."""
        V.flag(o, "soft_constraints", self.soft_constraints)
        V.positive(o, "slack_weight", self.slack_weight, hi=1e8)
        for name in ("soft_state", "soft_terminal"):
            if getattr(self, name) is not None:
                V.flag(o, name, getattr(self, name))
        for name in ("state_slack_weight", "terminal_slack_weight"):
            if getattr(self, name) is not None:
                V.positive(o, name, getattr(self, name), hi=1e8)
        if self.soft_state_components is not None:
            idx = self.soft_state_components
            if nx is not None:
                idx = V.index_set(o, "soft_state_components", idx, nx)
            if x_lo is None:
                raise ValueError(
                    f"{o}.soft_state_components = {V.show(idx)}: there are no state "
                    "bounds to soften (x_max is null)"
                )
        V.number(o, "slack_l2_weight", self.slack_l2_weight, 0.0, 1e8)
        V.choice(o, "penalty", self.penalty, PENALTIES)
        V.number(o, "feasibility_tol", self.feasibility_tol, 0.0, 1.0, lo_open=True)

    def _validate_solver(self, o, delta):
        """The mode, the solver and its options, the budget and the delay."""
        V.choice(o, "mode", self.mode, MODES)
        if not isinstance(self.solver, str) or self.solver not in SOLVERS:
            raise ValueError(
                f"{o}.solver = {V.show(self.solver)}: must be one of "
                f"{', '.join(SOLVERS)}; licensed solvers (SNOPT) are never used"
            )
        if not isinstance(self.solver_options, dict) or not all(
            isinstance(k, str)
            and (V.is_number(v) or isinstance(v, str))
            and not isinstance(v, bool)
            for k, v in self.solver_options.items()
        ):
            raise ValueError(
                f"{o}.solver_options = {V.show(self.solver_options)}: must map "
                "option names to numbers or strings"
            )
        check_solver_options(o, self.effective_solver, self.solver_options)
        V.flag(o, "condensed_qp", self.condensed_qp)
        V.flag(o, "rti_preparation", self.rti_preparation)
        V.integer(o, "sqp_max_iterations", self.sqp_max_iterations, 1, 1000)
        V.number(o, "sqp_tolerance", self.sqp_tolerance, 1e-14, 1.0)
        V.flag(o, "sqp_line_search", self.sqp_line_search)
        if self.time_budget is not None:
            V.number(o, "time_budget", self.time_budget, 0.0, 100 * delta, True)
        V.number(o, "delay", self.delay, 0.0, delta * (1 + 1e-12))
        V.flag(o, "delay_compensation", self.delay_compensation)

    @property
    def softening(self) -> tuple[tuple[bool, bool], tuple[float, float]]:
        """((soft state box, soft terminal set), (their L1 weights)), each
        group's own setting or the common one."""
        soft = (
            self.soft_constraints if self.soft_state is None else self.soft_state,
            self.soft_constraints if self.soft_terminal is None else self.soft_terminal,
        )
        w = (
            self.slack_weight
            if self.state_slack_weight is None
            else self.state_slack_weight,
            self.slack_weight
            if self.terminal_slack_weight is None
            else self.terminal_slack_weight,
        )
        return tuple(bool(v) for v in soft), tuple(float(v) for v in w)

    @property
    def effective_solver(self) -> str:
        """The solver actually used: `solver` in mode 'converged', else the
        SQP (the fast modes are SQP variants)."""
        return self.solver if self.mode == "converged" else "sqp"

    def weights(self, n: int, m: int):
        """The stage-cost weights as arrays.

        Parameters
        ----------
        n, m : int
            The model's numbers of states and inputs.

        Returns
        -------
        Q : numpy.ndarray
            Shape (n, n); the identity where `Q` is null.
        R : numpy.ndarray
            Shape (m, m); the identity where `R` is null.
        """
        Q = np.eye(n) if self.Q is None else np.asarray(self.Q, float)
        R = np.eye(m) if self.R is None else np.asarray(self.R, float)
        return Q, R

    def input_bounds(self, m: int):
        """The bounds of the input channels.

        Parameters
        ----------
        m : int
            The number of input channels.

        Returns
        -------
        lower, upper : numpy.ndarray
            Shape (m,) each: `u_lower`/`u_upper`, else ∓`u_max`.
        """
        return V.input_bounds(
            "ControllerConfig", self.u_max, m, self.u_lower, self.u_upper
        )

    def state_bounds(self, n: int):
        """The bounds of the state at nodes 1 … N.

        Parameters
        ----------
        n : int
            The number of states.

        Returns
        -------
        lower, upper : numpy.ndarray or None
            Shape (n,) each, ±inf for a side without a bound; (None, None) when
            no state is bounded.
        """
        return V.state_bounds(
            "ControllerConfig", n, self.x_max, self.x_lower, self.x_upper
        )

    @property
    def budget(self) -> float:
        """The sample's wall-clock budget [s] (inf: none)."""
        if self.time_budget is not None:
            return float(self.time_budget)
        return float(self.delta) if self.mode in ("sqp", "rti") else math.inf

    @property
    def interval(self) -> float:
        """Interval length h = Tp/N [s]."""
        return self.Tp / self.N

    @property
    def shift(self) -> int:
        """Intervals per sample, δ/h."""
        return int(round(self.delta / self.interval))
