"""The manipulator as a Drake MultibodyPlant: a truth plant, and the scene
that Meshcat draws.

The model is package data (`models/flexible_joint.sdf`): a rotor on a
revolute joint to the world and a link on a revolute joint to the rotor,
about the same axis, coupled by the joint's spring. Its generalized
coordinates are q = (θr, θl − θr); with them Lagrange's equations are
exactly those of docs/theory.md §1 (J_r θr'' − k(θl − θr) = u and
J_l θl'' + Mgl sin θl + k(θl − θr) = 0), so `MultibodyFlexibleJointManipulator`
and the closed form agree to the integration accuracy
(tests/test_multibody.py). `flexible_joint_sdf(params)` fills in the
masses, inertias and stiffness of other parameters.

Visualisation: `AnimationScene` holds a geometry-only plant with two copies
of the model — the true configuration, opaque, and the estimated one,
translucent — in a SceneGraph with a MeshcatVisualizer; `record` replays a
finished run's logged states into a Meshcat recording at simulation time
(after the run, so it never changes the closed loop) and `write_html` saves
it as one self-contained page.
"""

import xml.etree.ElementTree as ET
from importlib import resources

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain

from .flexible_joint import ManipulatorParams, PlantPorts, checked_params

GRAVITY = 9.8
"""[m/s²] of the multibody model: Table 3.1's M g l = 9.8 N·m is m·g·l
with m·l = 1 kg·m."""
SDF = "flexible_joint.sdf"


def _sdf_text() -> str:
    return resources.files("drake_ofnmpc").joinpath("models", SDF).read_text()


def flexible_joint_sdf(
    params: ManipulatorParams | None = None,
    name: str = "flexible_joint",
    alpha: float = 1.0,
) -> str:
    """The package's SDF with the link's mass, centre of mass and inertia,
    the rotor's inertia and the spring's stiffness set from `params`
    (Table 3.1 by default), the model renamed and every visual's opacity
    set to `alpha`. The link's centre of mass is at l = min(0.5, g·J_l/(2Mgl))
    m from the axis, m = Mgl/(g·l), and its inertia about its centre
    J_l − m·l² (≥ J_l/2 > 0)."""
    p = checked_params("flexible_joint_sdf", params)
    root = ET.fromstring(_sdf_text())
    model = root.find("model")
    model.set("name", name)
    lc = min(0.5, GRAVITY * p.J_l / (2.0 * p.Mgl))
    m = p.Mgl / (GRAVITY * lc)
    i_com = p.J_l - m * lc**2
    for link in model.findall("link"):
        inertial = link.find("inertial")
        if link.get("name") == "link":
            inertial.find("pose").text = f"0 0 {-lc!r} 0 0 0"
            inertial.find("mass").text = repr(m)
            value = i_com
        else:
            value = p.J_r
        for tag in ("ixx", "iyy", "izz"):
            inertial.find("inertia").find(tag).text = repr(value)
        for visual in link.findall("visual"):
            diffuse = visual.find("material").find("diffuse")
            rgb = diffuse.text.split()[:3]
            diffuse.text = " ".join([*rgb, repr(float(alpha))])
    for joint in model.findall("joint"):
        dyn = joint.find("axis").find("dynamics")
        if dyn is not None:
            dyn.find("spring_stiffness").text = repr(p.k)
    return ET.tostring(root, encoding="unicode")


def add_flexible_joint(
    plant: MultibodyPlant, params=None, name="flexible_joint", alpha=1.0
):
    """Parses the model into `plant` (not finalized); returns its instance."""
    (instance,) = Parser(plant).AddModelsFromString(
        flexible_joint_sdf(params, name, alpha), "sdf"
    )
    return instance


# q = (θr, φ = θl − θr), v = q'; X = (z1, z2, x1, x2) = (θl, θl', θr, θr')
_X_FROM_Q = np.array(
    [
        [1.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 1.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ]
)
_Q_FROM_X = np.linalg.inv(_X_FROM_Q)


class MultibodyFlexibleJointManipulator(PlantPorts, Diagram):
    """The single-link manipulator simulated by Drake's MultibodyPlant.

    A truth plant for model-mismatch studies (``plant: !Multibody``
    in a scenario). Same ports as the closed-form plants: inputs `u` and
    `disturbance` (added to u, both on the rotor joint's actuator), outputs
    `y` (θr) and `state` X = (θl, θl', θr, θr'). Its continuous state is the
    plant's (θr, φ, θr', φ'), φ = θl − θr: write X with `set_state`.

    Parameters
    ----------
    params : ManipulatorParams or None
        The parameters of the SDF model; None: Table 3.1's.
    name : str
        The system's name.
    """

    def __init__(
        self, params: ManipulatorParams | None = None, name: str = "manipulator"
    ):
        Diagram.__init__(self)
        self.params = checked_params("MultibodyFlexibleJointManipulator", params)
        b = DiagramBuilder()
        plant = b.AddSystem(MultibodyPlant(0.0))
        plant.set_name("flexible_joint_plant")
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -GRAVITY])
        add_flexible_joint(plant, self.params)  # one actuator: the rotor joint's
        plant.Finalize()
        self.plant = plant
        add = b.AddSystem(Adder(2, 1))
        add.set_name("torque")
        b.Connect(add.get_output_port(), plant.get_actuation_input_port())
        to_x = b.AddSystem(MatrixGain(_X_FROM_Q))
        to_x.set_name("normal_form_state")
        b.Connect(plant.get_state_output_port(), to_x.get_input_port())
        to_y = b.AddSystem(MatrixGain(np.array([[1.0, 0.0, 0.0, 0.0]])))
        to_y.set_name("rotor_angle")
        b.Connect(plant.get_state_output_port(), to_y.get_input_port())
        self._u = b.ExportInput(add.get_input_port(0), "u")
        self._d = b.ExportInput(add.get_input_port(1), "disturbance")
        self._y = b.ExportOutput(to_y.get_output_port(), "y")
        self._x = b.ExportOutput(to_x.get_output_port(), "state")
        b.BuildInto(self)
        from .. import validation as V

        self.set_name(V.system_name(type(self).__name__, name, "manipulator"))

    def set_state(self, context, X) -> None:
        """Writes a state X into a context.

        Parameters
        ----------
        context : pydrake.systems.framework.Context
            This system's context.
        X : array_like
            (z1, z2, x1, x2).
        """
        q_v = _Q_FROM_X @ np.asarray(X, float).reshape(4)
        plant_context = self.GetMutableSubsystemContext(self.plant, context)
        self.plant.SetPositionsAndVelocities(plant_context, q_v)
