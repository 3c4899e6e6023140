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

from .manipulator import ManipulatorParams, PlantPorts, checked_params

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
    """The single-link manipulator simulated by Drake's MultibodyPlant (a
    truth plant for model-mismatch studies, `Scenario.plant_model:
    multibody`). Same ports as the closed-form plants: inputs `u` and
    `disturbance` (added to u, both on the rotor joint's actuator), outputs
    `y` (θr) and `state` X = (θl, θl', θr, θr'). Its continuous state is the
    plant's (θr, φ, θr', φ'), φ = θl − θr: write X with `set_state`."""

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
        from . import validation as V

        self.set_name(V.system_name(type(self).__name__, name, "manipulator"))

    def set_state(self, context, X) -> None:
        """Writes X = (z1, z2, x1, x2) into this system's context."""
        q_v = _Q_FROM_X @ np.asarray(X, float).reshape(4)
        plant_context = self.GetMutableSubsystemContext(self.plant, context)
        self.plant.SetPositionsAndVelocities(plant_context, q_v)


class AnimationScene:
    """A geometry-only scene of the manipulator for Meshcat: the true
    configuration (opaque) and the estimated one (translucent, alpha 0.3).

    `record(t, X, Xhat)` replays logged states as a Meshcat recording at
    simulation time; `write_html(path)` saves it as a self-contained page.
    With `meshcat=None` a Meshcat server is started on loopback. period:
    the time between recorded frames [s] (the recording's frame rate is
    1/period; the logs are at the controller's samples, period δ)."""

    def __init__(
        self,
        meshcat=None,
        estimate=True,
        period: float = 0.01,
        system: str = "flexible_joint",
        params=None,
    ):
        from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
        from pydrake.math import RigidTransform
        from pydrake.systems.rendering import MultibodyPositionToGeometryPose

        self.meshcat = meshcat if meshcat is not None else Meshcat()
        from pydrake.geometry import SceneGraph

        b = DiagramBuilder()
        scene_graph = b.AddSystem(SceneGraph())
        # geometry only: the plant is not simulated, only its geometry posed
        plant = MultibodyPlant(0.0)
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        if system not in ("flexible_joint", "two_link"):
            raise ValueError(
                f"AnimationScene.system = {system!r}: must be 'flexible_joint' or "
                "'two_link'"
            )
        self.system = system
        if system == "two_link":
            from .two_link import two_link_sdf

            def add(name, alpha=1.0):
                (inst,) = Parser(plant).AddModelsFromString(
                    two_link_sdf(params, name, alpha), "sdf"
                )
                return inst
        else:

            def add(name, alpha=1.0):
                return add_flexible_joint(plant, params, name=name, alpha=alpha)

        self.true = add("true_state")
        self.est = add("estimated_state", alpha=0.3) if estimate else None
        plant.Finalize()
        to_pose = b.AddSystem(MultibodyPositionToGeometryPose(plant))
        self._plant_keepalive = plant
        b.Connect(
            to_pose.get_output_port(),
            scene_graph.get_source_pose_port(plant.get_source_id()),
        )
        params = MeshcatVisualizerParams()
        # the recording's frame rate is 1/publish_period; the visualizer is
        # never simulated (frames are published by `record`)
        params.publish_period = float(period)
        self.visualizer = MeshcatVisualizer.AddToBuilder(
            b, scene_graph, self.meshcat, params
        )
        self._q_port = b.ExportInput(to_pose.get_input_port(), "positions")
        self.diagram = b.Build()
        self.plant = plant
        # q of the scene from (X, X̂) (public: build_closed_loop feeds the
        # same map in the live loop). The manipulator: θr and φ = θl − θr of
        # each copy; the arm: its link angles (q1, q2) = X[0:2].
        nq = plant.num_positions()
        self.n = 8 if system == "two_link" else 4
        """Length of the state X each copy is drawn from."""
        self.positions_matrix = np.zeros((nq, 2 * self.n))
        for inst, off in ((self.true, 0), (self.est, self.n)):
            if inst is None:
                continue
            if system == "two_link":
                for i, joint in enumerate(("joint1", "joint2")):
                    j = plant.GetJointByName(joint, inst).position_start()
                    self.positions_matrix[j, off + i] = 1.0
                continue
            jr = plant.GetJointByName("rotor_joint", inst).position_start()
            jl = plant.GetJointByName("link_joint", inst).position_start()
            self.positions_matrix[jr, off + 2] = 1.0
            self.positions_matrix[jl, off + 0] = 1.0
            self.positions_matrix[jl, off + 2] = -1.0
        reach = 2.2 if system == "two_link" else 1.6
        self.meshcat.Set2dRenderMode(
            X_WC=RigidTransform([0.0, -1.0, 0.0]),
            xmin=-reach,
            xmax=reach,
            ymin=-reach + 0.1 if system == "two_link" else -1.5,
            ymax=0.8,
        )

    def positions(self, X, Xhat=None) -> np.ndarray:
        Xhat = X if Xhat is None else Xhat
        n = self.n
        return self.positions_matrix @ np.concatenate(
            [np.asarray(X, float)[:n], np.asarray(Xhat, float)[:n]]
        )

    def record(self, t, X, Xhat=None) -> None:
        """A recording of the configurations (X[i], Xhat[i]) at times t[i]
        (one frame each, at the scene's frame rate), published to Meshcat."""
        ctx = self.diagram.CreateDefaultContext()
        self.visualizer.StartRecording(set_transforms_while_recording=False)
        port = self.diagram.get_input_port(self._q_port)
        for i, ti in enumerate(np.asarray(t, float)):
            port.FixValue(ctx, self.positions(X[i], None if Xhat is None else Xhat[i]))
            ctx.SetTime(float(ti))
            self.diagram.ForcedPublish(ctx)
        self.visualizer.StopRecording()
        self.visualizer.PublishRecording()

    def write_html(self, path) -> None:
        from pathlib import Path

        Path(path).write_text(self.meshcat.StaticHtml())
