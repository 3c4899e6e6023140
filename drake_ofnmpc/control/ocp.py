"""The finite-horizon OCP as data: one frozen description, and what a solve of
it returns (docs/theory.md §2).

`OcpDescription` says what the problem is — the model, the horizon and its
intervals, the cost, per-component bounds on the inputs and on the states at
nodes 1 … N, the terminal set and penalty, and which constraints are soft
with their L1 (and optional L2) weights. It says nothing about how it is
solved. `MultipleShootingOCP` transcribes it (and only transcribes it); the
solvers of `solvers.py` — the NLP (Ipopt, NLopt), the SQP and the real-time
iteration — all take a transcription and share one interface,
``solve(x0, guess) -> OcpResult``, whose `status` is a `SolveStatus`.

Softening (docs/theory.md §2): a softened bound ``lo_j ≤ X_kj ≤ hi_j`` becomes
``lo_j − s ≤ X_kj ≤ hi_j + s`` with s ≥ 0 and ``w1·s + w2·s²`` added to the
cost. ``penalty='component'`` gives every softened component of every node
its own slack (the standard exact L1 penalty); ``'group'`` one slack per node
covering all its softened components (and one for the terminal set).
"""

import dataclasses
import enum
import math

import numpy as np

from .. import validation as V
from ..models.interface import PredictionModel

PENALTIES = ("component", "group")


class SolveStatus(str, enum.Enum):
    """How a solve ended. The values are the controller's `SAMPLE_STATUS`
    codes, so a sample's status is the solve's (or a controller code)."""

    CONVERGED = "converged"
    """The solver's criterion met: an SQP fixed point (‖Δz‖∞ ≤ tol), or
    the NLP solver's success."""
    RTI_STEP = "rti_step"
    """One real-time iteration: its QP solved."""
    ITERATION_CAP = "iteration_cap"
    """The iteration cap came first; the last iterate is usable."""
    TIME_BUDGET = "time_budget"
    """The wall-clock budget ran out; the last iterate is usable if any QP
    was solved (`OcpResult.usable`)."""
    NO_DESCENT = "no_descent"
    """The SQP line search found no merit decrease; the last accepted
    iterate is usable."""
    SOLVER_FAILURE = "solver_failure"
    """A QP or the NLP failed, or returned non-finite values."""
    INVALID_INITIAL_STATE = "invalid_input"
    """x0 is not finite or exceeds the package's state limit."""

    def __str__(self):
        return self.value


@dataclasses.dataclass
class TerminalSet:
    """kind 'box' (half-widths `box`), 'ellipsoid' (X'PX ≤ alpha) or 'none'."""

    kind: str = "none"
    """'box', 'ellipsoid' or 'none'."""
    box: np.ndarray | None = None
    """Half-widths of the terminal box |X_j(N)| ≤ box_j (kind 'box')."""
    P: np.ndarray | None = None
    """The ellipsoid's matrix (n × n, PD; kind 'ellipsoid')."""
    alpha: float = math.inf
    """The ellipsoid's level α (kind 'ellipsoid')."""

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
    """The solve met its criterion (status CONVERGED or RTI_STEP)."""
    hard_feasible: bool
    """Every slack of the solution is zero (to the feasibility tolerance):
    the hard-constrained problem is feasible there."""
    max_slack: float
    """The largest slack of the solution."""
    cost: float
    """The objective at the solution (the penalty included)."""
    iterations: int
    """Iterations of the solver (SQP steps, or Ipopt's)."""
    status: SolveStatus
    """How the solve ended."""
    X: np.ndarray
    """The predicted states at nodes 0 … N, (N + 1, n)."""
    U: np.ndarray
    """The inputs of the N intervals, (N, m)."""
    z: np.ndarray
    """The full decision vector (the warm start of the next solve)."""
    wall_s: float
    """Wall time of the solve [s]."""
    max_defect: float = math.nan
    """Largest dynamics defect |X_{k+1} − F(X_k, u_k)| of the solution."""
    qp_solver_calls: int = 0
    """SQP: QPs that went to the QP solver (the rest were solved condensed)."""
    usable: bool | None = None
    """z is the solution of the last QP solved (finite), so its inputs may
    be applied, even if `success` is false (iteration cap, time budget).
    None: the same as `success`."""
    detail: str = ""
    """The solver's own words (e.g. Ipopt's SolutionResult, a QP failure)."""

    def __post_init__(self):
        if self.usable is None:
            self.usable = bool(self.success)


def _frozen(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def symmetric_state_bound(lower, upper):
    """min(−lower, upper) per component, the symmetric box the terminal
    region must fit in; an unbounded component gets the package's state
    limit `validation.MAX_MAGNITUDE` (None if there are no bounds)."""
    if lower is None:
        return None
    b = np.minimum(-np.asarray(lower, float), np.asarray(upper, float))
    return np.where(np.isfinite(b), b, V.MAX_MAGNITUDE)


@dataclasses.dataclass(frozen=True, eq=False)
class OcpDescription:
    """What the finite-horizon OCP is (docs/theory.md §2), never how it is
    solved. Frozen: its arrays are read-only; build another with
    `dataclasses.replace` (which validates again)."""

    model: PredictionModel
    """The prediction model f(X, u)."""
    Q: np.ndarray
    """State weight of the stage cost (n × n, PSD)."""
    R: np.ndarray
    """Input weight of the stage cost (m × m, PD)."""
    horizon: float
    """Tp [s]."""
    nodes: int
    """N, the input intervals of the horizon."""
    u_lower: np.ndarray
    """Per-channel lower input bounds (m; each < 0). Hard."""
    u_upper: np.ndarray
    """Per-channel upper input bounds (m; each > 0). Hard."""
    x_lower: np.ndarray | None = None
    """Per-component lower state bounds at nodes 1 … N (n; −inf: none)."""
    x_upper: np.ndarray | None = None
    """Per-component upper state bounds at nodes 1 … N (n; inf: none)."""
    terminal: TerminalSet = dataclasses.field(default_factory=TerminalSet)
    """The terminal set X_N ∈ Ω."""
    terminal_penalty: np.ndarray | None = None
    """P of the terminal penalty X_N'PX_N (n × n, PSD; None: none)."""
    substeps: int = 1
    """RK4 steps per interval."""
    soft_states: tuple = ()
    """Indices of the state components whose bounds are softened (at every
    node 1 … N); the other components' bounds are hard."""
    state_l1: np.ndarray | float = 1.0e4
    """L1 weight of each state component's slack (n entries or one value;
    read only where softened)."""
    state_l2: np.ndarray | float = 0.0
    """L2 weight (of s²) of each state component's slack."""
    soft_terminal: bool = False
    """The terminal set is softened."""
    terminal_l1: float = 1.0e4
    """L1 weight of the terminal set's slack (when soft)."""
    terminal_l2: float = 0.0
    """L2 weight of the terminal set's slack (when soft)."""
    penalty: str = "component"
    """'component' (one slack per softened component: the exact L1
    penalty) or 'group' (one per node, one for the terminal set)."""
    feasibility_tol: float = 1.0e-5
    """Max slack below which a solution counts as hard feasible."""

    def __post_init__(self):
        o = "OcpDescription"
        s = object.__setattr__
        if not isinstance(self.model, PredictionModel):
            raise ValueError(
                f"{o}.model: must be a PredictionModel, got {type(self.model).__name__}"
            )
        n, m = self.model.n, self.model.m
        s(self, "Q", _frozen(V.matrix(o, "Q", self.Q, n, definite="semi")))
        s(self, "R", _frozen(V.matrix(o, "R", self.R, m, definite="positive")))
        s(self, "horizon", V.positive(o, "horizon", self.horizon))
        N = V.integer(o, "nodes", self.nodes, 1, V.MAX_HORIZON_NODES)
        sub = V.integer(o, "substeps", self.substeps, 1, V.MAX_RK4_STEPS)
        if N * sub > V.MAX_RK4_STEPS:
            raise ValueError(
                f"{o}: nodes × substeps = {N} × {sub} must be ≤ {V.MAX_RK4_STEPS}"
            )
        s(self, "nodes", N)
        s(self, "substeps", sub)
        self._check_bounds(o, n, m)
        self._check_terminal(o, n)
        self._check_softening(o, n)

    def _check_bounds(self, o, n, m):
        """Validates and freezes the input and state bounds."""
        s = object.__setattr__
        lo, hi = V.input_bounds(o, 1.0, m, self.u_lower, self.u_upper)
        s(self, "u_lower", _frozen(lo))
        s(self, "u_upper", _frozen(hi))
        if (self.x_lower is None) != (self.x_upper is None):
            raise ValueError(
                f"{o}: give both x_lower and x_upper, or neither (±inf: a side "
                "without a bound)"
            )
        if self.x_lower is not None:
            xl, xu = V.state_bounds(o, n, None, self.x_lower, self.x_upper)
            s(self, "x_lower", _frozen(xl))
            s(self, "x_upper", _frozen(xu))

    def _check_terminal(self, o, n):
        """Validates the terminal set against n, and the terminal penalty."""
        s = object.__setattr__
        if not isinstance(self.terminal, TerminalSet):
            raise ValueError(
                f"{o}.terminal: must be a TerminalSet, got {type(self.terminal).__name__}"
            )
        t = self.terminal
        if t.kind == "box" and np.size(t.box) != n:
            raise ValueError(
                f"{o}.terminal.box has {np.size(t.box)} entries: must have {n}"
            )
        if t.kind == "ellipsoid" and np.shape(t.P) != (n, n):
            raise ValueError(
                f"{o}.terminal.P has shape {np.shape(t.P)}: must be ({n}, {n})"
            )
        if self.terminal_penalty is not None:
            s(
                self,
                "terminal_penalty",
                _frozen(
                    V.matrix(o, "terminal_penalty", self.terminal_penalty, n, "semi")
                ),
            )

    def _check_softening(self, o, n):
        """Validates which constraints are soft and their weights."""
        s = object.__setattr__
        t = self.terminal
        idx = V.index_set(o, "soft_states", self.soft_states, n)
        if idx and self.x_lower is None:
            raise V.refuse(
                o, "soft_states", list(idx), "softens state bounds: none given"
            )
        s(self, "soft_states", idx)
        for name, zero_ok in (("state_l1", False), ("state_l2", True)):
            w = V.weights(o, name, getattr(self, name), n, zero_ok)
            s(self, name, _frozen(w))
        V.flag(o, "soft_terminal", self.soft_terminal)
        if self.soft_terminal and t.kind == "none":
            raise ValueError(f"{o}.soft_terminal = True: there is no terminal set")
        s(self, "soft_terminal", bool(self.soft_terminal))
        s(self, "terminal_l1", V.positive(o, "terminal_l1", self.terminal_l1, hi=1e8))
        s(
            self,
            "terminal_l2",
            V.number(o, "terminal_l2", self.terminal_l2, 0.0, 1e8),
        )
        V.choice(o, "penalty", self.penalty, PENALTIES)
        if self.penalty == "group" and self.soft_states:
            sel = list(self.soft_states)
            for name in ("state_l1", "state_l2"):
                w = getattr(self, name)[sel]
                if np.ptp(w) > 0:
                    raise V.refuse(
                        o,
                        name,
                        w.tolist(),
                        "penalty 'group' gives a node one slack: its softened "
                        "components must share one weight",
                    )
        s(
            self,
            "feasibility_tol",
            V.number(o, "feasibility_tol", self.feasibility_tol, 0.0, 1.0, True),
        )

    # ------------------------------------------------------------ derived
    @property
    def n(self) -> int:
        return self.model.n

    @property
    def m(self) -> int:
        return self.model.m

    @property
    def interval(self) -> float:
        """h = Tp/N [s]."""
        return self.horizon / self.nodes

    @property
    def soft(self) -> bool:
        """Some constraint is softened."""
        return bool(self.soft_states) or self.soft_terminal

    @property
    def hard_states(self) -> tuple:
        """Indices of the components with (some) hard state bound."""
        if self.x_lower is None:
            return ()
        bounded = np.isfinite(self.x_lower) | np.isfinite(self.x_upper)
        return tuple(
            j for j in range(self.n) if bounded[j] and j not in self.soft_states
        )

    @classmethod
    def from_config(cls, config, model, terminal):
        """The description a controller configuration asks for.

        Parameters
        ----------
        config : ControllerConfig
            The controller's settings.
        model : PredictionModel
            The model the OCP predicts with.
        terminal : TerminalIngredients
            The model's terminal penalty P and level α.

        Returns
        -------
        OcpDescription
            The frozen description.
        """
        n, m = model.n, model.m
        c = config
        u_lo, u_hi = c.input_bounds(m)
        x_lo, x_hi = c.state_bounds(n)
        Q, R = c.weights(n, m)
        if c.terminal_set == "box":
            tset = TerminalSet("box", box=np.asarray(c.terminal_box, float))
        elif c.terminal_set == "ellipsoid":
            tset = TerminalSet("ellipsoid", P=terminal.P, alpha=terminal.alpha)
        else:
            tset = TerminalSet()
        (soft_x, soft_t), (w_x, w_t) = c.softening
        soft_idx = ()
        if soft_x and x_lo is not None:
            chosen = (
                range(n) if c.soft_state_components is None else c.soft_state_components
            )
            bounded = np.isfinite(x_lo) | np.isfinite(x_hi)
            soft_idx = tuple(int(j) for j in chosen if bounded[j])
        return cls(
            model=model,
            Q=Q,
            R=R,
            horizon=c.Tp,
            nodes=c.N,
            u_lower=u_lo,
            u_upper=u_hi,
            x_lower=x_lo,
            x_upper=x_hi,
            terminal=tset,
            terminal_penalty=terminal.P if c.terminal_penalty else None,
            substeps=c.rk4_substeps,
            soft_states=soft_idx,
            state_l1=w_x,
            state_l2=c.slack_l2_weight,
            soft_terminal=bool(soft_t and tset.kind != "none"),
            terminal_l1=w_t,
            terminal_l2=c.slack_l2_weight,
            penalty=c.penalty,
            feasibility_tol=c.feasibility_tol,
        )
