"""The thesis's scenarios as typed configuration (docs/theory.md §5, Tables 3.1, 3.2, 4.1).

A `Scenario` holds everything one closed-loop run needs: the true plant's
parameters, the model parameters the controller and observer are built from
(``None``: the same as the plant), controller and observer settings, X(0), the
duration and a Drake `SimulatorConfig`. Scenarios load and save through
`pydrake.common.yaml`; `load_scenario` takes a built-in name or a YAML file and
applies inline ``key=value`` overrides (dotted keys) on top.
"""

import copy
import dataclasses
import math
import types
import typing
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from . import validation as V
from .manipulator import ManipulatorParams

SolverOption = typing.Union[int, float, str]

TERMINAL_SETS = ("box", "ellipsoid", "none")
SOLVERS = ("sqp", "ipopt", "nlopt")
MODES = ("converged", "rti", "sqp")
DYNAMICS = ("symbolic", "symbolic_raw", "python")
PLANT_MODELS = ("closed_form", "multibody")
INTEGRATION_SCHEMES = tuple(GetIntegrationSchemes())
_UNION = (typing.Union, types.UnionType)


def validate_simulator_config(cfg) -> None:
    """A Drake SimulatorConfig that cannot hang or abort the simulation:
    a known scheme, 0 < accuracy ≤ 1 (NaN would turn error control off),
    max_step_size in [1e-9, 1e3] (0 never advances), start_time 0 (the
    controller samples at t_i = iδ from 0)."""
    o = "simulator"
    if not isinstance(cfg, SimulatorConfig):
        raise ValueError(f"{o} = {V.show(cfg)}: must be a SimulatorConfig")
    V.choice(o, "integration_scheme", cfg.integration_scheme, INTEGRATION_SCHEMES)
    V.number(o, "accuracy", cfg.accuracy, 1e-14, 1.0, lo_open=False)
    V.number(o, "max_step_size", cfg.max_step_size, 1e-9, 1e3)
    if not V.is_number(cfg.start_time) or cfg.start_time != 0:
        raise ValueError(
            f"{o}.start_time = {V.show(cfg.start_time)}: must be 0 (the controller "
            "samples at t_i = iδ from 0)"
        )
    V.number(o, "target_realtime_rate", cfg.target_realtime_rate, 0.0, 1e6)
    V.flag(o, "use_error_control", cfg.use_error_control)
    V.flag(o, "publish_every_time_step", cfg.publish_every_time_step)


@dataclasses.dataclass
class ControllerConfig:
    """Sampled-data QIH-NMPC settings (eq 3.2, Table 3.2, section 3.6)."""

    Q: list[list[float]] = dataclasses.field(default_factory=lambda: np.eye(4).tolist())
    """State weight of the stage cost X'QX (positive semidefinite)."""
    R: list[list[float]] = dataclasses.field(default_factory=lambda: [[1.0]])
    """Input weight of the stage cost u'Ru (positive definite)."""
    Tp: float = 0.2
    """Prediction horizon [s]."""
    N: int = 20
    """Number of piecewise-constant input intervals over Tp."""
    delta: float = 0.01
    """Sampling period δ [s]; must be an integer multiple of Tp/N, ≤ Tp."""
    rk4_substeps: int = 1
    """RK4 steps per interval in the prediction (multiple shooting)."""
    u_max: float = 20.0
    """Input bound |u| ≤ u_max [N·m] (hard)."""
    x_max: list[float] | None = dataclasses.field(default_factory=lambda: [1.5] * 4)
    """State bounds |X_j| ≤ x_max[j] at the nodes after the initial one
    (null: none)."""
    terminal_set: str = "box"
    """'box' (thesis section 3.6), 'ellipsoid' (QIH Ω_α), or 'none'."""
    terminal_box: list[float] = dataclasses.field(
        default_factory=lambda: [0.5, 1.0, 0.5, 1.0]
    )
    """Half-widths of the terminal box |X_j(t+Tp)| ≤ terminal_box[j]."""
    terminal_penalty: bool = True
    """Add the QIH terminal penalty X'PX."""
    kappa_fraction: float = 0.5
    """κ = kappa_fraction · (−max Re λ(A − BK)), in (0, 1)."""
    soft_constraints: bool = True
    """Soften state and terminal constraints with an exact L1 penalty."""
    slack_weight: float = 1.0e4
    """L1 weight of the slacks (exact-penalty weight)."""
    soft_state: bool | None = None
    """Soften the state box (null: as soft_constraints)."""
    soft_terminal: bool | None = None
    """Soften the terminal set (null: as soft_constraints)."""
    state_slack_weight: float | None = None
    """L1 weight of the state-box slacks (null: slack_weight)."""
    terminal_slack_weight: float | None = None
    """L1 weight of the terminal slack (null: slack_weight)."""
    feasibility_tol: float = 1.0e-5
    """Max slack below which the hard problem counts as feasible."""
    mode: str = "converged"
    """Solve mode: 'converged' (reference), 'rti' or 'sqp' (fast paths)."""
    solver: str = "sqp"
    """Solver for mode 'converged': 'sqp' (Gauss–Newton SQP on Clarabel QPs,
    to sqp_tolerance; default: ~10x faster than Ipopt here), 'ipopt'
    (the independent reference) or 'nlopt'."""
    solver_options: dict[str, SolverOption] = dataclasses.field(default_factory=dict)
    """Options passed to the solver (names as the solver knows them)."""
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
    """SQP: KKT/step tolerance."""
    time_budget_fraction: float = 0.5
    """A solve over time_budget_fraction·δ is flagged as over budget."""
    delay: float = 0.0
    """Computation delay τ ∈ [0, δ] [s]: u_i, computed from the state at t_i,
    is applied from t_i + τ (the previous input is held until then)."""
    delay_compensation: bool = False
    """Predict the state over the delay with the model before solving."""

    def validate(self, n: int | None = None, m: int | None = None) -> None:
        """Raises a ValueError naming the first bad field (docs/limits.md)."""
        o = "ControllerConfig"
        Q = V.matrix(o, "Q", self.Q, n, definite="semi")
        V.matrix(o, "R", self.R, m, definite="positive")
        nx = Q.shape[0]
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
        V.number(o, "u_max", self.u_max, 1e-6, V.MAX_MAGNITUDE)
        if self.x_max is not None:
            V.vector(o, "x_max", self.x_max, nx, positive=True, min_positive=1e-6)
        V.choice(o, "terminal_set", self.terminal_set, TERMINAL_SETS)
        if self.terminal_set == "box":  # (sized by the model only when used)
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
        V.flag(o, "soft_constraints", self.soft_constraints)
        V.positive(o, "slack_weight", self.slack_weight, hi=1e8)
        for name in ("soft_state", "soft_terminal"):
            if getattr(self, name) is not None:
                V.flag(o, name, getattr(self, name))
        for name in ("state_slack_weight", "terminal_slack_weight"):
            if getattr(self, name) is not None:
                V.positive(o, name, getattr(self, name), hi=1e8)
        V.number(o, "feasibility_tol", self.feasibility_tol, 0.0, 1.0, lo_open=True)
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
        V.flag(o, "condensed_qp", self.condensed_qp)
        V.flag(o, "rti_preparation", self.rti_preparation)
        V.integer(o, "sqp_max_iterations", self.sqp_max_iterations, 1, 1000)
        V.number(o, "sqp_tolerance", self.sqp_tolerance, 1e-14, 1.0)
        V.number(o, "time_budget_fraction", self.time_budget_fraction, 0.0, 1e3, True)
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

    @property
    def interval(self) -> float:
        """Interval length h = Tp/N [s]."""
        return self.Tp / self.N

    @property
    def shift(self) -> int:
        """Intervals per sample, δ/h."""
        return int(round(self.delta / self.interval))


@dataclasses.dataclass
class ObserverConfig:
    """Extended high-gain + high-gain observer settings (docs/theory.md §4, Table 4.1)."""

    e: float = 0.01
    """High-gain parameter e > 0 (EHGO ~ 1/e², HGO ~ 1/e)."""
    alpha: list[float] = dataclasses.field(default_factory=lambda: [15.0, 6.0])
    """HGO gains: s² + α1 s + α2 Hurwitz."""
    beta: list[float] = dataclasses.field(default_factory=lambda: [12.0, 14.0, 1.0])
    """EHGO gains: s³ + β1 s² + β2 s + β3 Hurwitz."""
    sat_z1: float = 5.0
    """Saturation level of ẑ1 seen by the controller."""
    sat_z2: float = 5.0
    """Saturation level of ẑ2 (seen by the controller and used in σ̂')."""
    sat_sigma: float = 70.0
    """Saturation level of σ̂ used in the HGO."""
    sat_x1: float = math.inf
    """Saturation level of x̂1 seen by the controller (thesis: none)."""
    sat_x2: float = math.inf
    """Saturation level of x̂2 seen by the controller (thesis: none)."""
    sat_x: list[float] | None = None
    """Saturation levels of x̂1, …, x̂r seen by the controller, one per
    estimate (r = the relative degree); null: sat_x1, sat_x2 and none for
    x̂3, …"""
    saturation: list[float] | None = None
    """One level per observer state, in its order (ẑ1, ẑ2, x̂1, …, x̂r, σ̂;
    each block m wide for m output channels): the ẑ and x̂ levels bound the
    estimate the controller sees, ẑ2's and σ̂'s also the observer's own
    sat(ẑ2) and sat(σ̂); inf: no saturation. null: the per-channel levels
    sat_z1, sat_z2, sat_x (or sat_x1, sat_x2) and sat_sigma, for every
    channel."""
    initial_estimate: list[float] = dataclasses.field(
        default_factory=lambda: [0.9, 0.0, 0.9, 0.0, 0.0]
    )
    """(ẑ1, ẑ2, x̂1, …, x̂r, σ̂)(0), each block m wide."""

    def validate(self, r: int = 2, m: int = 1) -> None:
        """r: relative degree of each output channel, m: number of channels
        (the manipulator: r = 2, m = 1). Raises a ValueError naming the
        first bad field (docs/limits.md)."""
        o = "ObserverConfig"
        V.number(o, "e", self.e, V.MIN_OBSERVER_E, 1.0)
        V.hurwitz(o, "alpha", self.alpha, 2)
        V.hurwitz(o, "beta", self.beta, r + 1)
        for name in ("sat_z1", "sat_z2", "sat_sigma"):
            V.positive(o, name, getattr(self, name))
        for name in ("sat_x1", "sat_x2"):
            V.positive(o, name, getattr(self, name), allow_inf=True)
        if self.sat_x is not None:
            ok = isinstance(self.sat_x, (list, tuple)) and len(self.sat_x) == r
            ok = ok and all(V.is_number(v) and v > 0 for v in self.sat_x)
            if not ok:
                raise ValueError(
                    f"{o}.sat_x = {V.show(self.sat_x)}: must be {r} levels > 0 "
                    "(inf: no saturation), one per x̂1, …, x̂r"
                )
        k = m * (r + 3)
        if self.saturation is not None:
            ok = isinstance(self.saturation, (list, tuple))
            ok = ok and len(self.saturation) == k
            ok = ok and all(V.is_number(v) and v > 0 for v in self.saturation)
            if not ok:
                raise ValueError(
                    f"{o}.saturation = {V.show(self.saturation)}: must be {k} levels "
                    f"> 0 (inf: none), one per observer state (ẑ1, ẑ2, x̂1, …, x̂{r}, "
                    f"σ̂; each {m} wide)"
                )
        V.vector(o, "initial_estimate", self.initial_estimate, k)


@dataclasses.dataclass
class UncertaintyConfig:
    """Disturbance and measurement noise acting on the true plant.

    d(t) = disturbance_offset + disturbance_amplitude·sin(disturbance_frequency·t)
    for t ≥ disturbance_start (else 0), added to the plant's torque. The
    measured output is y + n(t): n is Gaussian with standard deviation
    noise_std, drawn every noise_period and held (white, seeded by
    noise_seed); noise_bandwidth > 0 passes it through a first-order
    low-pass filter of that cut-off [rad/s] (band-limited)."""

    disturbance_offset: float = 0.0
    """Constant part of d [N·m]."""
    disturbance_amplitude: float = 0.0
    """Amplitude of the sinusoidal part of d [N·m]."""
    disturbance_frequency: float = 0.0
    """Frequency of the sinusoidal part [rad/s]."""
    disturbance_start: float = 0.0
    """d is zero before this time [s]."""
    noise_std: float = 0.0
    """Standard deviation of the measurement noise [rad]."""
    noise_period: float = 1.0e-3
    """Sample-and-hold period of the noise source [s]."""
    noise_bandwidth: float = 0.0
    """0: white (held samples); > 0: first-order low-pass cut-off [rad/s]."""
    noise_seed: int = 0
    """Seed of the noise (runs are reproducible)."""

    def validate(self) -> None:
        """Raises a ValueError naming the first bad field (docs/limits.md)."""
        o = "UncertaintyConfig"
        M = V.MAX_MAGNITUDE
        V.number(o, "disturbance_offset", self.disturbance_offset, -M, M)
        V.number(o, "disturbance_amplitude", self.disturbance_amplitude, -M, M)
        V.number(o, "disturbance_frequency", self.disturbance_frequency, -M, M)
        V.number(o, "disturbance_start", self.disturbance_start, -M, M)
        V.number(o, "noise_std", self.noise_std, 0.0, V.MAX_NOISE_STD)
        V.number(o, "noise_bandwidth", self.noise_bandwidth, 0.0, M)
        V.number(o, "noise_period", self.noise_period, 1e-6, M)
        V.integer(o, "noise_seed", self.noise_seed, 0, V.MAX_SEED)

    @property
    def active(self) -> bool:
        return bool(
            self.noise_std or self.disturbance_offset or self.disturbance_amplitude
        )


@dataclasses.dataclass
class FaultConfig:
    """Injected faults, each active on [start, end) (end <= start: never).

    solver failure: every solve in the window is treated as failed (the
    controller falls back); measurement NaN: y reads NaN; dropout: y freezes.
    The measurement channel holds the last finite, fresh y whenever y is not
    finite or dropped, so the observer never integrates a NaN."""

    solver_failure_start: float = 0.0
    solver_failure_end: float = 0.0
    measurement_nan_start: float = 0.0
    measurement_nan_end: float = 0.0
    dropout_start: float = 0.0
    dropout_end: float = 0.0

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            V.number("FaultConfig", f.name, getattr(self, f.name), -1e9, 1e9)

    @staticmethod
    def active(t: float, start: float, end: float) -> bool:
        """t ∈ [start, end), tolerant to the round-off of sample times."""
        eps = 1e-9
        return start - eps <= t < end - eps

    @property
    def any(self) -> bool:
        return any(
            getattr(self, f"{k}_end") > getattr(self, f"{k}_start")
            for k in ("solver_failure", "measurement_nan", "dropout")
        )


@dataclasses.dataclass
class Scenario:
    """One closed-loop experiment."""

    name: str = "state_feedback"
    """Label used in reports and file names."""
    system: str = "flexible_joint"
    """The system: 'flexible_joint' (the manipulator of docs/theory.md §1,
    with `plant` and `model` parameters), 'two_link' (the two-link arm of
    docs/theory.md §9, m = 2), or a user's model as
    'package.module:function' or 'path/to/file.py:function' (relative to
    the scenario file), the function returning a `SystemModel`. For a user
    model the controller's and observer's defaults follow its size (Q = I_n,
    R = I_m, no state bounds, the QIH ellipsoid as terminal set, a zero
    initial estimate) and output feedback needs its states ordered
    (z1, z2, x1, …, x_r) with y = x1 (`SystemModel.normal_form`)."""
    plant: ManipulatorParams = dataclasses.field(default_factory=ManipulatorParams)
    """True plant parameters (Table 3.1)."""
    model: ManipulatorParams | None = None
    """Parameters the controller and observer are built from (None: = plant)."""
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    observer: ObserverConfig | None = None
    """None: state feedback (X measured); else output feedback from y = x1."""
    X0: list[float] = dataclasses.field(default_factory=lambda: [0.9, 0.0, 0.9, 0.0])
    """Initial plant state (z1, z2, x1, x2)."""
    duration: float = 10.0
    """Simulated time [s]."""
    simulator: SimulatorConfig = dataclasses.field(default_factory=SimulatorConfig)
    """Integrator settings (Drake SimulatorConfig)."""
    restart_integrator: bool = True
    """Re-initialise the integrator at every controller sample, where the
    held input jumps (`IntegratorBase.Initialize()`; the step size carries
    over): the implicit integrators then start each sample with a fresh
    Jacobian instead of one reused from many steps back. Without it radau3
    holds ~5-10 µs steps on the output-feedback loop for stretches of
    ~50 ms, and over the region-of-attraction grid one 6-s case took 132 s
    (see `simulate`)."""
    dynamics: str = "symbolic"
    """How plant and observer are evaluated: 'symbolic' (the same equations
    as Drake symbolic expressions, run in C++; the observer's peaking states
    in asinh coordinates), 'symbolic_raw' (the same without the change of
    coordinates) or 'python' (LeafSystems, raw coordinates)."""
    plant_model: str = "closed_form"
    """The true plant: 'closed_form' (the equations of docs/theory.md §1, as
    `dynamics` says) or 'multibody' (Drake's MultibodyPlant of the package's
    SDF model, `multibody.MultibodyFlexibleJointManipulator`; the
    controller and observer keep their model)."""
    uncertainty: UncertaintyConfig = dataclasses.field(
        default_factory=UncertaintyConfig
    )
    """Disturbance torque and measurement noise (none by default)."""
    faults: FaultConfig = dataclasses.field(default_factory=FaultConfig)
    """Injected faults (none by default)."""

    def validate(self) -> None:
        """Every field, and the resources the run will take (docs/limits.md);
        raises a ValueError naming the first problem."""
        o = "Scenario"
        V.text(o, "name", self.name)
        V.text(o, "system", self.system, max_len=500)
        model = self.system_model()
        if model is None:
            self._validate_manipulator(o)
            n, m = 4, 1
        else:
            self._validate_user_system(o)
            n, m = model.n, model.m
        if not isinstance(self.controller, ControllerConfig):
            raise ValueError(
                f"{o}.controller = {V.show(self.controller)}: must be ControllerConfig"
            )
        self.controller.validate(n=n, m=m)
        if self.observer is not None:
            if not isinstance(self.observer, ObserverConfig):
                raise ValueError(
                    f"{o}.observer = {V.show(self.observer)}: must be ObserverConfig or null"
                )
            r, m_out = 2, 1
            if model is not None:
                nf = model.normal_form()
                r, m_out = nf.r, nf.m
                if model.p != nf.m:
                    raise ValueError(
                        f"{o}.observer: needs {nf.m} outputs (y = x_1), the model "
                        f"has {model.p}"
                    )
            self.observer.validate(r=r, m=m_out)
        V.vector(o, "X0", self.X0, n)
        self.uncertainty.validate()
        self.faults.validate()
        V.choice(o, "dynamics", self.dynamics, DYNAMICS)
        V.choice(o, "plant_model", self.plant_model, PLANT_MODELS)
        duration = V.positive(o, "duration", self.duration, hi=1e5)
        V.flag(o, "restart_integrator", self.restart_integrator)
        validate_simulator_config(self.simulator)
        samples = duration / self.controller.delta
        if samples > V.MAX_SAMPLES:
            raise ValueError(
                f"{o}.duration / controller.delta = {samples:.3g} samples: must be "
                f"≤ {V.MAX_SAMPLES}"
            )
        noise = self.uncertainty
        if noise.noise_std > 0 and duration / noise.noise_period > V.MAX_SAMPLES * 10:
            raise ValueError(
                f"{o}.duration / uncertainty.noise_period = "
                f"{duration / noise.noise_period:.3g} noise samples: must be "
                f"≤ {V.MAX_SAMPLES * 10}"
            )

    def _validate_manipulator(self, o) -> None:
        """The manipulator's own parameters (plant, model)."""
        if not isinstance(self.plant, ManipulatorParams):
            raise ValueError(
                f"{o}.plant = {V.show(self.plant)}: must be ManipulatorParams"
            )
        self.plant.validate()
        if self.model is not None:
            if not isinstance(self.model, ManipulatorParams):
                raise ValueError(
                    f"{o}.model = {V.show(self.model)}: must be ManipulatorParams or null"
                )
            self.model.validate()

    def _validate_user_system(self, o) -> None:
        """What does not apply to a user's system is refused."""
        if self.plant != ManipulatorParams() or self.model is not None:
            raise ValueError(
                f"{o}.plant/model: the manipulator's parameters do not apply to "
                f"system {self.system!r} (model mismatch: give the plant as another "
                "system)"
            )
        if self.dynamics == "python" or self.plant_model != "closed_form":
            raise ValueError(
                f"{o}.dynamics/plant_model: system {self.system!r} runs as its "
                "generated Drake system (dynamics symbolic, plant_model closed_form)"
            )
        u = self.uncertainty
        if u.disturbance_offset or u.disturbance_amplitude:
            raise ValueError(
                f"{o}.uncertainty.disturbance_*: system {self.system!r} has no "
                "disturbance input"
            )

    def system_model(self):
        """The SystemModel of a user system (None for 'flexible_joint')."""
        if self.system == "flexible_joint":
            return None
        return resolve_system(self.system)

    @property
    def model_params(self) -> ManipulatorParams:
        return self.plant if self.model is None else self.model


_SYSTEMS: dict = {}

BUILTIN_SYSTEMS: dict[str, str] = {
    "two_link": "drake_ofnmpc.two_link:two_link_model",
}
"""Systems of the package that run through the model interface, by name
(docs/theory.md §9: the two-link flexible-joint arm, m = 2)."""


def resolve_system(spec: str, base_dir=None):
    """The SystemModel named by 'package.module:function' or
    'path/to/file.py:function' (a relative path is taken from base_dir, then
    the current folder); cached per process. ValueError naming the problem."""
    import importlib
    import importlib.util

    from .system_model import SystemModel

    o = "Scenario.system"
    if isinstance(spec, str) and spec in BUILTIN_SYSTEMS:
        spec = BUILTIN_SYSTEMS[spec]
    if not isinstance(spec, str) or spec.count(":") != 1:
        raise ValueError(
            f"{o} = {V.show(spec)}: must be 'flexible_joint', a built-in system "
            f"({', '.join(BUILTIN_SYSTEMS)}), 'package.module:function' or "
            "'file.py:function'"
        )
    key = (spec, str(base_dir))
    if key in _SYSTEMS:
        return _SYSTEMS[key]
    mod_name, fn_name = spec.split(":")
    try:
        if mod_name.endswith(".py"):
            path = Path(mod_name)
            if not path.is_absolute():
                cands = [Path(base_dir) / path] if base_dir else []
                cands.append(Path.cwd() / path)
                path = next((c for c in cands if c.is_file()), cands[-1])
            if not path.is_file():
                raise ValueError(f"{o} = {V.show(spec)}: no file {path}")
            ms = importlib.util.spec_from_file_location(
                f"_ofnmpc_user_{path.stem}", path
            )
            module = importlib.util.module_from_spec(ms)
            ms.loader.exec_module(module)
        else:
            module = importlib.import_module(mod_name)
    except ValueError:
        raise
    except Exception as err:
        msg = str(err).splitlines()[0][:200] if str(err) else type(err).__name__
        raise ValueError(
            f"{o} = {V.show(spec)}: cannot import {mod_name!r} ({msg})"
        ) from None
    fn = getattr(module, fn_name, None)
    if not callable(fn):
        raise ValueError(
            f"{o} = {V.show(spec)}: {mod_name!r} has no function {fn_name!r}"
        )
    try:
        model = fn()
    except ValueError:
        raise
    except Exception as err:
        msg = str(err).splitlines()[0][:200] if str(err) else type(err).__name__
        raise ValueError(
            f"{o} = {V.show(spec)}: {fn_name}() raised {type(err).__name__}: {msg}"
        ) from None
    if not isinstance(model, SystemModel):
        raise ValueError(
            f"{o} = {V.show(spec)}: {fn_name}() returned {type(model).__name__}, "
            "must return a SystemModel"
        )
    _SYSTEMS[key] = model
    return model


def user_system_scenario(spec: str, base_dir=None) -> Scenario:
    """Defaults for a user's system, sized by its model: Q = I_n, R = I_m, no
    state bounds, the QIH ellipsoid with its penalty, X0 = 0, radau3 at 1e-6
    (the observer is stiff), 5 s."""
    model = resolve_system(spec, base_dir)
    sim = SimulatorConfig()
    sim.integration_scheme = "radau3"
    sim.accuracy = 1e-6
    sim.max_step_size = 0.01
    sim.target_realtime_rate = 0.0
    return Scenario(
        name=model.name,
        system=spec,
        controller=ControllerConfig(
            Q=np.eye(model.n).tolist(),
            R=np.eye(model.m).tolist(),
            x_max=None,
            terminal_set="ellipsoid",
            terminal_box=[1.0] * model.n,
        ),
        observer=None,
        X0=[0.0] * model.n,
        duration=5.0,
        simulator=sim,
    )


def state_feedback_scenario() -> Scenario:
    """Chapter 3.6, Tables 3.1-3.2, figs 3.3-3.4."""
    sim = SimulatorConfig()
    sim.integration_scheme = "runge_kutta3"
    sim.accuracy = 1e-8
    sim.max_step_size = 0.01
    sim.use_error_control = True
    sim.target_realtime_rate = 0.0
    sim.publish_every_time_step = False
    return Scenario(
        name="state_feedback",
        controller=ControllerConfig(),
        observer=None,
        X0=[0.9, 0.0, 0.9, 0.0],
        duration=10.0,
        simulator=sim,
    )


def output_feedback_scenario() -> Scenario:
    """Chapter 4.5, Table 4.1, figs 4.1-4.4."""
    sim = SimulatorConfig()
    # The observer is stiff (eigenvalues to ~1e5 rad/s at e = 0.01): an
    # L-stable implicit scheme with error control; see diagrams.py.
    sim.integration_scheme = "radau3"
    # 5e-6 with the observer's peaking coordinates and the integrator
    # restarted at every sample (Scenario.restart_integrator): X to ~5e-6
    # and X̂ to ~5e-5 of the scipy reference in the converged and rti loops
    # (benchmarks/integrators.py); 1e-5 reaches 1e-4 in X̂ in the rti loop.
    sim.accuracy = 5e-6
    sim.max_step_size = 0.01
    sim.use_error_control = True
    sim.target_realtime_rate = 0.0
    sim.publish_every_time_step = False
    return Scenario(
        name="output_feedback",
        controller=ControllerConfig(
            Q=(8.0 * np.eye(4)).tolist(),
            R=[[0.35]],
        ),
        observer=ObserverConfig(),
        X0=[0.5, 0.0, 0.5, 0.0],
        duration=5.0,
        simulator=sim,
    )


def two_link_scenario() -> Scenario:
    """The two-link flexible-joint arm (docs/theory.md §9) under state
    feedback: δ = 0.01 s, Tp = 0.2 s, N = 20, Q = 8·I₈, R = 0.35·I₂,
    |u_i| ≤ 20 N·m, |q_i|, |θ_i| ≤ 1.5 rad, |q̇_i|, |θ̇_i| ≤ 5 rad/s, the QIH
    ellipsoid with its penalty, constraints softened; 5 s from
    X(0) = (0.5, −0.5, 0, 0, 0.5, −0.5, 0, 0)."""
    sim = SimulatorConfig()
    sim.integration_scheme = "runge_kutta3"
    sim.accuracy = 1e-8
    sim.max_step_size = 0.01
    sim.use_error_control = True
    sim.target_realtime_rate = 0.0
    sim.publish_every_time_step = False
    return Scenario(
        name="two_link",
        system="two_link",
        controller=ControllerConfig(
            Q=(8.0 * np.eye(8)).tolist(),
            R=(0.35 * np.eye(2)).tolist(),
            x_max=[1.5, 1.5, 5.0, 5.0, 1.5, 1.5, 5.0, 5.0],
            terminal_set="ellipsoid",
            terminal_box=[1.0] * 8,
        ),
        observer=None,
        X0=[0.5, -0.5, 0.0, 0.0, 0.5, -0.5, 0.0, 0.0],
        duration=5.0,
        simulator=sim,
    )


def two_link_output_feedback_scenario() -> Scenario:
    """`two_link_scenario` from the rotor encoders y = (θ1, θ2): one
    extended high-gain observer per channel (e = 0.01, α = (15, 6),
    β = (12, 14, 1), the single link's saturation levels per channel),
    (ẑ, x̂)(0) = (0.8, −0.2, 0, 0, 0.8, −0.2, 0, 0), σ̂(0) = 0; radau3 at
    5e-6 as for the single link's output feedback."""
    s = two_link_scenario()
    s.name = "two_link_output_feedback"
    s.observer = ObserverConfig(
        initial_estimate=[0.8, -0.2, 0.0, 0.0, 0.8, -0.2, 0.0, 0.0, 0.0, 0.0]
    )
    s.simulator.integration_scheme = "radau3"
    s.simulator.accuracy = 5e-6
    return s


BUILTIN_SCENARIOS: dict[str, typing.Callable[[], Scenario]] = {
    "state_feedback": state_feedback_scenario,
    "output_feedback": output_feedback_scenario,
    "two_link": two_link_scenario,
    "two_link_output_feedback": two_link_output_feedback_scenario,
}


def scenario_to_yaml(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)


def save_scenario(scenario: Scenario, path) -> None:
    Path(path).write_text(scenario_to_yaml(scenario))


class _StrictLoader(__import__("yaml").SafeLoader):
    """PyYAML's safe loader, refusing duplicate keys (which it would
    silently resolve to the last)."""


def _construct_mapping(loader, node, deep=False):
    import yaml

    keys = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            dup = key in keys
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable key {V.show(key)}", key_node.start_mark
            ) from None
        if dup:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {V.show(key)}", key_node.start_mark
            )
        keys.add(key)
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(
    __import__("yaml").resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping
)


def _yaml_error_line(err) -> str:
    """One line from a PyYAML error: the problem and where."""
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    mark = getattr(err, "problem_mark", None)
    where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
    return f"{problem}{where}"


def _numeric_strings(value):
    """YAML 1.1 reads 1e-4 (no dot) as a string; Drake's loader, and we,
    read it as the float it spells."""
    if isinstance(value, str):
        try:
            f = float(value)
        except ValueError:
            return value
        low = value.strip().lower()
        if low in ("nan", "inf", "+inf", "-inf", "infinity", "-infinity"):
            return value  # YAML spells these .nan / .inf
        return f
    if isinstance(value, list):
        return [_numeric_strings(v) for v in value]
    if isinstance(value, dict):
        return {k: _numeric_strings(v) for k, v in value.items()}
    return value


def parse_value(text: str, what: str):
    """A YAML scalar or flow value from the command line; ValueError if it
    does not parse (named by `what`)."""
    import yaml

    try:
        value = yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as err:
        raise ValueError(f"{what}: value is not valid YAML ({_yaml_error_line(err)})")
    V.count_nodes(value)
    return _numeric_strings(value)


def _parse_override(item) -> tuple[list[str], typing.Any]:
    if not isinstance(item, str):
        raise ValueError(f"override {V.show(item)}: must be a 'key=value' string")
    if "=" not in item:
        raise ValueError(f"override {V.show(item)}: must be key=value (dotted key)")
    key, text = item.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ValueError(f"override {V.show(item)}: empty key")
    return key.split("."), parse_value(text, f"override {V.show(item)}")


def _field_types(schema) -> dict[str, typing.Any] | None:
    """Field name → type of a dataclass or a pydrake struct, else None."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if fields is not None:
        return {f.name: f.type for f in fields}
    return None


def _unwrap_optional(t):
    args = [a for a in typing.get_args(t) if a is not type(None)]
    if typing.get_origin(t) in (typing.Union, types.UnionType) and len(args) == 1:
        return args[0]
    return t


def _check_key(path: list[str], item: str) -> None:
    schema = Scenario
    for i, part in enumerate(path):
        types = _field_types(schema)
        if types is None or part not in types:
            raise ValueError(
                f"override {item!r}: unknown key {'.'.join(path[: i + 1])!r}"
                + (f" (known: {', '.join(types)})" if types else "")
            )
        schema = _unwrap_optional(types[part])


def _type_name(t) -> str:
    if typing.get_origin(t) in _UNION:
        return " or ".join(_type_name(a) for a in typing.get_args(t))
    return getattr(t, "__name__", None) or str(t).replace("typing.", "")


def _check_types(data, schema, path: str = "") -> None:
    """Checks YAML data against the schema's field types, so that a wrong
    type is reported with the field's dotted name (Drake's own loader names
    only the value)."""
    schema = _unwrap_optional(schema)
    if data is None:
        return
    types = _field_types(schema)
    if types is not None:
        if not isinstance(data, dict):
            raise ValueError(
                f"{path or 'scenario'}: must be a mapping, got {V.show(data)}"
            )
        for k, v in data.items():
            where = f"{path}.{k}" if path else k
            if k not in types:
                raise ValueError(f"{where}: unknown key (known: {', '.join(types)})")
            _check_types(v, types[k], where)
        return
    origin = typing.get_origin(schema)
    if origin is list:
        if not isinstance(data, list):
            raise ValueError(f"{path} = {V.show(data)}: must be a list")
        (item,) = typing.get_args(schema)
        for i, v in enumerate(data):
            _check_types(v, item, f"{path}[{i}]")
        return
    if origin is dict:
        if not isinstance(data, dict):
            raise ValueError(f"{path} = {V.show(data)}: must be a mapping")
        for k, v in data.items():
            if not isinstance(k, str):
                raise ValueError(f"{path}: key {V.show(k)} must be a string")
            _check_types(v, typing.get_args(schema)[1], f"{path}.{k}")
        return
    if schema is bool:
        ok = isinstance(data, bool)
    elif schema is int:
        ok = isinstance(data, int) and not isinstance(data, bool)
    elif schema is float:
        ok = isinstance(data, (int, float)) and not isinstance(data, bool)
        if isinstance(data, str):  # YAML 1.1 reads 1e-4 as a string;
            try:  # Drake's loader parses it as a float, and so do we
                float(data)
                ok = True
            except ValueError:
                ok = False
    elif schema is str:
        ok = isinstance(data, str)
    elif typing.get_origin(schema) in _UNION:
        ok = any(_type_ok(data, a) for a in typing.get_args(schema))
    else:
        ok = True
    if not ok:
        raise ValueError(
            f"{path} = {V.show(data)}: must be of type {_type_name(schema)}"
        )


def _type_ok(data, t) -> bool:
    try:
        _check_types(data, t)
    except ValueError:
        return False
    return True


def _apply_overrides(data: dict, overrides: typing.Iterable[str]) -> dict:
    data = copy.deepcopy(data)
    for item in overrides:
        path, value = _parse_override(item)
        _check_key(path, item)
        node = data
        for i, part in enumerate(path[:-1]):
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
            if not isinstance(node, dict):
                raise ValueError(
                    f"override {V.show(item)}: {'.'.join(path[: i + 1])} is "
                    f"{V.show(node)}, not a mapping (set it as a whole or drop "
                    "the earlier override)"
                )
        node[path[-1]] = value
    return data


def _overrides_list(overrides) -> list:
    if isinstance(overrides, (str, bytes)):
        raise ValueError(
            f"overrides = {V.show(overrides)}: must be a list of 'key=value' "
            "strings, not one string"
        )
    try:
        return list(overrides)
    except TypeError:
        raise ValueError(
            f"overrides = {V.show(overrides)}: must be a list of 'key=value' strings"
        ) from None


def load_scenario(
    name_or_file: str | Path = "state_feedback",
    overrides: typing.Iterable[str] = (),
) -> Scenario:
    """A built-in scenario by name, or a YAML file (on top of the built-in
    default of its ``name``, else of ``state_feedback``), then inline
    ``key=value`` overrides, e.g. ``controller.N=10`` or ``observer.e=0.005``.
    Raises ValueError naming the offending key or value.
    """
    import yaml

    overrides = _overrides_list(overrides)
    if not isinstance(name_or_file, (str, Path)):
        raise ValueError(
            f"scenario = {V.show(name_or_file)}: must be a built-in name or a path"
        )
    key = str(name_or_file)
    given_controller_keys = set()  # controller fields the file sets
    user_defaults = False  # the base is `user_system_scenario`
    if key in BUILTIN_SCENARIOS:
        data = yaml.safe_load(scenario_to_yaml(BUILTIN_SCENARIOS[key]()))
    else:
        path = Path(key)
        if not key or not path.is_file():
            raise ValueError(
                f"scenario {V.show(key)}: not a built-in name "
                f"({', '.join(BUILTIN_SCENARIOS)}) nor an existing YAML file"
            )
        if path.stat().st_size > 1_000_000:
            raise ValueError(f"scenario file {key}: larger than 1 MB, refused")
        try:
            file_text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ValueError(f"scenario file {key}: not a UTF-8 text file") from None
        except OSError as err:
            raise ValueError(f"scenario file {key}: cannot be read ({err.strerror})")
        try:
            file_data = yaml.load(file_text, Loader=_StrictLoader)
        except yaml.YAMLError as err:
            raise ValueError(
                f"scenario file {key}: invalid YAML ({_yaml_error_line(err)})"
            ) from None
        if file_data is None:
            file_data = {}
        if not isinstance(file_data, dict):
            raise ValueError(f"scenario file {key}: must hold a mapping")
        V.count_nodes(file_data)
        file_data = _numeric_strings(file_data)
        base_name = file_data.get("name", "state_feedback")
        if not isinstance(base_name, str):
            raise ValueError(
                f"scenario file {key}: name = {V.show(base_name)}: must be a string"
            )
        _check_types(file_data, Scenario)
        if isinstance(file_data.get("controller"), dict):
            given_controller_keys = set(file_data["controller"])
        system = file_data.get("system", "flexible_joint")
        base_dir = str(path.resolve().parent)
        if isinstance(system, str) and system.count(":") == 1:
            mod, fn = system.split(":")
            if mod.endswith(".py") and not Path(mod).is_absolute():
                if (Path(base_dir) / mod).is_file():  # relative to the file
                    system = f"{(Path(base_dir) / mod).resolve()}:{fn}"
                    file_data = {**file_data, "system": system}
        builtin = BUILTIN_SCENARIOS.get(base_name)
        builtin = builtin() if builtin is not None else None
        if builtin is not None and builtin.system == system:
            base = builtin  # e.g. a file on top of 'two_link'
        elif system != "flexible_joint":
            user_defaults = True
            base = user_system_scenario(system, base_dir)
            obs = file_data.get("observer")
            if isinstance(obs, dict) and "initial_estimate" not in obs:
                # the stated rule: a zero initial estimate unless given
                um = resolve_system(system, base_dir)
                file_data = dict(file_data)
                file_data["observer"] = {
                    **obs,
                    "initial_estimate": [0.0] * (um.n + um.m),  # m(r + 3)
                }
        else:
            base = state_feedback_scenario()
        data = yaml.safe_load(scenario_to_yaml(base))
        data = _merge(data, file_data)
    data = _apply_overrides(data, overrides)
    _check_types(data, Scenario)
    # Drake's YAML cannot say "null" for a field whose default is a value:
    # for a user system, x_max given nowhere means no state bounds.
    user_no_xmax = user_defaults and (
        "x_max" not in given_controller_keys | _override_keys(overrides)
    )
    text = yaml.safe_dump(data)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, ValueError, TypeError) as err:
        where = f" with overrides {V.show(overrides)}" if overrides else ""
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"scenario {V.show(key)}{where}: {msg[:200]}") from None
    if user_no_xmax:
        scenario.controller.x_max = None
    scenario.validate()
    return scenario


def _override_keys(overrides) -> set:
    keys = set()
    for item in overrides:
        k = str(item).split("=", 1)[0].strip()
        if k.startswith("controller."):
            keys.add(k.split(".")[1])
    return keys


def _merge(base: dict, top: dict) -> dict:
    """`top` on top of `base`, recursively for nested mappings."""
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out
