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
from ..models.flexible_joint import ManipulatorParams
from .config import FaultConfig, GeometryConfig, UncertaintyConfig

DYNAMICS = ("symbolic", "symbolic_raw", "python")
PLANT_MODELS = ("closed_form", "multibody")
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
    system: str = "flexible_joint"
    """The system: 'flexible_joint' (the manipulator of docs/theory.md §1,
    with `plant` and `model` parameters), 'two_link' (the two-link arm of
    docs/theory.md §9, m = 2), or a user's model as
    'package.module:function' or 'path/to/file.py:function' (relative to
    the scenario file's folder only; to the working folder in a `--set`),
    the function returning a `SystemModel`. For a user
    model the controller's and observer's defaults follow its size (Q = I_n,
    R = I_m, no state bounds, the QIH ellipsoid as terminal set, a zero
    initial estimate) and output feedback needs its states ordered
    (z1, z2, x1, …, x_r) with y = x1 (`SystemModel.normal_form`)."""
    plant_system: str | None = None
    """Model mismatch for a user's system: the true plant as another
    'package.module:function' or 'path/to/file.py:function' returning a
    `SystemModel` of the same numbers of states, inputs and outputs; the
    controller and the observer keep `system`. None: the plant is `system`.
    (The manipulator's mismatch is `plant` beside `model`.)"""
    plant: ManipulatorParams = dataclasses.field(default_factory=ManipulatorParams)
    """True plant parameters (Table 3.1)."""
    model: ManipulatorParams | None = None
    """Parameters the controller and observer are built from (None: = plant)."""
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
    coordinates) or 'python' (LeafSystems, raw coordinates)."""
    plant_model: str = "closed_form"
    """The true plant: 'closed_form' (the equations of docs/theory.md §1, as
    `dynamics` says) or 'multibody' (Drake's MultibodyPlant of the package's
    SDF model, `models.multibody.MultibodyFlexibleJointManipulator`; the
    controller and observer keep their model)."""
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
        V.text(o, "system", self.system, max_len=500)
        model = self.system_model()
        if model is None:
            if self.plant_system is not None:
                raise ValueError(
                    f"{o}.plant_system = {self.plant_system!r}: applies to a user's "
                    "system; the manipulator's model mismatch is `plant` beside "
                    "`model`"
                )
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
        self._validate_geometry(o, model, n)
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
        if noise.noise_std > 0 and duration / noise.noise_period > V.MAX_NOISE_SAMPLES:
            raise ValueError(
                f"{o}.duration / uncertainty.noise_period = "
                f"{duration / noise.noise_period:.3g} noise samples: must be "
                f"≤ {V.MAX_NOISE_SAMPLES}"
            )

    def _validate_geometry(self, o, model, n) -> None:
        """A geometry is a user system's, and fits its n states."""
        if self.geometry is None:
            return
        if model is None or self.system == "two_link":
            raise ValueError(
                f"{o}.geometry: system {self.system!r} brings its own geometry; "
                "a geometry is for a user system"
            )
        if not isinstance(self.geometry, GeometryConfig):
            raise ValueError(
                f"{o}.geometry = {V.show(self.geometry)}: must be GeometryConfig or null"
            )
        self.geometry.validate(n)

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
                f"system {self.system!r} (model mismatch: give the true plant as "
                "another system in plant_system)"
            )
        if self.plant_system is not None:
            V.text(o, "plant_system", self.plant_system, max_len=500)
            model, plant = self.system_model(), self.plant_system_model()
            for what, a, b in (
                ("states", model.n, plant.n),
                ("inputs", model.m, plant.m),
                ("outputs", model.p, plant.p),
            ):
                if a != b:
                    raise ValueError(
                        f"{o}.plant_system = {self.plant_system!r}: has {b} {what}, "
                        f"system {self.system!r} has {a}; the plant must have the "
                        "model's states, inputs and outputs"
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
        """The `SystemModel` of a user system.

        Returns
        -------
        SystemModel or None
            The model `system` names; None for 'flexible_joint'.
        """
        if self.system == "flexible_joint":
            return None
        from .registry import resolve_system

        return resolve_system(self.system)

    def plant_system_model(self):
        """The `SystemModel` of the true plant.

        Returns
        -------
        SystemModel or None
            `plant_system`'s model if set, else `system_model()`'s (None for
            'flexible_joint').
        """
        if self.plant_system is None:
            return self.system_model()
        from .registry import resolve_system

        return resolve_system(self.plant_system, what="Scenario.plant_system")

    def user_systems(self) -> list:
        """The user systems a run of this scenario loads.

        Returns
        -------
        list of str
            The specs of `system` and `plant_system` that name user code.
        """
        out = [] if self.system == "flexible_joint" else [self.system]
        if self.plant_system is not None:
            out.append(self.plant_system)
        return out

    @property
    def model_params(self) -> ManipulatorParams:
        return self.plant if self.model is None else self.model
