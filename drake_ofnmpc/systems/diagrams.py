"""State- and output-feedback closed loops wired with DiagramBuilder.

State feedback (chapter 3)::

    manipulator.state ──► nmpc.estimated_state;  nmpc.control ──► manipulator.u

Output feedback (chapter 4)::

    manipulator.y ──► observer.observed_system_output
    observer.estimated_state ──► nmpc.estimated_state
    nmpc.control ──► manipulator.u and observer.observed_system_input

Every system is named; the true state, the estimate, the raw observer state
(σ̂ included) are logged every δ/`log_substeps` by `VectorLogSink`s, and the
controller's own per-sample record gives u(t_i) exactly as applied
(a logger publishing at t_i would show the value held before the update).

Integration: `scenario.simulator` (a Drake SimulatorConfig) is applied as
is. The output-feedback default is radau3 (L-stable, error-controlled) at
accuracy 1e-5: the observer's error dynamics reach ~1e5 rad/s at e = 0.01,
where explicit schemes are stability-limited (docs/theory.md §4). With
`dynamics: symbolic` the observer integrates its peaking states in the
coordinates w = c·sinh(s) (estimation/observer.py), so that Drake's absolute error
control is relative while they peak; tests/test_output_feedback.py checks
the closed loop against scipy's Radau at rtol 1e-7 (tests/reference.py).
"""

import copy
import dataclasses
import math
import time

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    MatrixGain,
)

from .. import validation as V
from ..control.controller import DIAGNOSTICS, NmpcController
from ..estimation.held_noise import HeldNoise
from ..estimation.observer import (
    ExtendedHighGainObserver,
    SymbolicExtendedHighGainObserver,
)
from ..validation import MAX_MAGNITUDE
from .config import FAST_NOISE_INTEGRATION
from .disturbance import DisturbanceSource
from .measurement import MeasurementChannel, add_measurement_noise
from .scenario import Scenario


@dataclasses.dataclass
class ClosedLoopResult:
    """Trajectories of one run. Sample arrays are at the controller's t_i."""

    scenario: Scenario
    """The scenario that was run."""
    t: np.ndarray
    """Log times (every δ/log_substeps) [s]."""
    X: np.ndarray
    """True state at t, (len(t), n)."""
    Xhat: np.ndarray | None
    """Saturated estimate seen by the controller at t (output feedback)."""
    observer_state: np.ndarray | None
    """Raw observer state (ẑ1, ẑ2, x̂1, x̂2, σ̂) at t (output feedback)."""
    t_samples: np.ndarray
    """Sample instants t_i."""
    u_samples: np.ndarray
    """u applied on [t_i, t_i + δ)."""
    x_samples: np.ndarray
    """The state (or estimate) the controller read at t_i."""
    diagnostics: np.ndarray
    """Controller diagnostics per sample (columns: controller.DIAGNOSTICS)."""
    solve_wall_s: np.ndarray
    """Wall time of each controller sample [s] (with the rti preparation of
    the next; the latency from X̂ to u is diag("feedback_time"))."""
    sim_wall_s: float
    """Wall time of the closed-loop simulation alone [s]."""
    status: str = "ok"
    """'ok' (the run reached its duration), or why it stopped early:
    'timeout' (the wall-clock limit), 'state_diverged' (a state not finite
    or beyond 1e6), 'integration_failed: ...' (the integrator gave up, e.g.
    its step size collapsed). The arrays then end where the run stopped."""
    integrator_steps: int = 0
    """Integrator steps taken over the run (a deterministic measure of the
    integration's cost)."""
    state_peaks: dict = dataclasses.field(default_factory=dict)
    """Peak |value| of each plant state ('plant') and raw observer estimate
    ('observer') over every integrator step, not only the logged instants."""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def t_applied(self) -> np.ndarray:
        """When each u_samples[i] starts to act: t_i + the controller delay."""
        return self.t_samples + self.scenario.controller.delay

    def u_at(self, t: np.ndarray) -> np.ndarray:
        """The input acting at the given times (the zero-order hold).

        Parameters
        ----------
        t : numpy.ndarray
            Times [s], shape (k,).

        Returns
        -------
        numpy.ndarray
            Shape (k, m): at each time, the last of `u_samples` that started to
            act by then (from `t_applied`); zero before the first one acts.
        """
        t = np.asarray(t)
        idx = np.searchsorted(self.t_applied, t + 1e-12, side="right") - 1
        u = self.u_samples[np.clip(idx, 0, len(self.u_samples) - 1)]
        return np.where((idx >= 0)[:, None], u, 0.0)

    def diag(self, name: str) -> np.ndarray:
        """One column of the controller's diagnostics.

        Parameters
        ----------
        name : str
            One of `DIAGNOSTICS`, e.g. 'status', 'iterations', 'cost'.

        Returns
        -------
        numpy.ndarray
            One value per sample, shape (len(t_samples),).
        """
        return self.diagnostics[:, DIAGNOSTICS.index(name)]


def make_controller(scenario: Scenario, name: str = "nmpc") -> NmpcController:
    """The NMPC controller of a scenario, for a diagram of your own.

    Its `controller` settings act on the prediction model of the scenario's
    system, with the scenario's injected solver failures.

    Parameters
    ----------
    scenario : Scenario
        The scenario whose controller to build.
    name : str
        The Drake system's name.

    Returns
    -------
    NmpcController
        The controller, not yet in any diagram.
    """
    model = scenario.system_model().prediction_model()
    ctrl = NmpcController(scenario.controller, model, name=name)
    f = scenario.faults
    ctrl.failure_window = (f.solver_failure_start, f.solver_failure_end)
    return ctrl


def fast_noise(scenario: Scenario) -> bool:
    """Whether the run integrates with `FAST_NOISE_INTEGRATION`
    (`UncertaintyConfig.noise_integration: auto` and noise held faster than
    δ into an observer)."""
    return scenario.uncertainty.fast_noise(
        scenario.controller.delta, scenario.observer is not None
    )


def fast_noise_note(scenario: Scenario) -> str | None:
    """What `fast_noise` changes, in one line (None where it does not)."""
    if not fast_noise(scenario):
        return None
    u, f = scenario.uncertainty, FAST_NOISE_INTEGRATION
    return (
        f"noise held for {u.noise_period:g} s < δ = {scenario.controller.delta:g} s: "
        f"integrating with {f['integration_scheme']} at {f['accuracy']:g}, the "
        "noise response resolved by the integrator "
        "(uncertainty.noise_integration=as_set keeps the scenario's settings)"
    )


def simulator_config(scenario: Scenario):
    """The Drake SimulatorConfig the run applies: the scenario's, with
    `FAST_NOISE_INTEGRATION` in place of its scheme and accuracy where
    `fast_noise` (a copy; the scenario is not changed)."""
    cfg = scenario.simulator
    if fast_noise(scenario):
        cfg = copy.copy(cfg)
        for k, v in FAST_NOISE_INTEGRATION.items():
            setattr(cfg, k, v)
    return cfg


def split_noise(scenario: Scenario) -> bool:
    """Whether the loop integrates the observer's response to the noise in
    closed form (`UncertaintyConfig.split_noise_response`): white held noise
    into the C++ observer, with no measurement faults (the measurement
    channel holds y + n, so the noise must stay outside the observer)."""
    unc, f = scenario.uncertainty, scenario.faults
    return bool(
        scenario.observer is not None
        and unc.noise_std > 0
        and unc.split_noise_response
        and not fast_noise(scenario)
        and unc.noise_bandwidth == 0
        and scenario.dynamics in ("symbolic", "symbolic_raw")
        and not f.measurement
    )


def _add_plant(builder, scenario):
    """The scenario's plant, its disturbance input fed where it has one."""
    plant = builder.AddSystem(scenario.plant.make_plant(scenario.dynamics))
    if plant.HasInputPort("disturbance"):
        unc = scenario.uncertainty
        if unc.disturbance_offset or unc.disturbance_amplitude:
            dist = builder.AddSystem(DisturbanceSource(unc))
        else:
            dist = builder.AddSystem(ConstantVectorSource(np.zeros(1)))
            dist.set_name("no_disturbance")
        builder.Connect(dist.get_output_port(), plant.get_input_port_disturbance())
    return plant


def _make_observer(scenario, nf, held):
    """The scenario's observer of the normal form `nf` (its C++ symbolic
    evaluation, raw or scaled against peaking, or the Python one)."""
    if scenario.dynamics == "symbolic":
        obs = SymbolicExtendedHighGainObserver(
            nf, scenario.observer, name="observer", held_noise=held
        )
    elif scenario.dynamics == "symbolic_raw":
        obs = SymbolicExtendedHighGainObserver(
            nf,
            scenario.observer,
            peaking_scales=None,
            name="observer",
            held_noise=held,
        )
    else:
        obs = ExtendedHighGainObserver(nf, scenario.observer, name="observer")
    return obs


def _sensor(scenario, ctrl, held):
    """The measurement chain between y and the observer (noise, unless held
    inside the observer; the fault channel, whose flag goes to the
    controller): a list of ``stage(builder, y) -> y'``, and a list that
    will hold the fault channel once built."""
    unc, f = scenario.uncertainty, scenario.faults
    sensor = []
    if unc.noise_std > 0 and held is None:
        sensor.append(lambda b, y: add_measurement_noise(b, y, unc))
    channel = []
    if f.measurement:

        def through_channel(b, y):
            ch = b.AddSystem(MeasurementChannel(f))
            b.Connect(y, ch.get_input_port(0))
            b.Connect(ch.get_output_port(1), ctrl.get_input_port_measurement_fault())
            channel.append(ch)
            return ch.get_output_port(0)

        sensor.append(through_channel)
    return sensor, channel


def _add_scene(builder, scenario, parts, meshcat):
    """A Meshcat scene of the true configuration and the estimated one,
    published at the samples."""
    plant = parts["plant"]
    from pydrake.systems.primitives import Multiplexer

    from .visualization import AnimationScene

    scene = AnimationScene(
        meshcat,
        estimate="observer" in parts,
        period=scenario.controller.delta,
        drawing=scenario.drawing(),
    )
    sub = builder.AddSystem(scene.diagram)
    sub.set_name("meshcat_scene")
    mux = builder.AddSystem(Multiplexer([scene.n, scene.n]))
    mux.set_name("true_and_estimated_state")
    builder.Connect(plant.get_output_port_state(), mux.get_input_port(0))
    est = (
        parts["observer"].get_output_port_estimated_state()
        if "observer" in parts
        else plant.get_output_port_state()
    )
    builder.Connect(est, mux.get_input_port(1))
    to_q = builder.AddSystem(MatrixGain(scene.positions_matrix))
    to_q.set_name("scene_positions")
    builder.Connect(mux.get_output_port(0), to_q.get_input_port())
    builder.Connect(to_q.get_output_port(), sub.get_input_port(0))
    return scene


def build_closed_loop(
    scenario: Scenario, log_substeps: int = 1, meshcat=None, validate: bool = True
):
    """The Drake diagram of a scenario's closed loop.

    Output feedback if `scenario.observer` is set, state feedback otherwise.
    The diagram exports the output ports `state` (the true X), `control`
    (u), `diagnostics` and, in output feedback, `estimated_state` (X̂), so
    that other systems (a visualizer, a logger) can be attached.

    Parameters
    ----------
    scenario : Scenario
        What to build: plant, controller, observer, noise and faults.
    log_substeps : int
        The loggers publish every δ/log_substeps (1: at the samples only,
        where the integrator stops anyway).
    meshcat : pydrake.geometry.Meshcat or None
        Draw the loop in this Meshcat while it runs (the true configuration,
        and the estimated one translucent). Its frames are published at the
        samples, so it never changes the integration.
    validate : bool
        Validate the scenario first; False: it is known valid (just loaded,
        or derived from a valid one).

    Returns
    -------
    diagram : pydrake.systems.framework.Diagram
        The closed loop.
    parts : dict
        Its named subsystems and loggers ('plant', 'controller', 'observer',
        'state_log', ...).
    """
    if validate:
        scenario.validate()
    builder = DiagramBuilder()
    plant = _add_plant(builder, scenario)
    unc = scenario.uncertainty
    ctrl = builder.AddSystem(make_controller(scenario))
    period = scenario.controller.delta / log_substeps
    if scenario.observer is None:
        parts = add_closed_loop(builder, plant, ctrl)
    else:
        nf = scenario.system_model().normal_form()
        held = None
        if split_noise(scenario):
            held = HeldNoise(unc.noise_std, unc.noise_period, unc.noise_seed)
        obs = _make_observer(scenario, nf, held)
        obs = builder.AddSystem(obs)
        sensor, channel = _sensor(scenario, ctrl, held)
        parts = add_closed_loop(builder, plant, ctrl, obs, measurement=sensor)
        if channel:
            parts["measurement_channel"] = channel[0]
        lx = LogVectorOutput(obs.get_output_port_estimated_state(), builder, period)
        lx.set_name("estimate_logger")
        lo = LogVectorOutput(obs.get_output_port_observer_state(), builder, period)
        lo.set_name("observer_state_logger")
        parts["estimate_logger"] = lx
        parts["observer_state_logger"] = lo
    lp = LogVectorOutput(plant.get_output_port_state(), builder, period)
    lp.set_name("state_logger")
    parts["state_logger"] = lp
    builder.ExportOutput(plant.get_output_port_state(), "state")
    builder.ExportOutput(ctrl.get_output_port_control(), "control")
    builder.ExportOutput(ctrl.get_output_port_diagnostics(), "diagnostics")
    if "observer" in parts:
        builder.ExportOutput(
            parts["observer"].get_output_port_estimated_state(), "estimated_state"
        )
    if meshcat is not None and has_geometry(scenario):
        parts["scene"] = _add_scene(builder, scenario, parts, meshcat)
    diagram = builder.Build()
    diagram.set_name(
        "state_feedback_loop" if scenario.observer is None else "output_feedback_loop"
    )
    return diagram, parts


def add_output_feedback(
    builder,
    model,
    controller_config,
    observer_config,
    plant=None,
    name: str = "",
    normal_form=None,
):
    """Adds an output-feedback loop of a `SystemModel` to a builder.

    The plant, the extended high-gain observer of its normal form (C++
    evaluation, peaking coordinates) and the NMPC controller on its
    prediction model, wired as in docs/theory.md §4::

        plant.y → observer;  nmpc.control → plant.u, observer;  observer.X̂ → nmpc

    Write the initial estimate with ``observer.set_observer_state(
    observer_context, observer_config.initial_estimate)``: the observer may
    integrate in other coordinates, so do not write its continuous state
    directly.

    Parameters
    ----------
    builder : pydrake.systems.framework.DiagramBuilder
        Where to add the loop.
    model : SystemModel
        The model the controller predicts with and the observer is built on.
    controller_config : ControllerConfig
        The controller's settings.
    observer_config : ObserverConfig
        The observer's settings, sized for the normal form.
    plant : pydrake.systems.framework.System or None
        The plant to control (ports `u` and `y`); None: ``model.plant()``.
    name : str
        Prefix of every added system's name (unique defaults without it).
    normal_form : NormalForm or None
        The observer's normal form; None: ``model.normal_form()``.

    Returns
    -------
    dict
        {'plant', 'observer', 'controller'}: the systems in `builder`.
    """
    from ..estimation.observer import SymbolicExtendedHighGainObserver

    nf = normal_form if normal_form is not None else model.normal_form()
    observer_config.validate(r=nf.r, m=nf.m)
    pre = f"{name}_" if name else ""
    if plant is None:
        plant = model.plant(f"{pre}plant" if name else None)
    plant = builder.AddSystem(plant) if not _in_builder(builder, plant) else plant
    _port(plant, "input", "u", model.m, "add_output_feedback")
    _port(plant, "output", "y", nf.m, "add_output_feedback")
    obs = builder.AddSystem(
        SymbolicExtendedHighGainObserver(
            nf, observer_config, name=f"{pre}observer" if name else None
        )
    )
    ctrl = builder.AddSystem(
        NmpcController(
            controller_config,
            model.prediction_model(),
            name=f"{pre}nmpc" if name else None,
        )
    )
    return add_closed_loop(builder, plant, ctrl, obs)


def add_closed_loop(builder, plant, controller, observer=None, measurement=()):
    """Wires a closed loop in a builder.

    The one assembly every loop of the package goes through
    (`build_closed_loop`, `add_output_feedback`)::

        state feedback:   plant.state → controller → plant.u
        output feedback:  plant.y → measurement … → observer → X̂ →
                          controller → plant.u and observer.u

    Systems not yet in `builder` are added, in the order plant, controller,
    observer.

    Parameters
    ----------
    builder : pydrake.systems.framework.DiagramBuilder
        Where to wire the loop.
    plant : pydrake.systems.framework.System
        Any Drake System (a LeafSystem or a Diagram) with an input port named
        `u` and an output port `state` (state feedback) or `y` (output
        feedback), of the controller's sizes.
    controller : NmpcController
        The controller.
    observer : ExtendedHighGainObserver or SymbolicExtendedHighGainObserver or None
        The observer; None for state feedback.
    measurement : sequence of callable
        Functions ``f(builder, y_port) -> y_port`` applied in order to the
        measured output before the observer (noise, faults, a sensor model of
        your own).

    Returns
    -------
    dict
        {'plant', 'controller'} and, in output feedback, 'observer'.

    Raises
    ------
    ValueError
        A port missing or of the wrong size, named with its system.
    """
    for system in (plant, controller, observer):
        if system is not None and not _in_builder(builder, system):
            builder.AddSystem(system)
    m, n = controller.m, controller.n
    builder.Connect(controller.get_output_port_control(), _port(plant, "input", "u", m))
    parts = {"plant": plant, "controller": controller}
    if observer is None:
        builder.Connect(
            _port(plant, "output", "state", n),
            controller.get_input_port_estimated_state(),
        )
        return parts
    y = _port(
        plant, "output", "y", observer.get_input_port_observed_system_output().size()
    )
    for step in measurement:
        y = step(builder, y)
    builder.Connect(y, observer.get_input_port_observed_system_output())
    builder.Connect(
        controller.get_output_port_control(),
        observer.get_input_port_observed_system_input(),
    )
    builder.Connect(
        observer.get_output_port_estimated_state(),
        controller.get_input_port_estimated_state(),
    )
    parts["observer"] = observer
    return parts


def _port(system, kind: str, name: str, size: int, owner: str = "add_closed_loop"):
    """The `name` port of any Drake System (a LeafSystem or a Diagram that
    exports it), of the size the model says; ValueError naming what is
    missing or wrong."""
    has = system.HasInputPort if kind == "input" else system.HasOutputPort
    get = system.GetInputPort if kind == "input" else system.GetOutputPort
    count = system.num_input_ports() if kind == "input" else system.num_output_ports()
    ports = system.get_input_port if kind == "input" else system.get_output_port
    if not has(name):
        names = [ports(i).get_name() for i in range(count)]
        raise ValueError(
            f"{owner}: plant {system.get_name()!r} has no {kind} port "
            f"{name!r} (its {kind} ports: {', '.join(names) or 'none'}); export "
            f"one named {name!r} (DiagramBuilder.Export{kind.title()}(..., "
            f"{name!r}))"
        )
    port = get(name)
    if port.size() != size:
        raise ValueError(
            f"{owner}: plant {system.get_name()!r} {kind} port "
            f"{name!r} has size {port.size()}, the model needs {size}"
        )
    return port


def _in_builder(builder, system) -> bool:
    return any(s is system for s in builder.GetSystems())


def simulate_state_feedback_twin(
    scenario: Scenario, wall_limit: float = math.inf
) -> "ClosedLoopResult":
    """The state-feedback loop with the same controller, δ, Q, R and true
    X(0) as an output-feedback scenario: its reference X_s (docs/theory.md §7)."""
    twin = dataclasses.replace(scenario, name="state_feedback_reference", observer=None)
    # valid as its output-feedback scenario is: built once, not validated again
    loop = build_closed_loop(twin, validate=False)
    return simulate(twin, wall_limit=wall_limit, loop=loop)


def has_geometry(scenario: Scenario) -> bool:
    """Whether a scenario's system can be drawn: a built-in arm, or a user
    system with a `geometry`.

    Parameters
    ----------
    scenario : Scenario
        The scenario.

    Returns
    -------
    bool
        True if Meshcat and animation.html can draw it.
    """
    return scenario.drawing() is not None


def check_buildable(scenario: Scenario, validate: bool = True):
    """Builds the closed loop once: a scenario whose blocks cannot be built
    (e.g. terminal ingredients that do not exist for these weights and
    bounds, a geometry whose model does not fit its positions) gives a
    ValueError here, before anything runs.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    validate : bool
        Validate it first; False: it is known valid (just loaded).

    Returns
    -------
    tuple
        ``build_closed_loop(scenario)``: (diagram, parts), for `simulate`'s
        ``loop`` (so that a checked run is built once).

    Raises
    ------
    ValueError
        What cannot be built, in one line.
    """
    try:
        if scenario.geometry is not None:
            from .visualization import check_geometry

            check_geometry(scenario.geometry)
        return build_closed_loop(scenario, validate=validate)
    except ValueError:
        raise
    except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as err:
        msg = (str(err).strip().splitlines() or [type(err).__name__])[0][:200]
        raise ValueError(
            f"scenario {scenario.name!r}: the closed loop cannot be built: {msg}"
        ) from None


class _RunMonitor:
    """Simulator monitor, called after every integrator step (it adds no
    stops, so it never changes the integration). It keeps the peak |value|
    of every continuous state over all steps, and stops the run cleanly
    (EventStatus.ReachedTermination) on a wall-clock limit, a plant state
    beyond MAX_MAGNITUDE or any state that is not finite, before Drake can
    abort on it."""

    def __init__(self, diagram, plant, wall_limit: float, observer=None):
        self.deadline = time.perf_counter() + wall_limit
        self.reason = None
        self.lo = self.hi = None
        self.slices = _continuous_slices(diagram)
        self.plant_slice = next(sl for sys, sl in self.slices if sys is plant)
        # an observer whose continuous state is not its estimate (held
        # noise split off, w = v + ξ(t)): its observer_state port is tracked
        self.observer = observer if getattr(observer, "noise", None) else None
        if self.observer is not None:
            self._obs_port = self.observer.get_output_port_observer_state()
        self.obs_peak = None
        self._root = self._state = self._obs_context = None

    def _attach(self, context):
        """Finds, once per root context, the objects read at every step."""
        self._root = context
        self._state = context.get_continuous_state_vector()
        if self.observer is not None:
            self._obs_context = self.observer.GetMyContextFromRoot(context)

    @property
    def peak(self):
        """(least, greatest) value of every continuous state, or None."""
        return None if self.lo is None else (self.lo, self.hi)

    def __call__(self, context):
        if self._root is not context:
            self._attach(context)
        x = self._state.CopyToVector()
        if self.lo is None:
            self.lo, self.hi = x.copy(), x.copy()
        else:
            np.minimum(self.lo, x, out=self.lo)
            np.maximum(self.hi, x, out=self.hi)
        if self.observer is not None:
            w = np.abs(self._obs_port.Eval(self._obs_context))
            if self.obs_peak is None:
                self.obs_peak = w
            else:
                np.maximum(self.obs_peak, w, out=self.obs_peak)
        # x·x is finite iff every state is (|x| ≪ 1e154 here)
        if (
            not math.isfinite(x @ x)
            or np.abs(x[self.plant_slice]).max() > MAX_MAGNITUDE
        ):
            self.reason = "state_diverged"
        elif time.perf_counter() > self.deadline:
            self.reason = "timeout"
        else:
            return EventStatus.DidNothing()
        return EventStatus.ReachedTermination(None, self.reason)


def restart_at_samples(simulator: Simulator, delta: float, T: float) -> int:
    """Advances a simulator to T, re-initialising the integrator at every sample.

    Drake's implicit integrators reuse their Jacobian (and the factored
    iteration matrix, even one built for another step size) until a Newton
    iteration fails outright. On the stiff observer a stale Jacobian still
    "converges", slowly, to Newton's tolerance (a fraction of the accuracy),
    and radau3's error estimate (Radau3 against the implicit trapezoid rule,
    both from these inexact solves) then sits just under the tolerance at
    ~5-10 µs steps, which never grow again: the step-size control keeps a
    step unless it may grow by 1.2x (IntegratorBase::CalcAdjustedStepSize).
    `IntegratorBase.Initialize()` discards the Jacobian
    (RadauIntegrator::DoInitialize) and keeps the step size, so every sample
    starts from a fresh Jacobian at the state where the input jumps
    (docs/theory.md §6). The sampled-data semantics are unchanged:
    AdvanceTo(t_k) stops before the update at t_k, which the next AdvanceTo
    performs first. A monitor's termination ends the run early.

    Parameters
    ----------
    simulator : pydrake.systems.analysis.Simulator
        The simulator, initialised, at a time on the sample grid.
    delta : float
        The controller's sample period δ [s]; the samples are t_k = kδ.
    T : float
        The final time [s].

    Returns
    -------
    int
        The number of integrator steps taken (Initialize() resets the
        integrator's own statistics, so they are summed here).
    """
    integrator = simulator.get_mutable_integrator()
    steps = 0
    k = 1
    while k * delta < T * (1.0 - 1e-12):
        status = simulator.AdvanceTo(k * delta)
        steps += integrator.get_num_steps_taken()
        if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
            return steps
        integrator.Initialize()
        k += 1
    simulator.AdvanceTo(T)
    return steps + integrator.get_num_steps_taken()


def _duration(scenario, duration):
    """The run's duration: `duration` checked, or the scenario's."""
    if duration is None:
        return scenario.duration
    T = V.positive("simulate", "duration", duration, hi=1e5)
    if T / scenario.controller.delta > V.MAX_SAMPLES:
        raise ValueError(
            f"simulate.duration = {T:g}: {T / scenario.controller.delta:.3g} "
            f"samples, must be ≤ {V.MAX_SAMPLES}"
        )
    return T


def set_initial_state(scenario, parts, context) -> None:
    """Sets the plant's X(0) and the observer's initial state in a Context.

    Parameters
    ----------
    scenario : Scenario
        Where X(0) and the observer's initial estimate come from.
    parts : dict
        The named subsystems of `build_closed_loop`.
    context : pydrake.systems.framework.Context
        The closed loop's root Context.
    """
    plant = parts["plant"]
    if hasattr(plant, "set_state"):  # its state is not X (multibody)
        plant.set_state(plant.GetMyMutableContextFromRoot(context), scenario.X0)
    else:
        plant.GetMyMutableContextFromRoot(context).SetContinuousState(scenario.X0)
    if "observer" in parts:
        obs = parts["observer"]
        obs.set_observer_state(
            obs.GetMyMutableContextFromRoot(context),
            scenario.observer.initial_state(obs.r, obs.m),
        )


def _advance(simulator, scenario, T, monitor):
    """Initialises and runs the simulator to T (restarting the integrator
    at the samples if the scenario asks): (status, integrator steps). An
    integrator that gives up, or the monitor's stop, is the status, never
    an exception."""
    status, steps = "ok", 0
    try:
        simulator.Initialize()
        if scenario.restart_integrator:
            steps = restart_at_samples(simulator, scenario.controller.delta, T)
        else:
            simulator.AdvanceTo(T)
            steps = simulator.get_integrator().get_num_steps_taken()
    except RuntimeError as err:
        msg = str(err).strip().splitlines()[0] if str(err).strip() else "RuntimeError"
        status = f"integration_failed: {msg[:200]}"
    if monitor.reason is not None:
        status = monitor.reason
    return status, steps


def _run_arguments(scenario, duration, wall_limit, validate):
    """`simulate`'s arguments checked: (the duration, the wall-clock limit)."""
    if not isinstance(scenario, Scenario):
        raise ValueError(
            f"simulate: scenario must be a Scenario, got {type(scenario).__name__}"
        )
    if validate:
        scenario.validate()
    T = _duration(scenario, duration)
    wall_limit = V.number(
        "simulate", "wall_limit", wall_limit, 0.0, math.inf, True, allow_inf=True
    )
    return T, wall_limit


def simulate(
    scenario: Scenario,
    duration: float | None = None,
    wall_limit: float = math.inf,
    meshcat=None,
    loop=None,
) -> ClosedLoopResult:
    """Builds and runs the closed loop of a scenario.

    The loggers publish at the sample instants t_i = iδ only, where the
    integrator stops for the controller update anyway, so logging never adds
    a step boundary and never changes the closed loop (finer logging would:
    Drake's integrators stop at every publish time). The peak of every state
    over all integrator steps is kept in `state_peaks`. A run that cannot
    continue stops with its reason in `status`; it never raises for it.

    Parameters
    ----------
    scenario : Scenario
        What to run.
    duration : float or None
        How long to simulate [s]; None: ``scenario.duration``.
    wall_limit : float
        Wall-clock limit [s]; past it the run stops with status 'timeout'.
    meshcat : pydrake.geometry.Meshcat or None
        Draw the loop live in this Meshcat (see `build_closed_loop`; set
        ``simulator.target_realtime_rate`` to watch it).
    loop : tuple or None
        (diagram, parts) that ``build_closed_loop(scenario)`` returned for
        this scenario (valid, as built), simulated in a new Context instead
        of building it again; None: built here (with `meshcat`).

    Returns
    -------
    ClosedLoopResult
        The trajectories, the controller's diagnostics and the status.

    Raises
    ------
    ValueError
        Bad arguments, before anything is built.
    """
    T, wall_limit = _run_arguments(scenario, duration, wall_limit, loop is None)
    if loop is None:
        loop = build_closed_loop(scenario, 1, meshcat=meshcat, validate=False)
    diagram, parts = loop
    simulator = Simulator(diagram)
    ApplySimulatorConfig(simulator_config(scenario), simulator)
    context = simulator.get_mutable_context()
    set_initial_state(scenario, parts, context)
    plant, ctrl = parts["plant"], parts["controller"]
    monitor = _RunMonitor(diagram, plant, wall_limit, parts.get("observer"))
    simulator.set_monitor(monitor)
    t0 = time.perf_counter()
    status, steps = _advance(simulator, scenario, T, monitor)
    wall = time.perf_counter() - t0
    log = parts["state_logger"].FindLog(context)
    Xhat = obs_state = None
    if "observer" in parts:
        Xhat = parts["estimate_logger"].FindLog(context).data().T
        obs_state = parts["observer_state_logger"].FindLog(context).data().T
    recs = ctrl.solve_log(context)
    return ClosedLoopResult(
        scenario=scenario,
        t=log.sample_times(),
        X=log.data().T,
        Xhat=Xhat,
        observer_state=obs_state,
        t_samples=np.array([r.t for r in recs]),
        u_samples=np.array([r.u for r in recs]).reshape(len(recs), -1),
        x_samples=np.array([r.x for r in recs]).reshape(len(recs), -1),
        diagnostics=np.array([r.diagnostics for r in recs]),
        solve_wall_s=np.array([r.wall_s for r in recs]),
        sim_wall_s=wall,
        status=status,
        state_peaks=_peaks(parts, monitor),
        integrator_steps=int(steps),
    )


def _peaks(parts, monitor) -> dict:
    """{'plant': peak |X| per state, 'observer': peak per raw estimate}
    over every integrator step (observer states in the estimate's own
    coordinates, whatever coordinates the observer integrates in), from the
    monitor's (least, greatest) value of every continuous state."""
    peak = monitor.peak
    if peak is None:
        return {}
    lo, hi = peak
    out = {}
    for sys, sl in monitor.slices:
        a, b = lo[sl], hi[sl]
        if sys is parts["plant"]:
            out["plant"] = np.maximum(np.abs(a), np.abs(b)).tolist()
        elif sys is parts.get("observer"):
            if monitor.observer is not None:
                out["observer"] = monitor.obs_peak.tolist()
            else:
                out["observer"] = parts["observer"].raw_peak(a, b).tolist()
    return out


def _continuous_slices(diagram) -> list:
    """(subsystem, its slice of the diagram's continuous state) for every
    subsystem with continuous state: the diagram's state is the
    concatenation of theirs, in the order of the diagram's systems."""
    out, offset = [], 0
    for sys in diagram.GetSystems():
        k = sys.num_continuous_states()
        if k:
            out.append((sys, slice(offset, offset + k)))
            offset += k
    return out
