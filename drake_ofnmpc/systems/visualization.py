"""Meshcat scenes of the package's arms, and of a user system from the
geometry it gives (`GeometryConfig`): the true configuration and the
estimated one (translucent), replayed from a finished run or drawn live."""

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from ..models.multibody import add_flexible_joint


class FlexibleJointDrawing:
    """The manipulator drawn from its SDF model: the rotor angle θr = x1 and
    the link's φ = θl − θr = z1 − x1 of each copy."""

    n = 4
    """Length of the state X each copy is drawn from."""
    view = dict(xmin=-1.6, xmax=1.6, ymin=-1.5, ymax=0.8)
    """The 2-D view's bounds [m]."""

    def __init__(self, params=None):
        self.params = params

    def add(self, plant, name: str, alpha: float = 1.0):
        """Adds one copy to `plant`; returns its model instance."""
        return add_flexible_joint(plant, self.params, name=name, alpha=alpha)

    def columns(self, plant, inst) -> np.ndarray:
        """q of the whole scene from one copy's X (num_positions × n)."""
        M = np.zeros((plant.num_positions(), self.n))
        jr = plant.GetJointByName("rotor_joint", inst).position_start()
        jl = plant.GetJointByName("link_joint", inst).position_start()
        M[jr, 2] = 1.0
        M[jl, 0] = 1.0
        M[jl, 2] = -1.0
        return M


class TwoLinkDrawing:
    """The two-link arm drawn from its SDF model: its link angles
    (q1, q2) = X[0:2]."""

    n = 8
    view = dict(xmin=-2.2, xmax=2.2, ymin=-2.1, ymax=0.8)

    def __init__(self, params=None):
        self.params = params

    def add(self, plant, name: str, alpha: float = 1.0):
        from ..models.two_link import two_link_sdf

        (inst,) = Parser(plant).AddModelsFromString(
            two_link_sdf(self.params, name, alpha), "sdf"
        )
        return inst

    def columns(self, plant, inst) -> np.ndarray:
        M = np.zeros((plant.num_positions(), self.n))
        for i, joint in enumerate(("joint1", "joint2")):
            M[plant.GetJointByName(joint, inst).position_start(), i] = 1.0
        return M


class GeometryDrawing:
    """A user system drawn from the model file its `GeometryConfig` gives,
    each copy's positions = geometry.positions · X."""

    view = None

    def __init__(self, geometry):
        self.geometry = geometry
        self.n = len(geometry.positions[0])

    def add(self, plant, name: str, alpha: float = 1.0):
        parser = Parser(plant, name)
        (inst, *more) = parser.AddModels(self.geometry.model_file)
        if more:
            raise ValueError(
                f"GeometryConfig.model_file = {self.geometry.model_file!r}: "
                f"holds {1 + len(more)} models, must hold one"
            )
        return inst

    def columns(self, plant, inst) -> np.ndarray:
        return _instance_map(plant, inst, self.geometry)


class AnimationScene:
    """A geometry-only scene for Meshcat: the true configuration (opaque)
    and the estimated one (translucent, alpha 0.3) of the manipulator, the
    two-link arm, or a user system's model (`drawing`: what
    `Scenario.drawing()` gives).

    `record(t, X, Xhat)` replays logged states as a Meshcat recording at
    simulation time; `write_html(path)` saves it as a self-contained page.
    With `meshcat=None` a Meshcat server is started on loopback. period:
    the time between recorded frames [s] (the recording's frame rate is
    1/period; the logs are at the controller's samples, period δ)."""

    def __init__(self, meshcat=None, estimate=True, period: float = 0.01, drawing=None):
        from pydrake.geometry import (
            Meshcat,
            MeshcatVisualizer,
            MeshcatVisualizerParams,
            SceneGraph,
        )
        from pydrake.math import RigidTransform
        from pydrake.systems.rendering import MultibodyPositionToGeometryPose

        from .config import GeometryConfig

        if drawing is None:
            drawing = FlexibleJointDrawing()
        elif isinstance(drawing, GeometryConfig):
            drawing = GeometryDrawing(drawing)
        self.drawing = drawing
        self.meshcat = meshcat if meshcat is not None else Meshcat()
        b = DiagramBuilder()
        scene_graph = b.AddSystem(SceneGraph())
        # geometry only: the plant is not simulated, only its geometry posed
        plant = MultibodyPlant(0.0)
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        self.true = drawing.add(plant, "true_state")
        self.est = drawing.add(plant, "estimated_state", 0.3) if estimate else None
        plant.Finalize()
        self.scene_graph = scene_graph
        if isinstance(drawing, GeometryDrawing) and self.est is not None:
            _translucent(plant, scene_graph, self.est, 0.3)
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
        self.n = drawing.n
        """Length of the state X each copy is drawn from."""
        self.positions_matrix = self._positions_matrix(plant)
        """q of the scene from (X, X̂) (build_closed_loop feeds the same map
        in the live loop)."""
        camera = RigidTransform([0.0, -1.0, 0.0])
        if drawing.view is not None:
            self.meshcat.Set2dRenderMode(X_WC=camera, **drawing.view)
        elif drawing.geometry.planar:
            self.meshcat.Set2dRenderMode(X_WC=camera)

    def _positions_matrix(self, plant):
        """q of the scene from (X, X̂): each copy's columns side by side."""
        M = np.zeros((plant.num_positions(), 2 * self.n))
        for inst, off in ((self.true, 0), (self.est, self.n)):
            if inst is not None:
                M[:, off : off + self.n] = self.drawing.columns(plant, inst)
        return M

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
        """The recording as a self-contained page, with an overlay: the
        simulation time of the frame shown (Meshcat's animation clock, whose
        seconds are the recording's: one frame per `period`) and, when the
        estimate is drawn, which copy is which."""
        from pathlib import Path

        html = self.meshcat.StaticHtml()
        i = html.rfind("</body>")
        if i < 0:  # not the page this was written for: leave it as it is
            Path(path).write_text(html)
            return
        Path(path).write_text(html[:i] + self.overlay_html() + html[i:])

    def overlay_html(self) -> str:
        """The overlay's markup and script (no external resource)."""
        legend = (
            "<div id='ofnmpc-legend'>opaque: true state · translucent: estimate</div>"
            if self.est is not None
            else ""
        )
        return (
            "<div id='ofnmpc-overlay' style='position:fixed;top:8px;left:8px;"
            "z-index:10;font:15px sans-serif;padding:4px 8px;border-radius:4px;"
            "background:rgba(255,255,255,0.85);color:#000'>"
            "<div id='ofnmpc-time'>t = 0.00 s</div>" + legend + "</div>\n"
            "<script>(function () {\n"
            "  var el = document.getElementById('ofnmpc-time');\n"
            "  function tick() {\n"
            "    var a = (typeof viewer !== 'undefined') ? viewer.animator : null;\n"
            "    if (a && isFinite(a.time)) {\n"
            "      el.textContent = 't = ' + a.time.toFixed(2) + ' s';\n"
            "    }\n"
            "    window.requestAnimationFrame(tick);\n"
            "  }\n"
            "  window.requestAnimationFrame(tick);\n"
            "})();</script>\n"
        )


def check_geometry(geometry) -> None:
    """Parses a user system's model and checks that `positions` has one row
    per position of it (a ValueError naming the model's positions if not),
    without starting Meshcat.

    Parameters
    ----------
    geometry : GeometryConfig
        The geometry to check.
    """
    plant = MultibodyPlant(0.0)
    try:
        models = Parser(plant).AddModels(geometry.model_file)
    except RuntimeError as err:
        msg = (str(err).strip().splitlines() or ["cannot be parsed"])[0][:200]
        raise ValueError(
            f"GeometryConfig.model_file = {geometry.model_file!r}: {msg}"
        ) from None
    if len(models) != 1:
        raise ValueError(
            f"GeometryConfig.model_file = {geometry.model_file!r}: holds "
            f"{len(models)} models, must hold one"
        )
    plant.Finalize()
    _instance_map(plant, models[0], geometry)


def _instance_map(plant, inst, geometry) -> np.ndarray:
    """The columns of the scene's map for one copy: q_full = M X, where the
    copy's own positions are geometry.positions · X."""
    P = np.asarray(geometry.positions, float)
    nq_i = plant.num_positions(inst)
    if P.shape[0] != nq_i:
        names = plant.GetPositionNames(inst, add_model_instance_prefix=False)
        raise ValueError(
            f"GeometryConfig.positions has {P.shape[0]} rows: the model "
            f"{geometry.model_file!r} has {nq_i} positions ({', '.join(names)}); "
            "a body not welded to the world adds 7 (weld its base in the file)"
        )
    M = np.zeros((plant.num_positions(), P.shape[1]))
    for j in range(P.shape[1]):
        q = np.zeros(M.shape[0])
        plant.SetPositionsInArray(inst, P[:, j], q)  # fills q in place
        M[:, j] = q
    return M


def _translucent(plant, scene_graph, inst, alpha) -> None:
    """Gives every visual geometry of a model instance the opacity alpha."""
    import logging

    from pydrake.geometry import IllustrationProperties, Rgba, RoleAssign

    inspector = scene_graph.model_inspector()
    # Drake warns that a replaced role reaches a visualizer only if it is
    # not initialised yet: this scene's is not even built
    log = logging.getLogger("drake")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        for body in plant.GetBodyIndices(inst):
            for gid in plant.GetVisualGeometriesForBody(plant.get_body(body)):
                props = IllustrationProperties(inspector.GetIllustrationProperties(gid))
                rgba = (
                    props.GetProperty("phong", "diffuse")
                    if props.HasProperty("phong", "diffuse")
                    else Rgba(0.7, 0.7, 0.7, 1.0)
                )
                props.UpdateProperty(
                    "phong", "diffuse", Rgba(rgba.r(), rgba.g(), rgba.b(), alpha)
                )
                scene_graph.AssignRole(
                    plant.get_source_id(), gid, props, RoleAssign.kReplace
                )
    finally:
        log.setLevel(level)
