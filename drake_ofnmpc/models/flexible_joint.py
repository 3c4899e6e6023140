"""Single-link flexible-joint manipulator (thesis eqs 3.3-3.8, Table 3.1).

    J_l θl'' + M g l sin θl + k (θl − θr) = 0
    J_r θr'' − k (θl − θr) = u + d

In normal form, with the state X = (z1, z2, x1, x2) = (θl, θl', θr, θr'):

    z1' = z2
    z2' = −(Mgl/J_l) sin z1 − (k/J_l)(z1 − x1)
    x1' = x2
    x2' =  (k/J_r)(z1 − x1) + u/J_r
    y   = x1

`manipulator_dynamics` is the one implementation of these equations: the
plant system, the NMPC's prediction model and the observer all call it,
and `flexible_joint_model` derives the Jacobians and the fast batch
functions from it (docs/theory.md §1).
The additive torque disturbance d enters only the true plant (robustness
studies); the prediction model sees d = 0.
"""

import dataclasses
import math

import numpy as np
from pydrake.symbolic import Expression, Variable
from pydrake.systems.framework import (
    BasicVector_,
    ContinuousStateIndex,
    Diagram,
    DiagramBuilder,
    LeafSystem_,
)
from pydrake.systems.primitives import MatrixGain, Multiplexer, SymbolicVectorSystem
from pydrake.systems.scalar_conversion import TemplateSystem

try:  # pydrake >= 1.0 provides namedview here
    from pydrake.common.containers import namedview
except ImportError:  # pragma: no cover
    from pydrake.systems.framework import namedview  # type: ignore

STATE_NAMES = ("z1", "z2", "x1", "x2")
"""State order used everywhere in the project (docs/theory.md §1)."""

ManipulatorState = namedview("ManipulatorState", list(STATE_NAMES))
ManipulatorState.__doc__ = """A named view of the manipulator's state X =
(z1, z2, x1, x2): ``ManipulatorState(x).z1`` reads and writes x[0], etc.
(pydrake's namedview)."""


@dataclasses.dataclass
class ManipulatorParams:
    """Physical parameters (Table 3.1)."""

    J_l: float = 1.0
    """Link inertia [kg·m²]."""
    J_r: float = 1.0
    """Rotor inertia [kg·m²]."""
    Mgl: float = 9.8
    """Gravity torque coefficient M·g·l [N·m]."""
    k: float = 100.0
    """Joint stiffness [N·m/rad]."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a parameter that is not a positive,
        finite number (run at construction)."""
        from .. import validation as V

        for f in dataclasses.fields(self):
            setattr(
                self,
                f.name,
                V.positive("ManipulatorParams", f.name, getattr(self, f.name)),
            )


def checked_params(owner: str, params) -> ManipulatorParams:
    """`params` validated (None: Table 3.1), or a ValueError naming `owner`."""
    from .. import validation as V

    return V.params_or_default(owner, params, ManipulatorParams)


def manipulator_dynamics(X, u, p: ManipulatorParams):
    """The manipulator's X' = f(X, u), for any scalar type.

    Parameters
    ----------
    X : sequence
        (z1, z2, x1, x2): float, AutoDiffXd or Expression.
    u : scalar
        The torque [N·m].
    p : ManipulatorParams
        The parameters.

    Returns
    -------
    numpy.ndarray
        X', of the arguments' scalar type, shape (4,).
    """
    z1, z2, x1, x2 = X[0], X[1], X[2], X[3]
    # np.sin dispatches to AutoDiffXd.sin / Expression.sin on objects (numpy's
    # object loop then reports a spurious "invalid value": silenced)
    with np.errstate(invalid="ignore"):
        s1 = np.sin(z1)
    return np.array(
        [
            z2,
            -(p.Mgl / p.J_l) * s1 - (p.k / p.J_l) * (z1 - x1),
            x2,
            (p.k / p.J_r) * (z1 - x1) + u / p.J_r,
        ]
    )


_MODELS: dict = {}


def flexible_joint_model(params: ManipulatorParams | None = None):
    """The manipulator through the model interface (`SystemModel`):
    `manipulator_dynamics` is its one f; its Jacobians, its batch functions
    for the SQP/RTI fast path and its normal form are generated from it.
    One model per parameter set (cached)."""
    from .interface import SystemModel

    p = dataclasses.replace(checked_params("flexible_joint_model", params))
    key = dataclasses.astuple(p)
    if key not in _MODELS:
        _MODELS[key] = SystemModel(
            lambda X, u: manipulator_dynamics(X, u[0], p),
            4,
            1,
            output=lambda X: [X[2]],
            name="flexible_joint",
            state_names=list(STATE_NAMES),
        )
    return _MODELS[key]


def manipulator_jacobians(X, u, p: ManipulatorParams):
    """(∂f/∂X (4×4), ∂f/∂u (4×1)) at float (X, u), generated from
    `manipulator_dynamics` (`flexible_joint_model`)."""
    return flexible_joint_model(p).jacobians(np.asarray(X, float), [float(u)])


def mechanical_energy(X, p: ManipulatorParams) -> float:
    """Total energy: ½J_l z2² + ½J_r x2² + Mgl(1 − cos z1) + ½k(z1 − x1)²."""
    z1, z2, x1, x2 = (float(v) for v in X[:4])
    return (
        0.5 * p.J_l * z2**2
        + 0.5 * p.J_r * x2**2
        + p.Mgl * (1.0 - math.cos(z1))
        + 0.5 * p.k * (z1 - x1) ** 2
    )


def zero_dynamics_lyapunov(z, p: ManipulatorParams) -> float:
    """Thesis section 3.6: V = (Mgl/J_l)(1 − cos z1) + ½(k/J_l) z1² + ½ z2².

    Constant along the zero dynamics (x1 ≡ 0).
    """
    z1, z2 = float(z[0]), float(z[1])
    return (
        (p.Mgl / p.J_l) * (1.0 - math.cos(z1))
        + 0.5 * (p.k / p.J_l) * z1**2
        + (0.5 * z2**2)
    )


class PlantPorts:
    """The ports every manipulator plant has, by name: inputs `u` and
    `disturbance`, outputs `y` and `state` (indices in _u, _d, _y, _x), and
    a Clone() that keeps the type (a new plant from the same parameters and
    name: Drake's Clone of a Python Diagram returns a plain Diagram)."""

    def Clone(self):
        return type(self)(dataclasses.replace(self.params), self.get_name())

    def get_input_port_u(self):
        """The input port of the motor torque u [N·m]."""
        return self.get_input_port(self._u)

    def get_input_port_disturbance(self):
        """The input port of the additive disturbance torque [N·m]."""
        return self.get_input_port(self._d)

    def get_output_port_y(self):
        """The output port of the measured output y = x1 (the rotor angle)."""
        return self.get_output_port(self._y)

    def get_output_port_state(self):
        """The output port of the state (z1, z2, x1, x2)."""
        return self.get_output_port(self._x)


@TemplateSystem.define("FlexibleJointManipulator_")
def FlexibleJointManipulator_(T):
    class Impl(PlantPorts, LeafSystem_[T]):
        """The flexible-joint manipulator as a continuous-time Drake system.

        Ports::

                         ┌──────────────────────────┐
            u ──────────►│                          ├──► y  (= x1)
            disturbance ►│ FlexibleJointManipulator │
                         │                          ├──► state (z1, z2, x1, x2)
                         └──────────────────────────┘

        `disturbance` (an additive torque [N·m]) is optional: unconnected, it
        is zero. Neither output has direct feedthrough. Implements docs/theory.md §1.

        A Drake template system: ``FlexibleJointManipulator`` is its
        instantiation on floats, ``FlexibleJointManipulator_[T]`` on T.

        Parameters
        ----------
        params : ManipulatorParams or None
            The plant's parameters; None: Table 3.1's.
        name : str or None
            The system's name; None: 'manipulator'.
        """

        def _construct(self, params=None, name=None, converter=None):
            from .. import validation as V

            LeafSystem_[T].__init__(self, converter)
            self.params = checked_params("FlexibleJointManipulator", params)
            self._u_port = self.DeclareVectorInputPort("u", 1)
            self._d_port = self.DeclareVectorInputPort("disturbance", 1)
            self.DeclareContinuousState(BasicVector_[T](np.zeros(4)))
            self._y_port = self.DeclareVectorOutputPort(
                "y",
                1,
                self._calc_y,
                prerequisites_of_calc={self.xc_ticket()},
            )
            self._state_port = self.DeclareStateOutputPort(
                "state", ContinuousStateIndex(0)
            )
            self._u, self._d = self._u_port.get_index(), self._d_port.get_index()
            self._y, self._x = self._y_port.get_index(), self._state_port.get_index()
            self.set_name(
                V.system_name("FlexibleJointManipulator", name, "manipulator")
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                params=dataclasses.replace(other.params),
                name=other.get_name(),
                converter=converter,
            )

        def _calc_y(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            output.SetAtIndex(0, x[2])

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            u = self._u_port.Eval(context)[0]
            if self._d_port.HasValue(context):
                u = u + self._d_port.Eval(context)[0]
            derivatives.get_mutable_vector().SetFromVector(
                manipulator_dynamics(x, u, self.params)
            )

    return Impl


FlexibleJointManipulator = FlexibleJointManipulator_[None]
"""Default (float) instantiation."""


class SymbolicFlexibleJointManipulator(PlantPorts, Diagram):
    """The same plant evaluated in C++.

    `manipulator_dynamics` on symbolic variables, once, in a
    SymbolicVectorSystem. Same ports and accessors as FlexibleJointManipulator
    (`u`, `disturbance` → `y`, `state`); here `disturbance` must be connected
    (build_closed_loop connects a zero source when the scenario has none).

    Parameters
    ----------
    params : ManipulatorParams or None
        The plant's parameters; None: Table 3.1's.
    name : str or None
        The system's name; None: 'manipulator'.
    """

    def __init__(
        self, params: ManipulatorParams | None = None, name: str | None = None
    ):
        Diagram.__init__(self)
        self.params = params = checked_params(
            "SymbolicFlexibleJointManipulator", params
        )
        X = np.array([Variable(n) for n in STATE_NAMES])
        u, d = Variable("u"), Variable("d")
        # Expressions, not Variables: np.sin dispatches to Expression.sin.
        with np.errstate(invalid="ignore"):  # numpy's object loop for np.sin
            f = manipulator_dynamics(
                np.array([Expression(v) for v in X]), u + d, params
            )
        b = DiagramBuilder()
        mux = b.AddSystem(Multiplexer([1, 1]))
        # the name Drake's "not connected" error shows for this system's
        # inputs: port u0 is `u`, port u1 is `disturbance`
        mux.set_name("inputs_u_and_disturbance")
        svs = b.AddSystem(
            SymbolicVectorSystem(
                state=X,
                input=[u, d],
                dynamics=[e if isinstance(e, Expression) else Expression(e) for e in f],
                output=X,
            )
        )
        svs.set_name("manipulator_equations")
        C = b.AddSystem(MatrixGain(np.array([[0.0, 0.0, 1.0, 0.0]])))
        b.Connect(mux.get_output_port(0), svs.get_input_port())
        b.Connect(svs.get_output_port(), C.get_input_port())
        self._u = b.ExportInput(mux.get_input_port(0), "u")
        self._d = b.ExportInput(mux.get_input_port(1), "disturbance")
        self._y = b.ExportOutput(C.get_output_port(), "y")
        self._x = b.ExportOutput(svs.get_output_port(), "state")
        b.BuildInto(self)
        from .. import validation as V

        self.set_name(V.system_name(type(self).__name__, name, "manipulator"))
