"""Two-link flexible-joint arm: the MIMO (m = 2) instance of the class
(docs/theory.md §9).

A planar arm in a vertical plane, each joint driven through a torsional
spring by a rotor (Spong's reduced model: the rotors' kinetic coupling to
the links is neglected). Angles from the downward vertical, q2 relative to
link 1, so the origin (both links hanging, springs relaxed) is the
equilibrium:

    M(q) q'' + c(q, q') + g(q) = K (θ − q)
    J θ'' + K (θ − q) = u

with
    M(q) = [[a1 + 2 a2 cos q2, a3 + a2 cos q2], [a3 + a2 cos q2, a3]]
    c(q, q') = a2 sin q2 · [−(2 q1' q2' + q2'²), q1'²]
    g(q) = g0 [(m1 lc1 + m2 l1) sin q1 + m2 lc2 sin(q1 + q2), m2 lc2 sin(q1 + q2)]
    a1 = I1 + I2 + m1 lc1² + m2 (l1² + lc2²), a2 = m2 l1 lc2, a3 = I2 + m2 lc2²

State in the single link's block order X = (z1, z2, x1, x2) with each
block in R²: X = (q1, q2, q1', q2', θ1, θ2, θ1', θ2'); input u = (u1, u2);
output y = (θ1, θ2), the rotor encoders. In the normal form (r = (2, 2))
σ = J⁻¹K q, so C_σ = J⁻¹K = diag(k1/J1, k2/J2).

`two_link_dynamics` is the one implementation of these equations, generic
over float, AutoDiffXd and symbolic Expression; `two_link_model` gives the
`SystemModel` from which the fast path, the plant and the normal form are
derived. `mass_matrix`, `bias_term` and `gravity_torque` expose M(q),
c(q, q') and g(q) for the MultibodyPlant cross-check (`two_link_sdf`).
"""

import dataclasses
import math
import xml.etree.ElementTree as ET
from importlib import resources

import numpy as np

from .. import validation as V

STATE_NAMES = ("q1", "q2", "q1_dot", "q2_dot", "th1", "th2", "th1_dot", "th2_dot")
"""State order (blocks z1 = q, z2 = q', x1 = θ, x2 = θ')."""
INPUT_NAMES = ("u1", "u2")


@dataclasses.dataclass
class TwoLinkParams:
    """Physical parameters of the two-link flexible-joint arm (SI units)."""

    m1: float = 1.0
    """Mass of link 1 [kg]."""
    m2: float = 1.0
    """Mass of link 2 [kg]."""
    l1: float = 1.0
    """Length of link 1 (joint to joint) [m]."""
    l2: float = 1.0
    """Length of link 2 (drawn only) [m]."""
    lc1: float = 0.5
    """Joint 1 to link 1's centre of mass [m]."""
    lc2: float = 0.5
    """Joint 2 to link 2's centre of mass [m]."""
    I1: float = 1.0 / 12.0
    """Inertia of link 1 about its centre of mass [kg·m²]."""
    I2: float = 1.0 / 12.0
    """Inertia of link 2 about its centre of mass [kg·m²]."""
    J1: float = 1.0
    """Rotor 1 inertia [kg·m²]."""
    J2: float = 1.0
    """Rotor 2 inertia [kg·m²]."""
    k1: float = 100.0
    """Joint 1 stiffness [N·m/rad]."""
    k2: float = 100.0
    """Joint 2 stiffness [N·m/rad]."""
    g0: float = 9.81
    """Gravity [m/s²] (0: a horizontal arm)."""

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raises ValueError naming a parameter out of its range, or a mass
        matrix that is singular (run at construction)."""
        o = "TwoLinkParams"
        for name in ("l1", "l2", "J1", "J2", "k1", "k2"):
            setattr(self, name, V.positive(o, name, getattr(self, name), hi=1e6))
        for name in ("m1", "m2", "lc1", "lc2", "I1", "I2", "g0"):
            setattr(self, name, V.number(o, name, getattr(self, name), 0.0, 1e6))
        a1, a2, a3 = self.inertia_coefficients()
        # det M(q) = a3 (a1 − a3) − a2² cos² q2, least at q2 = 0
        det = a3 * (a1 - a3) - a2**2
        scale = max(a1 * a3, 1e-300)
        if not det > 1e-9 * scale:
            raise ValueError(
                f"TwoLinkParams: the mass matrix M(q) is singular at q2 = 0 "
                f"(det M = a3 (a1 − a3) − a2² = {det:.6g} with a1 = {a1:.6g}, "
                f"a2 = {a2:.6g}, a3 = {a3:.6g}): give link 2 an inertia I2 > 0, "
                "or link 1 a mass or inertia about joint 1 (I1 + m1 lc1² > 0)"
            )

    def inertia_coefficients(self) -> tuple[float, float, float]:
        """The coefficients of the links' inertia matrix M(q).

        Returns
        -------
        tuple of float
            (a1, a2, a3): M(q) = [[a1 + 2a2 cos q2, a3 + a2 cos q2], [a3 + a2 cos q2, a3]].
        """
        a1 = self.I1 + self.I2 + self.m1 * self.lc1**2
        a1 += self.m2 * (self.l1**2 + self.lc2**2)
        return a1, self.m2 * self.l1 * self.lc2, self.I2 + self.m2 * self.lc2**2


def checked_params(owner: str, params) -> TwoLinkParams:
    """`params` validated (None: the defaults), or a ValueError naming `owner`."""
    return V.params_or_default(owner, params, TwoLinkParams)


def _sin(v):
    with np.errstate(invalid="ignore"):  # numpy's object loops warn spuriously
        return np.sin(v)


def _cos(v):
    with np.errstate(invalid="ignore"):
        return np.cos(v)


def mass_matrix(q, p: TwoLinkParams):
    """M(q), 2×2, any scalar type."""
    a1, a2, a3 = p.inertia_coefficients()
    c2 = _cos(q[1])
    return np.array([[a1 + 2 * a2 * c2, a3 + a2 * c2], [a3 + a2 * c2, a3 + 0 * c2]])


def bias_term(q, v, p: TwoLinkParams):
    """c(q, q'): the Coriolis and centrifugal terms, any scalar type."""
    _, a2, _ = p.inertia_coefficients()
    s2 = _sin(q[1])
    return np.array([-a2 * s2 * (2 * v[0] * v[1] + v[1] * v[1]), a2 * s2 * v[0] * v[0]])


def gravity_torque(q, p: TwoLinkParams):
    """g(q) (= ∂(potential)/∂q), any scalar type."""
    s1, s12 = _sin(q[0]), _sin(q[0] + q[1])
    g = p.g0
    return np.array(
        [
            g * (p.m1 * p.lc1 + p.m2 * p.l1) * s1 + g * p.m2 * p.lc2 * s12,
            g * p.m2 * p.lc2 * s12,
        ]
    )


def two_link_dynamics(X, u, p: TwoLinkParams):
    """The arm's X' = f(X, u), for any scalar type.

    Parameters
    ----------
    X : sequence
        (q, q', θ, θ'), 8 entries: float, AutoDiffXd or Expression.
    u : sequence
        The two motor torques [N·m].
    p : TwoLinkParams
        The parameters.

    Returns
    -------
    numpy.ndarray
        X', of the arguments' scalar type, shape (8,).
    """
    q, v, th, w = X[0:2], X[2:4], X[4:6], X[6:8]
    M = mass_matrix(q, p)
    spring = np.array([p.k1 * (th[0] - q[0]), p.k2 * (th[1] - q[1])])
    rhs = spring - bias_term(q, v, p) - gravity_torque(q, p)
    # M⁻¹ rhs in closed form (det M > 0 for valid parameters)
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    qdd0 = (M[1, 1] * rhs[0] - M[0, 1] * rhs[1]) / det
    qdd1 = (M[0, 0] * rhs[1] - M[1, 0] * rhs[0]) / det
    return np.array(
        [
            v[0],
            v[1],
            qdd0,
            qdd1,
            w[0],
            w[1],
            (u[0] - spring[0]) / p.J1,
            (u[1] - spring[1]) / p.J2,
        ]
    )


_MODELS: dict = {}


def two_link_model(params: TwoLinkParams | None = None):
    """The arm through the model interface.

    A `SystemModel` with m = 2 and y = θ: `two_link_dynamics` is its one f;
    Jacobians, batch functions and the normal form (r = (2, 2), C_σ = J⁻¹K)
    are generated from it. One model per parameter set (cached).

    Parameters
    ----------
    params : TwoLinkParams or None
        The parameters; None: the defaults.

    Returns
    -------
    SystemModel
        The model.
    """
    from .interface import SystemModel

    p = dataclasses.replace(checked_params("two_link_model", params))
    key = dataclasses.astuple(p)
    if key not in _MODELS:
        _MODELS[key] = SystemModel(
            lambda X, u: two_link_dynamics(X, u, p),
            8,
            2,
            output=lambda X: [X[4], X[5]],
            name="two_link",
            state_names=list(STATE_NAMES),
            input_names=list(INPUT_NAMES),
        )
    return _MODELS[key]


def mechanical_energy(X, p: TwoLinkParams) -> float:
    """½q'ᵀM(q)q' + ½θ'ᵀJθ' + V_g(q) + ½(θ − q)ᵀK(θ − q), with
    V_g = g0[(m1 lc1 + m2 l1)(1 − cos q1) + m2 lc2 (1 − cos(q1 + q2))]."""
    X = np.asarray(X, float)
    q, v, th, w = X[0:2], X[2:4], X[4:6], X[6:8]
    kin = 0.5 * v @ mass_matrix(q, p) @ v + 0.5 * (p.J1 * w[0] ** 2 + p.J2 * w[1] ** 2)
    grav = p.g0 * (
        (p.m1 * p.lc1 + p.m2 * p.l1) * (1 - math.cos(q[0]))
        + p.m2 * p.lc2 * (1 - math.cos(q[0] + q[1]))
    )
    d = th - q
    return float(kin + grav + 0.5 * (p.k1 * d[0] ** 2 + p.k2 * d[1] ** 2))


# ------------------------------------------------------------- multibody
SDF = "two_link.sdf"


def two_link_sdf(
    params: TwoLinkParams | None = None, name: str = "two_link", alpha: float = 1.0
) -> str:
    """The package's SDF of the two rigid links (`models/two_link.sdf`)
    with the masses, centres of mass, inertias and lengths of `params`, the
    model renamed and every visual's opacity set to `alpha`. Joints about
    y, angles from the downward vertical, link 2's frame (and joint 2) at
    (0, 0, −l1) at q = 0;
    the rotors and springs are not in it (Spong's reduced model)."""
    p = checked_params("two_link_sdf", params)
    text = resources.files("drake_ofnmpc").joinpath("models", SDF).read_text()
    root = ET.fromstring(text)
    model = root.find("model")
    model.set("name", name)
    values = {
        "link1": (p.m1, p.lc1, p.I1, p.l1),
        "link2": (p.m2, p.lc2, p.I2, p.l2),
    }
    for link in model.findall("link"):
        mass, lc, inertia, length = values[link.get("name")]
        inertial = link.find("inertial")
        inertial.find("pose").text = f"0 0 {-lc!r} 0 0 0"
        inertial.find("mass").text = repr(mass)
        for tag in ("ixx", "iyy", "izz"):
            inertial.find("inertia").find(tag).text = repr(inertia)
        for visual in link.findall("visual"):
            geo = visual.find("geometry")
            if geo.find("box") is not None:
                visual.find("pose").text = f"0 -0.1 {-length / 2!r} 0 0 0"
                geo.find("box").find("size").text = f"0.08 0.04 {length!r}"
            elif visual.get("name").endswith("tip"):
                visual.find("pose").text = f"0 -0.1 {-length!r} 0 0 0"
            diffuse = visual.find("material").find("diffuse")
            rgb = diffuse.text.split()[:3]
            diffuse.text = " ".join([*rgb, repr(float(alpha))])
        if link.get("name") == "link2":  # at the end of link 1 (model frame)
            link.find("pose").text = f"0 0 {-p.l1!r} 0 0 0"
    return ET.tostring(root, encoding="unicode")


def multibody_links(params: TwoLinkParams | None = None):
    """A finalized MultibodyPlant of the two rigid links (gravity g0 along
    −z), its Context and its positions q = (q1, q2)."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    p = checked_params("multibody_links", params)
    plant = MultibodyPlant(0.0)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -p.g0])
    Parser(plant).AddModelsFromString(two_link_sdf(p), "sdf")
    plant.Finalize()
    return plant, plant.CreateDefaultContext()
