"""The plants a scenario runs, as a tagged union of configs: `FlexibleJoint`
(``!FlexibleJoint``), `TwoLink` (``!TwoLink``), `UserSystem`
(``!UserSystem``) and `Multibody` (``!Multibody``). Each one builds its
Drake system (`make_plant`) and its `SystemModel` (`make_model`), says
which of the scenario's options apply to it, and how it is drawn; the
scenario, the diagrams and the studies ask it instead of branching on its
kind. A new kind of plant is one more class here and one more member of
`PlantConfig`.

In YAML the tag chooses the member::

    plant: !UserSystem
      module: my_system.py     # or package.module
      function: make_model
      parameters: {k: 2.0}     # keyword arguments of make_model
    model: !UserSystem         # optional: the controller's and observer's
      module: my_system.py     # model, where it is not the plant
      function: make_model
"""

import dataclasses

from .. import validation as V
from ..models.flexible_joint import ManipulatorParams
from ..models.two_link import TwoLinkParams

DYNAMICS = ("symbolic", "symbolic_raw", "python")


def _params(obj, cls):
    """The physical parameters of a config that extends `cls`, as a `cls`."""
    return cls(**{f.name: getattr(obj, f.name) for f in dataclasses.fields(cls)})


def _scaled(obj, cls, factors: dict):
    """A copy of `obj` with each parameter in `factors` multiplied by it."""
    values = {f.name: getattr(obj, f.name) for f in dataclasses.fields(cls)}
    return type(obj)(**{k: v * factors.get(k, 1.0) for k, v in values.items()})


class _Plant:
    """The interface of every plant config (the members of `PlantConfig`):
    a subclass sets `dynamics_choices` and `disturbance_input` and
    implements the methods below."""

    dynamics_choices: tuple = ("symbolic",)
    """The `Scenario.dynamics` it runs with."""
    disturbance_input: bool = False
    """Whether it takes the disturbance torque (`UncertaintyConfig`)."""

    @property
    def label(self) -> str:
        """How messages name the plant: its tag's name."""
        return type(self).__name__

    @property
    def spec(self) -> str | None:
        """The user code it loads, as 'module:function'; None for the
        package's own plants."""
        return None

    def make_model(self, base_dir=None):
        """Its `SystemModel`.

        Parameters
        ----------
        base_dir : str or pathlib.Path or None
            Where a relative user module is found (None: the working folder).

        Returns
        -------
        SystemModel
            The model (cached per parameter set).
        """
        raise NotImplementedError

    def make_plant(self, dynamics: str = "symbolic"):
        """Its Drake system, not yet in any diagram.

        Parameters
        ----------
        dynamics : str
            `Scenario.dynamics` (one of `dynamics_choices`).

        Returns
        -------
        pydrake.systems.framework.System
            Ports ``u``, ``y`` and ``state`` (and ``disturbance`` where
            `disturbance_input`).
        """
        return self.make_model().plant("plant")

    def drawing(self):
        """How Meshcat and animation.html draw it.

        Returns
        -------
        object or None
            A drawing (`visualization.FlexibleJointDrawing`, ...); None:
            the plant is drawn from the scenario's `geometry`, if any.
        """
        return None

    def parameters_to_scale(self) -> dict[str, float]:
        """The parameters a model-mismatch study scales.

        Returns
        -------
        dict of str to float
            Name → value.
        """
        return {}

    def scaled(self, factors: dict):
        """A copy with some parameters multiplied.

        Parameters
        ----------
        factors : dict of str to float
            Name → factor (a parameter not named keeps its value).

        Returns
        -------
        PlantConfig
            The copy.
        """
        raise NotImplementedError


class _Physical(_Plant):
    """A plant of the package: its physical parameters are its fields (those
    of `PARAMS`), its model and its drawing the package's for them."""

    PARAMS: type = ManipulatorParams
    """The parameters' dataclass, which the config extends."""

    def _model_function(self):
        raise NotImplementedError

    def _drawing_class(self):
        raise NotImplementedError

    def validate(self, owner: str | None = None) -> None:
        """Every parameter in its range (`PARAMS.validate`).

        Parameters
        ----------
        owner : str or None
            How the error names the config (None: its class).
        """
        try:
            self.PARAMS.validate(self)
        except ValueError as err:
            name = owner or type(self).__name__
            raise ValueError(str(err).replace(self.PARAMS.__name__, name)) from None

    def params(self):
        """Its parameters, as the models take them.

        Returns
        -------
        ManipulatorParams or TwoLinkParams
            A copy, of `PARAMS`.
        """
        return _params(self, self.PARAMS)

    def make_model(self, base_dir=None):
        """Its `SystemModel` (`flexible_joint_model`, `two_link_model`).

        Parameters
        ----------
        base_dir : str or pathlib.Path or None
            Unused (the model is the package's).

        Returns
        -------
        SystemModel
            The model at these parameters.
        """
        return self._model_function()(self.params())

    def drawing(self):
        """How Meshcat and animation.html draw it.

        Returns
        -------
        visualization.FlexibleJointDrawing or visualization.TwoLinkDrawing
            The package's SDF model of it.
        """
        return self._drawing_class()(self.params())

    def parameters_to_scale(self) -> dict[str, float]:
        """The parameters a model-mismatch study scales.

        Returns
        -------
        dict of str to float
            Every physical parameter.
        """
        return dataclasses.asdict(self.params())

    def scaled(self, factors: dict):
        """A copy with some parameters multiplied.

        Parameters
        ----------
        factors : dict of str to float
            Name → factor (a parameter not named keeps its value).

        Returns
        -------
        PlantConfig
            The copy, of this one's kind.
        """
        return _scaled(self, self.PARAMS, factors)


@dataclasses.dataclass
class _Manipulator(_Physical, ManipulatorParams):
    """What `FlexibleJoint` and `Multibody` share: the manipulator's
    parameters (Table 3.1), its model, its drawing."""

    PARAMS = ManipulatorParams
    dynamics_choices = DYNAMICS
    disturbance_input = True

    def _model_function(self):
        from ..models.flexible_joint import flexible_joint_model

        return flexible_joint_model

    def _drawing_class(self):
        from .visualization import FlexibleJointDrawing

        return FlexibleJointDrawing

    def make_plant(self, dynamics: str = "symbolic"):
        """Its Drake system: the closed-form equations in Drake symbolic
        form, or the Python LeafSystem for ``python``.

        Parameters
        ----------
        dynamics : str
            `Scenario.dynamics`.

        Returns
        -------
        pydrake.systems.framework.System
            Ports ``u``, ``disturbance``, ``y`` and ``state``.
        """
        from ..models.flexible_joint import (
            FlexibleJointManipulator,
            SymbolicFlexibleJointManipulator,
        )

        if dynamics == "python":
            plant = FlexibleJointManipulator(self.params())
        else:
            plant = SymbolicFlexibleJointManipulator(self.params())
        plant.set_name("manipulator")
        return plant


@dataclasses.dataclass
class FlexibleJoint(_Manipulator):
    """``!FlexibleJoint``: the single-link flexible-joint manipulator of
    docs/theory.md §1, its parameters those of Table 3.1. It runs as the
    same equations in Drake symbolic form (dynamics ``symbolic``,
    ``symbolic_raw``) or as a Python LeafSystem (``python``), and takes a
    disturbance torque."""


@dataclasses.dataclass
class Multibody(_Manipulator):
    """``!Multibody``: the same manipulator simulated as Drake's
    MultibodyPlant of the package's SDF model
    (`models.multibody.MultibodyFlexibleJointManipulator`), an independent
    evaluation of its dynamics. Its model, for the controller and the
    observer where no `model` is given, is the closed-form one."""

    def make_plant(self, dynamics: str = "symbolic"):
        """Its Drake system: the MultibodyPlant, whatever `dynamics` says
        (which then chooses the observer's evaluation only).

        Parameters
        ----------
        dynamics : str
            `Scenario.dynamics`.

        Returns
        -------
        models.multibody.MultibodyFlexibleJointManipulator
            Ports ``u``, ``disturbance``, ``y`` and ``state``.
        """
        from ..models.multibody import MultibodyFlexibleJointManipulator

        plant = MultibodyFlexibleJointManipulator(self.params())
        plant.set_name("manipulator")
        return plant


@dataclasses.dataclass
class TwoLink(_Physical, TwoLinkParams):
    """``!TwoLink``: the two-link flexible-joint arm of docs/theory.md §9
    (m = 2), its parameters those of `TwoLinkParams`, run through the
    model interface as its generated Drake system."""

    PARAMS = TwoLinkParams

    def _model_function(self):
        from ..models.two_link import two_link_model

        return two_link_model

    def _drawing_class(self):
        from .visualization import TwoLinkDrawing

        return TwoLinkDrawing


@dataclasses.dataclass
class UserSystem(_Plant):
    """``!UserSystem``: a model of the class written by a user, as a
    function that returns a `SystemModel` (docs/guide/own_system.md). The
    controller's and observer's defaults follow its size; output feedback
    needs its states ordered (z1, z2, x1, …, x_r) with y = x1
    (`SystemModel.normal_form`). It runs as its model's generated Drake
    system."""

    module: str = ""
    """'package.module', or 'path/to/file.py': relative to the scenario
    file's folder (to the working folder in a ``--set``)."""
    function: str = ""
    """The module's function that returns the `SystemModel`."""
    parameters: dict[str, float] = dataclasses.field(default_factory=dict)
    """Keyword arguments of `function` (numbers), e.g. the model's
    physical parameters: what a model-mismatch study scales."""

    @property
    def label(self) -> str:
        """How messages name the plant: its 'module:function'."""
        return self.spec

    @property
    def spec(self) -> str:
        """The user code it loads, as 'module:function'."""
        return f"{self.module}:{self.function}"

    def validate(self, owner: str | None = None) -> None:
        """Module and function given, every parameter a finite number.

        Parameters
        ----------
        owner : str or None
            How the error names the config (None: its class).
        """
        owner = owner or type(self).__name__
        V.text(owner, "module", self.module, max_len=500)
        V.text(owner, "function", self.function, max_len=200)
        if ":" in self.module or not self.function.isidentifier():
            raise ValueError(
                f"{owner} = {{module: {self.module!r}, function: "
                f"{self.function!r}}}: module must be 'package.module' or "
                "'path/to/file.py' and function a Python name"
            )
        if not isinstance(self.parameters, dict):
            raise ValueError(
                f"{owner}.parameters = {V.show(self.parameters)}: must be a mapping"
            )
        for k, v in self.parameters.items():
            if not isinstance(k, str) or not k.isidentifier():
                raise ValueError(
                    f"{owner}.parameters: key {V.show(k)} must be a Python name"
                )
            self.parameters[k] = V.number(f"{owner}.parameters", k, v)

    def make_model(self, base_dir=None):
        """The `SystemModel` its function returns for its parameters.

        Parameters
        ----------
        base_dir : str or pathlib.Path or None
            Where a relative 'file.py' is found (None: the working folder).

        Returns
        -------
        SystemModel
            The model (cached per process).
        """
        from .registry import resolve_system

        return resolve_system(self.spec, base_dir, parameters=self.parameters)

    def parameters_to_scale(self) -> dict[str, float]:
        """The parameters a model-mismatch study scales.

        Returns
        -------
        dict of str to float
            `parameters`.
        """
        return dict(self.parameters)

    def scaled(self, factors: dict):
        """A copy with some parameters multiplied.

        Parameters
        ----------
        factors : dict of str to float
            Name → factor.

        Returns
        -------
        UserSystem
            The copy.
        """
        p = {k: v * factors.get(k, 1.0) for k, v in self.parameters.items()}
        return dataclasses.replace(self, parameters=p)


PlantConfig = FlexibleJoint | TwoLink | UserSystem | Multibody
"""The union `Scenario.plant` and `Scenario.model` hold (in YAML: the tags
!FlexibleJoint, !TwoLink, !UserSystem, !Multibody)."""

PLANT_TYPES = (FlexibleJoint, TwoLink, UserSystem, Multibody)
TAGS = {f"!{cls.__name__}": cls for cls in PLANT_TYPES}


def check_plant(owner: str, value, optional: bool = False) -> None:
    """`value` is one of the plant configs (or None where `optional`), and
    valid; a ValueError naming `owner` and the tags allowed."""
    if value is None and optional:
        return
    if type(value) not in PLANT_TYPES:
        raise ValueError(
            f"{owner} = {V.show(value)}: must be one of {', '.join(TAGS)}"
            + (" or null" if optional else "")
        )
    value.validate(owner)


def flow_yaml(config) -> str:
    """A plant config as one line of YAML with its tag, as an override's
    value (``model=!FlexibleJoint {J_l: 1.1, ...}``): every parameter's
    repr, so that it loads back to the same floats."""

    def flow(v):
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k}: {flow(x)}" for k, x in v.items()) + "}"
        if isinstance(v, str):
            return repr(v)
        return repr(float(v))

    fields = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    return f"!{type(config).__name__} {flow(fields)}"


def sets_plant(override) -> bool:
    """Whether a 'key=value' override sets the plant or the model (or a
    field of either): what may load user code."""
    key = str(override).split("=", 1)[0].strip()
    return key.split(".")[0] in ("plant", "model")


def plant_shorthand(value):
    """'file.py:function' or 'package.module:function' as a `plant` or
    `model` value: the `UserSystem` it names."""
    if isinstance(value, str) and value.count(":") == 1:
        module, function = value.split(":")
        return {"_tag": "!UserSystem", "module": module, "function": function}
    return value
