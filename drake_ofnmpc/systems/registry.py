"""The registry: a user's system resolved from its 'module:function' spec
(`resolve_system`, cached per process), the default scenario of a plant
that has no built-in one, and the built-in scenarios
shipped as YAML files in drake_ofnmpc/scenarios/ (`BUILTIN_SCENARIOS`)."""

import contextlib
import functools
import sys
import typing
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from .. import validation as V
from ..control.config import (  # noqa: F401 - part of the scenario schema
    MODES,
    SOLVERS,
    TERMINAL_SETS,
    ControllerConfig,
    SolverOption,
)
from .schema import Scenario

_SYSTEMS: dict = {}


def resolve_system(
    spec: str, base_dir=None, what: str = "Scenario.plant", parameters=None
):
    """The SystemModel named by 'package.module:function' or
    'path/to/file.py:function' (a relative path is taken from base_dir, else
    the current folder), the function called with `parameters` as keyword
    arguments; cached per process. ValueError naming the problem."""
    import importlib
    import importlib.util

    from ..models.interface import SystemModel

    o = what
    if not isinstance(spec, str) or spec.count(":") != 1:
        raise ValueError(
            f"{o} = {V.show(spec)}: must be 'package.module:function' or "
            "'file.py:function'"
        )
    parameters = dict(parameters or {})
    key = (spec, str(base_dir), tuple(sorted(parameters.items())))
    if key in _SYSTEMS:
        return _SYSTEMS[key]
    mod_name, fn_name = spec.split(":")
    try:
        if mod_name.endswith(".py"):
            path = Path(mod_name)
            if not path.is_absolute():  # the scenario file's folder only
                path = (Path(base_dir) if base_dir else Path.cwd()) / path
            if not path.is_file():
                raise ValueError(f"{o} = {V.show(spec)}: no file {path}")
            ms = importlib.util.spec_from_file_location(
                f"_ofnmpc_user_{path.stem}", path
            )
            module = importlib.util.module_from_spec(ms)
            # as `python file.py` would: the file's folder first on the
            # path while it runs, so that it imports the modules beside it
            sys.path.insert(0, str(path.parent))
            try:
                ms.loader.exec_module(module)
            finally:
                with contextlib.suppress(ValueError):
                    sys.path.remove(str(path.parent))
        else:
            module = importlib.import_module(mod_name)
    except ValueError:
        raise
    except BaseException as err:  # SystemExit, KeyboardInterrupt included
        msg = str(err).splitlines()[0][:200] if str(err) else type(err).__name__
        if isinstance(err, (SystemExit, KeyboardInterrupt)):
            msg = f"it raised {type(err).__name__}({str(err)[:100]})"
        raise ValueError(
            f"{o} = {V.show(spec)}: cannot import {mod_name!r} ({msg})"
        ) from None
    fn = getattr(module, fn_name, None)
    if not callable(fn):
        raise ValueError(
            f"{o} = {V.show(spec)}: {mod_name!r} has no function {fn_name!r}"
        )
    try:
        model = fn(**parameters)
    except ValueError:
        raise
    except BaseException as err:  # SystemExit, KeyboardInterrupt included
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


def _simulator(scheme: str, accuracy: float) -> SimulatorConfig:
    """Error-controlled integration at `accuracy`, steps ≤ δ = 0.01 s, as
    fast as possible, publishing only at the controller's samples."""
    sim = SimulatorConfig()
    sim.integration_scheme = scheme
    sim.accuracy = accuracy
    sim.max_step_size = 0.01
    sim.use_error_control = True
    sim.target_realtime_rate = 0.0
    sim.publish_every_time_step = False
    return sim


def user_system_scenario(plant) -> Scenario:
    """Defaults for a plant (a `plants.PlantConfig`, a user's system
    foremost), sized by its model: Q = I_n, R = I_m, no state bounds, the
    QIH ellipsoid with its penalty, X0 = 0, radau3 at 1e-6 (the observer is
    stiff), 5 s."""
    model = plant.make_model()
    sim = _simulator("radau3", 1e-6)
    return Scenario(
        name=model.name,
        plant=plant,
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


def builtin_scenario_text(name: str) -> str:
    """The YAML file of the built-in scenario `name`, as shipped in the
    package (drake_ofnmpc/scenarios/<name>.yaml): every field written out,
    with a comment saying where its values come from."""
    if name not in BUILTIN_NAMES:
        raise ValueError(
            f"scenario {V.show(name)}: not a built-in name ({', '.join(BUILTIN_NAMES)})"
        )
    return builtin_text(name)


@functools.cache
def builtin_text(name: str) -> str:
    from importlib import resources

    return (
        resources.files("drake_ofnmpc")
        .joinpath("scenarios", f"{name}.yaml")
        .read_text(encoding="utf-8")
    )


def _builtin(name: str) -> Scenario:
    """A fresh Scenario of the built-in `name`, from its packaged file."""
    scenario = yaml_load_typed(schema=Scenario, data=builtin_text(name))
    scenario.validate()
    return scenario


BUILTIN_NAMES = (
    "state_feedback",
    "output_feedback",
    "encoder_noise",
    "two_link",
    "two_link_output_feedback",
)
"""The built-in scenarios, each a YAML file in drake_ofnmpc/scenarios/:
state_feedback (chapter 3.6, Tables 3.1-3.2), output_feedback (chapter
4.5, Table 4.1), encoder_noise (output_feedback read by a 10 kHz encoder),
two_link and two_link_output_feedback (the two-link arm, docs/theory.md §9)."""

BUILTIN_SCENARIOS: dict[str, typing.Callable[[], Scenario]] = {
    name: functools.partial(_builtin, name) for name in BUILTIN_NAMES
}
"""name -> a function that returns a fresh Scenario of that built-in."""
