"""drake_ofnmpc: output-feedback NMPC with extended high-gain observers, on Drake."""

try:
    from importlib.metadata import version as _version

    __version__ = _version("drake_ofnmpc")
except Exception:  # pragma: no cover - not installed
    __version__ = "0.0.0+unknown"

from .control.controller import DIAGNOSTICS, SAMPLE_STATUS, NmpcController
from .control.nlp import NlpOcpSolver
from .control.ocp import OcpDescription, OcpResult, SolveStatus
from .control.sqp import RtiSolver, SqpSolver
from .control.terminal import TerminalIngredients, compute_terminal_ingredients
from .control.transcription import MultipleShootingOCP, TerminalSet
from .estimation.observer import (
    ExtendedHighGainObserver,
    NormalForm,
    SymbolicExtendedHighGainObserver,
    designed_eigenvalues,
    manipulator_normal_form,
    time_scale_separation,
)
from .models.flexible_joint import (
    STATE_NAMES,
    FlexibleJointManipulator,
    FlexibleJointManipulator_,
    ManipulatorParams,
    ManipulatorState,
    SymbolicFlexibleJointManipulator,
    manipulator_dynamics,
)
from .models.interface import PredictionModel, SystemModel
from .systems.diagrams import (
    ClosedLoopResult,
    add_closed_loop,
    add_output_feedback,
    build_closed_loop,
    make_controller,
    restart_at_samples,
    simulate,
)
from .systems.scenario import (
    BUILTIN_SCENARIOS,
    ControllerConfig,
    ObserverConfig,
    Scenario,
    load_scenario,
    save_scenario,
)

__all__ = [
    "BUILTIN_SCENARIOS",
    "ClosedLoopResult",
    "ControllerConfig",
    "DIAGNOSTICS",
    "SAMPLE_STATUS",
    "ExtendedHighGainObserver",
    "FlexibleJointManipulator",
    "FlexibleJointManipulator_",
    "ManipulatorParams",
    "ManipulatorState",
    "MultipleShootingOCP",
    "NmpcController",
    "NormalForm",
    "ObserverConfig",
    "PredictionModel",
    "STATE_NAMES",
    "SymbolicExtendedHighGainObserver",
    "SymbolicFlexibleJointManipulator",
    "add_closed_loop",
    "add_output_feedback",
    "restart_at_samples",
    "Scenario",
    "SqpSolver",
    "RtiSolver",
    "NlpOcpSolver",
    "OcpDescription",
    "OcpResult",
    "SolveStatus",
    "SystemModel",
    "TerminalIngredients",
    "TerminalSet",
    "build_closed_loop",
    "compute_terminal_ingredients",
    "designed_eigenvalues",
    "load_scenario",
    "make_controller",
    "manipulator_dynamics",
    "manipulator_normal_form",
    "save_scenario",
    "simulate",
    "time_scale_separation",
]
