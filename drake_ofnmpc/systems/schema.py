"""The scenario's schema: `Scenario`, the typed configuration of one
closed-loop run (docs/theory.md §5, Tables 3.1, 3.2, 4.1), and its
validation. Its YAML I/O and loading are in `scenario.py`, the built-in
systems and scenarios in `registry.py`."""

import dataclasses

from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from .. import validation as V
from ..control.config import (  # noqa: F401 - part of the scenario schema
    MODES,
    SOLVERS,
    TERMINAL_SETS,
    ControllerConfig,
    SolverOption,
)
from ..estimation.config import ObserverConfig
from .config import FaultConfig, GeometryConfig, UncertaintyConfig
from .plants import DYNAMICS, FlexibleJoint, PlantConfig, check_plant

INTEGRATION_SCHEMES = tuple(GetIntegrationSchemes())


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
class Scenario:
    """One closed-loop experiment."""

    name: str = "state_feedback"
    """Label used in reports and file names."""
    plant: PlantConfig = dataclasses.field(default_factory=FlexibleJoint)
    """The true plant, a tagged union (`systems.plants`): ``!FlexibleJoint``
    (the manipulator of docs/theory.md §1, Table 3.1), ``!TwoLink`` (the
    two-link arm of docs/theory.md §9, m = 2), ``!UserSystem`` (a user's
    model: ``module``, ``function``, ``parameters``) or ``!Multibody``
    (the manipulator as Drake's MultibodyPlant)."""
    model: PlantConfig | None = None
    """What the controller and the observer are built from, where it is
    not the plant (model mismatch, for any plant): a config of the same
    union with the plant's numbers of states, inputs and outputs. None:
    the plant's own model."""
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    """The NMPC controller's settings (docs/theory.md §2, §3)."""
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
    ~50 ms, and the region-of-attraction grid's wall time grows with them
    (`simulate`; measured by benchmarks/roa_walltime.py, with and without
    the restart, in docs/benchmarks/roa_walltime.md)."""
    dynamics: str = "symbolic"
    """How plant and observer are evaluated: 'symbolic' (the same equations
    as Drake symbolic expressions, run in C++; the observer's peaking states
    in asinh coordinates), 'symbolic_raw' (the same without the change of
    coordinates) or 'python' (LeafSystems, raw coordinates). The two last
    are the manipulator's only (``!FlexibleJoint``, ``!Multibody``)."""
    uncertainty: UncertaintyConfig = dataclasses.field(
        default_factory=UncertaintyConfig
    )
    """Disturbance torque and measurement noise (none by default)."""
    faults: FaultConfig = dataclasses.field(default_factory=FaultConfig)
    """Injected faults (none by default)."""
    geometry: GeometryConfig | None = None
    """How a user system is drawn (Meshcat, animation.html); null: it is
    not drawn. The built-in systems bring their own."""

    def validate(self) -> None:
        """Every field, and the resources the run will take (docs/limits.md);
        raises a ValueError naming the first problem."""
        o = "Scenario"
        V.text(o, "name", self.name)
        check_plant(f"{o}.plant", self.plant)
        check_plant(f"{o}.model", self.model, optional=True)
        model = self.system_model()
        self._validate_plant(o, model)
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
            nf = model.normal_form()
            if model.p != nf.m:
                raise ValueError(
                    f"{o}.observer: needs {nf.m} outputs (y = x_1), the model "
                    f"has {model.p}"
                )
            self.observer.validate(r=nf.r, m=nf.m)
        V.vector(o, "X0", self.X0, n)
        self._validate_geometry(o, n)
        self.uncertainty.validate()
        self.faults.validate()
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
        if noise.noise_std > 0 and duration / noise.noise_period > V.MAX_NOISE_SAMPLES:
            raise ValueError(
                f"{o}.duration / uncertainty.noise_period = "
                f"{duration / noise.noise_period:.3g} noise samples: must be "
                f"≤ {V.MAX_NOISE_SAMPLES}"
            )

    def _validate_geometry(self, o, n) -> None:
        """A geometry is a user system's, and fits its n states."""
        if self.geometry is None:
            return
        if self.plant.drawing() is not None:
            raise ValueError(
                f"{o}.geometry: plant {self.plant.label} brings its own geometry; "
                "a geometry is for a user system"
            )
        if not isinstance(self.geometry, GeometryConfig):
            raise ValueError(
                f"{o}.geometry = {V.show(self.geometry)}: must be GeometryConfig or null"
            )
        self.geometry.validate(n)

    def _validate_plant(self, o, model) -> None:
        """The model fits the plant, and the options the plant does not
        take are refused."""
        if self.model is not None:
            plant = self.plant_system_model()
            for what, a, b in (
                ("states", model.n, plant.n),
                ("inputs", model.m, plant.m),
                ("outputs", model.p, plant.p),
            ):
                if a != b:
                    raise ValueError(
                        f"{o}.model = {self.model.label}: has {a} {what}, the plant "
                        f"{self.plant.label} has {b}; the model must have the "
                        "plant's states, inputs and outputs"
                    )
        V.choice(o, "dynamics", self.dynamics, DYNAMICS)
        for cfg in (self.plant, self.model or self.plant):
            if self.dynamics not in cfg.dynamics_choices:
                raise ValueError(
                    f"{o}.dynamics = {self.dynamics!r}: {cfg.label} runs as "
                    f"its generated Drake system (dynamics "
                    f"{' or '.join(cfg.dynamics_choices)})"
                )
        u = self.uncertainty
        if (u.disturbance_offset or u.disturbance_amplitude) and not (
            self.plant.disturbance_input
        ):
            raise ValueError(
                f"{o}.uncertainty.disturbance_*: plant {self.plant.label} has no "
                "disturbance input"
            )

    def system_model(self):
        """The `SystemModel` the controller and the observer are built from.

        Returns
        -------
        SystemModel
            `model`'s if set, else the plant's.
        """
        return self.nominal.make_model()

    def plant_system_model(self):
        """The `SystemModel` of the true plant.

        Returns
        -------
        SystemModel
            `plant`'s model.
        """
        return self.plant.make_model()

    def user_systems(self) -> list:
        """The user systems a run of this scenario loads.

        Returns
        -------
        list of str
            The 'module:function' specs of `plant` and `model` that name
            user code.
        """
        specs = [c.spec for c in (self.plant, self.model) if c is not None]
        return list(dict.fromkeys(s for s in specs if s))

    def drawing(self):
        """How Meshcat and animation.html draw the plant.

        Returns
        -------
        object or None
            The plant's own drawing, or its `geometry`'s
            (`visualization.GeometryDrawing`); None if it cannot be drawn.
        """
        if self.geometry is not None:
            from .visualization import GeometryDrawing

            return GeometryDrawing(self.geometry)
        return self.plant.drawing()

    @property
    def nominal(self):
        """The config the controller and the observer are built from:
        `model`, else `plant`."""
        return self.plant if self.model is None else self.model
