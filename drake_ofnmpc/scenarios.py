"""The thesis's scenarios as typed configuration (SPEC §4, Tables 3.1, 3.2, 4.1).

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
from pydrake.systems.analysis import SimulatorConfig

from .manipulator import ManipulatorParams, require_positive_finite

SolverOption = typing.Union[int, float, str]

TERMINAL_SETS = ("box", "ellipsoid", "none")
SOLVERS = ("sqp", "ipopt", "nlopt")
MODES = ("converged", "rti", "sqp")
DYNAMICS = ("symbolic", "symbolic_raw", "python")


def _matrix(owner: str, name: str, value, shape=None) -> np.ndarray:
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} = {value!r}: must be a matrix of numbers")
    if M.ndim == 0:
        M = M.reshape(1, 1)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(
            f"{owner}.{name} has shape {M.shape}: must be a square matrix "
            "(a list of rows)"
        )
    if shape is not None and M.shape != shape:
        raise ValueError(f"{owner}.{name} has shape {M.shape}: must be {shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{owner}.{name} = {value!r}: entries must be finite")
    if not np.allclose(M, M.T, rtol=0, atol=1e-12 * max(1.0, np.abs(M).max())):
        raise ValueError(f"{owner}.{name} = {value!r}: must be symmetric")
    return M


def _vector(owner: str, name: str, value, n=None, positive=False) -> np.ndarray:
    try:
        v = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} = {value!r}: must be a list of numbers")
    if n is not None and v.size != n:
        raise ValueError(f"{owner}.{name} has {v.size} entries: must have {n}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{owner}.{name} = {value!r}: entries must be finite")
    if positive and np.any(v <= 0):
        raise ValueError(f"{owner}.{name} = {value!r}: entries must be > 0")
    return v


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
    x_max: list[float] = dataclasses.field(default_factory=lambda: [1.5] * 4)
    """State bounds |X_j| ≤ x_max[j] at the nodes after the initial one."""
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
        o = "ControllerConfig"
        Q = _matrix(o, "Q", self.Q)
        R = _matrix(o, "R", self.R)
        if n is not None and Q.shape != (n, n):
            raise ValueError(f"{o}.Q has shape {Q.shape}: the model has {n} states")
        if m is not None and R.shape != (m, m):
            raise ValueError(f"{o}.R has shape {R.shape}: the model has {m} inputs")
        if np.linalg.eigvalsh(Q).min() < -1e-12:
            raise ValueError(f"{o}.Q = {self.Q}: must be positive semidefinite")
        if np.linalg.eigvalsh(R).min() <= 0:
            raise ValueError(f"{o}.R = {self.R}: must be positive definite")
        require_positive_finite(o, "Tp", self.Tp)
        require_positive_finite(o, "delta", self.delta)
        if isinstance(self.N, bool) or not isinstance(self.N, (int, np.integer)):
            raise ValueError(f"{o}.N = {self.N!r}: must be an integer >= 1")
        if self.N < 1:
            raise ValueError(f"{o}.N = {self.N}: must be an integer >= 1")
        if (
            not isinstance(self.rk4_substeps, (int, np.integer))
            or self.rk4_substeps < 1
        ):
            raise ValueError(
                f"{o}.rk4_substeps = {self.rk4_substeps!r}: must be an integer >= 1"
            )
        h = self.Tp / self.N
        ratio = self.delta / h
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise ValueError(
                f"{o}.delta = {self.delta}: must be an integer multiple of the "
                f"interval length Tp/N = {h:g} s (Tp = {self.Tp}, N = {self.N})"
            )
        if round(ratio) > self.N:
            raise ValueError(
                f"{o}.delta = {self.delta}: must not exceed the horizon Tp = {self.Tp}"
            )
        require_positive_finite(o, "u_max", self.u_max)
        nx = Q.shape[0]
        _vector(o, "x_max", self.x_max, nx, positive=True)
        if self.terminal_set not in TERMINAL_SETS:
            raise ValueError(
                f"{o}.terminal_set = {self.terminal_set!r}: must be one of "
                f"{TERMINAL_SETS}"
            )
        _vector(o, "terminal_box", self.terminal_box, nx, positive=True)
        k = float(self.kappa_fraction)
        if not (math.isfinite(k) and 0.0 < k < 1.0):
            raise ValueError(
                f"{o}.kappa_fraction = {self.kappa_fraction!r}: must be in (0, 1)"
            )
        require_positive_finite(o, "slack_weight", self.slack_weight)
        require_positive_finite(o, "feasibility_tol", self.feasibility_tol)
        if self.mode not in MODES:
            raise ValueError(f"{o}.mode = {self.mode!r}: must be one of {MODES}")
        if self.solver not in SOLVERS:
            raise ValueError(
                f"{o}.solver = {self.solver!r}: must be one of {SOLVERS}; "
                "licensed solvers (SNOPT) are never used"
            )
        for flag in ("condensed_qp", "rti_preparation"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(
                    f"{o}.{flag} = {getattr(self, flag)!r}: must be true or false"
                )
        if not isinstance(self.sqp_max_iterations, int) or self.sqp_max_iterations < 1:
            raise ValueError(
                f"{o}.sqp_max_iterations = {self.sqp_max_iterations!r}: must be an "
                "integer >= 1"
            )
        require_positive_finite(o, "sqp_tolerance", self.sqp_tolerance)
        require_positive_finite(o, "time_budget_fraction", self.time_budget_fraction)
        try:
            tau = float(self.delay)
        except (TypeError, ValueError):
            tau = math.nan
        if not (0.0 <= tau <= self.delta * (1 + 1e-12)):
            raise ValueError(
                f"{o}.delay = {self.delay!r}: must be in [0, delta] = [0, {self.delta}]"
            )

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
    """Extended high-gain + high-gain observer settings (SPEC §3, Table 4.1)."""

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
    initial_estimate: list[float] = dataclasses.field(
        default_factory=lambda: [0.9, 0.0, 0.9, 0.0, 0.0]
    )
    """(ẑ1, ẑ2, x̂1, x̂2, σ̂)(0)."""

    def validate(self, r: int = 2) -> None:
        """r: relative degree of the observed system (the manipulator: 2)."""
        o = "ObserverConfig"
        require_positive_finite(o, "e", self.e)
        _vector(o, "alpha", self.alpha, 2)
        _vector(o, "beta", self.beta, r + 1)
        for name in ("sat_z1", "sat_z2", "sat_sigma", "sat_x1", "sat_x2"):
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                v = float("nan")
            if math.isnan(v) or v <= 0:
                raise ValueError(f"{o}.{name} = {getattr(self, name)!r}: must be > 0")
        _vector(o, "initial_estimate", self.initial_estimate, r + 3)


@dataclasses.dataclass
class UncertaintyConfig:
    """Disturbance and measurement noise acting on the true plant (issue 7).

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
        o = "UncertaintyConfig"
        for name in (
            "disturbance_offset",
            "disturbance_amplitude",
            "disturbance_frequency",
            "disturbance_start",
        ):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{o}.{name} = {v!r}: must be a finite number")
        for name in ("noise_std", "noise_bandwidth"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{o}.{name} = {v!r}: must be a finite number >= 0")
        require_positive_finite(o, "noise_period", self.noise_period)
        if (
            isinstance(self.noise_seed, bool)
            or not isinstance(self.noise_seed, int)
            or self.noise_seed < 0
        ):
            raise ValueError(
                f"{o}.noise_seed = {self.noise_seed!r}: must be an integer >= 0"
            )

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
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
                raise ValueError(f"FaultConfig.{f.name} = {v!r}: must be a number")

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
    uncertainty: UncertaintyConfig = dataclasses.field(
        default_factory=UncertaintyConfig
    )
    """Disturbance torque and measurement noise (none by default)."""
    faults: FaultConfig = dataclasses.field(default_factory=FaultConfig)
    """Injected faults (none by default)."""

    def validate(self) -> None:
        self.plant.validate()
        if self.model is not None:
            self.model.validate()
        self.controller.validate(n=4, m=1)
        if self.observer is not None:
            self.observer.validate()
        _vector("Scenario", "X0", self.X0, 4)
        self.uncertainty.validate()
        self.faults.validate()
        if self.dynamics not in DYNAMICS:
            raise ValueError(
                f"Scenario.dynamics = {self.dynamics!r}: must be one of {DYNAMICS}"
            )
        require_positive_finite("Scenario", "duration", self.duration)
        if not isinstance(self.restart_integrator, bool):
            raise ValueError(
                f"Scenario.restart_integrator = {self.restart_integrator!r}: "
                "must be true or false"
            )

    @property
    def model_params(self) -> ManipulatorParams:
        return self.plant if self.model is None else self.model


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


BUILTIN_SCENARIOS: dict[str, typing.Callable[[], Scenario]] = {
    "state_feedback": state_feedback_scenario,
    "output_feedback": output_feedback_scenario,
}


def scenario_to_yaml(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)


def save_scenario(scenario: Scenario, path) -> None:
    Path(path).write_text(scenario_to_yaml(scenario))


def _parse_override(item: str) -> tuple[list[str], typing.Any]:
    import yaml  # PyYAML ships with drake

    if "=" not in item:
        raise ValueError(f"override {item!r}: must be key=value (dotted key)")
    key, text = item.split("=", 1)
    key = key.strip()
    if not key:
        raise ValueError(f"override {item!r}: empty key")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"override {item!r}: value is not valid YAML ({err})")
    return key.split("."), value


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
            raise ValueError(f"{path or 'scenario'}: must be a mapping, got {data!r}")
        for k, v in data.items():
            where = f"{path}.{k}" if path else k
            if k not in types:
                raise ValueError(f"{where}: unknown key (known: {', '.join(types)})")
            _check_types(v, types[k], where)
        return
    origin = typing.get_origin(schema)
    if origin is list:
        if not isinstance(data, list):
            raise ValueError(f"{path} = {data!r}: must be a list")
        (item,) = typing.get_args(schema)
        for i, v in enumerate(data):
            _check_types(v, item, f"{path}[{i}]")
        return
    if origin is dict:
        if not isinstance(data, dict):
            raise ValueError(f"{path} = {data!r}: must be a mapping")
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
    else:
        ok = True
    if not ok:
        raise ValueError(f"{path} = {data!r}: must be of type {_type_name(schema)}")


def _apply_overrides(data: dict, overrides: typing.Iterable[str]) -> dict:
    data = copy.deepcopy(data)
    for item in overrides:
        path, value = _parse_override(item)
        _check_key(path, item)
        node = data
        for part in path[:-1]:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
        node[path[-1]] = value
    return data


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

    key = str(name_or_file)
    if key in BUILTIN_SCENARIOS:
        base = BUILTIN_SCENARIOS[key]()
        data = yaml.safe_load(scenario_to_yaml(base))
    else:
        path = Path(key)
        if not path.is_file():
            raise ValueError(
                f"scenario {key!r}: not a built-in name "
                f"({', '.join(BUILTIN_SCENARIOS)}) nor an existing YAML file"
            )
        try:
            file_data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as err:
            raise ValueError(f"scenario file {key}: invalid YAML ({err})") from None
        if not isinstance(file_data, dict):
            raise ValueError(f"scenario file {key}: must hold a mapping")
        base_name = file_data.get("name")
        base_fn = BUILTIN_SCENARIOS.get(base_name, state_feedback_scenario)
        data = yaml.safe_load(scenario_to_yaml(base_fn()))
        data = _merge(data, file_data)
    overrides = list(overrides)
    data = _apply_overrides(data, overrides)
    _check_types(data, Scenario)
    text = yaml.safe_dump(data)
    overrides = list(overrides)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, ValueError, TypeError) as err:
        where = f" with overrides {overrides}" if overrides else ""
        raise ValueError(f"scenario {key!r}{where}: {err}") from None
    scenario.validate()
    return scenario


def _merge(base: dict, top: dict) -> dict:
    """`top` on top of `base`, recursively for nested mappings."""
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out
