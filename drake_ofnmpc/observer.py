"""Extended high-gain + high-gain observer (thesis sections 4.2, 4.5; docs/theory.md §4).

Class of systems (section 4.2), relative degree r, internal state z ∈ R²::

    z1' = z2,            z2' = φ(z, x)
    x_i' = x_{i+1} (i < r),  x_r' = c_σ z1 + a(x, u),   y = x1

The EHGO estimates x and the extended state σ = c_σ z1; the HGO estimates z
from the virtual output z1 ≈ sat(σ̂)/c_σ. With e > 0::

    ẑ1' = ẑ2     + (α1/e)  (sat_σ(σ̂)/c_σ − ẑ1)
    ẑ2' = φ(ẑ, x̂) + (α2/e²)(sat_σ(σ̂)/c_σ − ẑ1)
    x̂_i' = x̂_{i+1} + (β_i/e^{2i})(y − x̂1)                (i < r)
    x̂_r' = σ̂ + a(x̂, u) + (β_r/e^{2r})(y − x̂1)
    σ̂'  = c_σ sat_z2(ẑ2) + (β_{r+1}/e^{2(r+1)})(y − x̂1)

For the manipulator (r = 2, section 4.5) φ, a and c_σ come from the plant's
one model, `manipulator_dynamics` (`manipulator_normal_form`); this gives the
x̂2 equation with −(k/J_r) x̂1, the sign docs/theory.md §8 corrects.

The estimate the controller sees is saturated against peaking:
(sat(ẑ1), sat(ẑ2), sat(x̂1), sat(x̂2)) with the levels of ObserverConfig.

Ports::

                                  ┌─────────────────────────┐
    observed_system_input (u) ───►│                         ├──► estimated_state
    observed_system_output (y) ──►│ ExtendedHighGainObserver├──► observer_state
                                  └─────────────────────────┘

`estimated_state` (state order of docs/theory.md §1, saturated) and `observer_state` (raw
(ẑ, x̂, σ̂)) depend only on the observer's state: no direct feedthrough.
The system is float-only: Drake's implicit integrators take their Jacobian by
finite differences for a Python LeafSystem in any case.
"""

import dataclasses
import math
import typing

import numpy as np
from pydrake.symbolic import Expression, Variable
from pydrake.symbolic import cosh as sym_cosh
from pydrake.symbolic import max as sym_max
from pydrake.symbolic import min as sym_min
from pydrake.symbolic import sinh as sym_sinh
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Demultiplexer,
    Multiplexer,
    SymbolicVectorSystem,
)

from . import validation as V
from .manipulator import ManipulatorParams, manipulator_dynamics, manipulator_jacobians
from .scenarios import ObserverConfig


@dataclasses.dataclass
class NormalForm:
    """A system of the class of section 4.2 (internal state of dimension 2)."""

    r: int
    """Relative degree (length of x)."""
    phi: typing.Callable
    """φ(z, x) -> float: z2' = φ(z, x)."""
    a: typing.Callable
    """a(x, u) -> float: x_r' = c_σ z1 + a(x, u)."""
    c_sigma: float
    """σ = c_σ z1 (≠ 0)."""
    phi_gradient: typing.Callable | None = None
    """(z, x) -> ∂φ/∂(z, x), shape (2 + r,); None: central differences."""
    a_gradient: typing.Callable | None = None
    """(x, u) -> ∂a/∂(x, u), shape (r + 1,); None: central differences."""

    def grad_phi(self, z, x) -> np.ndarray:
        if self.phi_gradient is not None:
            return np.asarray(self.phi_gradient(z, x), float)
        v = np.concatenate([z, x]).astype(float)
        return _central_gradient(lambda w: self.phi(w[:2], w[2:]), v)

    def grad_a(self, x, u) -> np.ndarray:
        if self.a_gradient is not None:
            return np.asarray(self.a_gradient(x, u), float)
        v = np.concatenate([x, [u]]).astype(float)
        return _central_gradient(lambda w: self.a(w[:-1], w[-1]), v)


def _central_gradient(fun, v, eps=1e-6) -> np.ndarray:
    g = np.empty(v.size)
    for j in range(v.size):
        d = np.zeros(v.size)
        d[j] = eps
        g[j] = (fun(v + d) - fun(v - d)) / (2 * eps)
    return g


def manipulator_normal_form(params: ManipulatorParams) -> NormalForm:
    """The manipulator in the form of section 4.2, from `manipulator_dynamics`.

    φ(z, x) = f_z2(z, x, u) (independent of u); a(x, u) = f_x2 with z1 = 0;
    c_σ = ∂f_x2/∂z1 = k/J_r (f_x2 is affine in z1)."""
    f = manipulator_dynamics

    def phi(z, x):
        return f(np.array([z[0], z[1], x[0], x[1]]), 0.0, params)[1]

    def a(x, u):
        return f(np.array([0.0, 0.0, x[0], x[1]]), u, params)[3]

    c_sigma = float(
        f(np.array([1.0, 0.0, 0.0, 0.0]), 0.0, params)[3]
        - f(np.zeros(4), 0.0, params)[3]
    )

    def phi_gradient(z, x):
        A, _ = manipulator_jacobians([z[0], z[1], x[0], x[1]], 0.0, params)
        return A[1]

    def a_gradient(x, u):
        A, B = manipulator_jacobians([0.0, 0.0, x[0], x[1]], u, params)
        return np.array([A[3, 2], A[3, 3], B[3, 0]])

    return NormalForm(
        r=2,
        phi=phi,
        a=a,
        c_sigma=c_sigma,
        phi_gradient=phi_gradient,
        a_gradient=a_gradient,
    )


def saturate(v, level: float):
    """sat(v) = min(max(v, −level), level) for floats and symbolic Expressions."""
    if math.isinf(level):
        return v
    if isinstance(v, (Expression, Variable)):
        return sym_min(sym_max(v, -level), level)
    return min(max(v, -level), level)


def _check_hurwitz(name: str, coeffs) -> None:
    c = np.asarray(coeffs, float)
    roots = np.roots(np.concatenate([[1.0], c]))
    if not np.all(np.isfinite(roots)) or np.any(roots.real >= 0):
        poly = " + ".join(
            [f"s^{len(c)}"]
            + [
                f"{v:g}·s^{len(c) - i - 1}" if len(c) - i - 1 > 0 else f"{v:g}"
                for i, v in enumerate(c)
            ]
        )
        raise ValueError(
            f"ObserverConfig.{name} = {list(c)}: the polynomial {poly} is not "
            f"Hurwitz (roots {np.round(roots, 6).tolist()}); all roots must have "
            "negative real part"
        )


def validate_gains(config: ObserverConfig, r: int = 2) -> None:
    config.validate(r)
    _check_hurwitz("alpha", config.alpha)
    _check_hurwitz("beta", config.beta)


def designed_eigenvalues(config: ObserverConfig):
    """(EHGO, HGO) designed eigenvalues: roots(β)/e², roots(α)/e."""
    e = config.e
    ehgo = np.roots(np.concatenate([[1.0], config.beta])) / e**2
    hgo = np.roots(np.concatenate([[1.0], config.alpha])) / e
    return ehgo, hgo


def injection_matrices(config: ObserverConfig):
    """The output-injection chains: EHGO A − H C (r+1 × r+1) and HGO (2×2)."""
    e = config.e
    beta = np.asarray(config.beta, float)
    r1 = len(beta)
    ME = np.diag(np.ones(r1 - 1), 1)
    ME[:, 0] = -beta / e ** (2 * np.arange(1, r1 + 1))
    alpha = np.asarray(config.alpha, float)
    MH = np.array([[-alpha[0] / e, 1.0], [-alpha[1] / e**2, 0.0]])
    return ME, MH


class ExtendedHighGainObserver(LeafSystem):
    """EHGO + HGO of section 4.2 as a continuous-state Drake system."""

    def __init__(
        self,
        normal_form: NormalForm,
        config: ObserverConfig,
        name: str | None = None,
    ):
        LeafSystem.__init__(self)
        if not isinstance(config, ObserverConfig):
            raise ValueError(
                "ExtendedHighGainObserver: config must be an ObserverConfig, got "
                f"{type(config).__name__}"
            )
        if not isinstance(normal_form, NormalForm):
            raise ValueError(
                "ExtendedHighGainObserver: normal_form must be a NormalForm, got "
                f"{type(normal_form).__name__}"
            )
        r = int(normal_form.r)
        if r < 1:
            raise ValueError(f"NormalForm.r = {normal_form.r}: must be >= 1")
        if not np.isfinite(normal_form.c_sigma) or normal_form.c_sigma == 0:
            raise ValueError(
                f"NormalForm.c_sigma = {normal_form.c_sigma}: must be finite and ≠ 0"
            )
        validate_gains(config, r)
        self.nf, self.config, self.r = normal_form, config, r
        e = config.e
        self._H0 = np.array([config.alpha[0] / e, config.alpha[1] / e**2])
        self._H1 = np.array([config.beta[i] / e ** (2 * (i + 1)) for i in range(r)])
        self._H2 = config.beta[r] / e ** (2 * (r + 1))
        if config.sat_x is not None:
            sat_x = [float(v) for v in config.sat_x]
        else:
            sat_x = ([config.sat_x1, config.sat_x2] + [np.inf] * max(0, r - 2))[:r]
        self._sat_out = np.array([config.sat_z1, config.sat_z2, *sat_x])
        self._u_port = self.DeclareVectorInputPort("observed_system_input", 1)
        self._y_port = self.DeclareVectorInputPort("observed_system_output", 1)
        self.DeclareContinuousState(r + 3)
        self._xhat_port = self.DeclareVectorOutputPort(
            "estimated_state",
            2 + r,
            self._calc_estimate,
            prerequisites_of_calc={self.xc_ticket()},
        )
        self._raw_port = self.DeclareVectorOutputPort(
            "observer_state",
            r + 3,
            self._calc_raw,
            prerequisites_of_calc={self.xc_ticket()},
        )
        self.set_name(V.system_name(type(self).__name__, name, "observer"))

    # ---------------------------------------------------------------- ports
    def get_input_port_observed_system_input(self):
        return self._u_port

    def get_input_port_observed_system_output(self):
        return self._y_port

    def get_output_port_estimated_state(self):
        return self._xhat_port

    def get_output_port_observer_state(self):
        return self._raw_port

    # ------------------------------------------------------------ equations
    def derivatives(self, w, u: float, y: float) -> np.ndarray:
        """(ẑ, x̂, σ̂)' for observer state w, input u and output y."""
        cfg, nf, r = self.config, self.nf, self.r
        z = w[0:2]
        x = w[2 : 2 + r]
        sigma = w[2 + r]
        innov_z = saturate(sigma, cfg.sat_sigma) / nf.c_sigma - z[0]
        innov_y = y - x[0]
        d = [z[1] + self._H0[0] * innov_z, nf.phi(z, x) + self._H0[1] * innov_z]
        for i in range(r - 1):
            d.append(x[i + 1] + self._H1[i] * innov_y)
        d.append(sigma + nf.a(x, u) + self._H1[r - 1] * innov_y)
        d.append(nf.c_sigma * saturate(z[1], cfg.sat_z2) + self._H2 * innov_y)
        return np.array(d)

    def jacobians(self, w, u: float, y: float):
        """Analytic (∂w'/∂w, ∂w'/∂u, ∂w'/∂y) of `derivatives` (a saturated
        signal has zero derivative while it saturates)."""
        cfg, nf, r = self.config, self.nf, self.r
        nw = r + 3
        z, x, sigma = w[0:2], w[2 : 2 + r], w[2 + r]
        ds = 1.0 if abs(sigma) < cfg.sat_sigma else 0.0
        dz2 = 1.0 if abs(z[1]) < cfg.sat_z2 else 0.0
        J = np.zeros((nw, nw))
        Ju = np.zeros(nw)
        Jy = np.zeros(nw)
        # innov_z = sat(σ)/c − z1 ; innov_y = y − x1
        dinnov_z = np.zeros(nw)
        dinnov_z[0] = -1.0
        dinnov_z[2 + r] = ds / nf.c_sigma
        dinnov_y = np.zeros(nw)
        dinnov_y[2] = -1.0
        J[0, 1] = 1.0
        J[0] += self._H0[0] * dinnov_z
        J[1, : 2 + r] = nf.grad_phi(z, x)
        J[1] += self._H0[1] * dinnov_z
        for i in range(r - 1):
            J[2 + i, 3 + i] = 1.0
            J[2 + i] += self._H1[i] * dinnov_y
            Jy[2 + i] = self._H1[i]
        ga = nf.grad_a(x, u)
        J[1 + r, 2 : 2 + r] += ga[:r]
        J[1 + r, 2 + r] += 1.0
        J[1 + r] += self._H1[r - 1] * dinnov_y
        Ju[1 + r] = ga[r]
        Jy[1 + r] = self._H1[r - 1]
        J[2 + r, 1] = nf.c_sigma * dz2
        J[2 + r] += self._H2 * dinnov_y
        Jy[2 + r] = self._H2
        return J, Ju, Jy

    def internal_state(self, w) -> np.ndarray:
        """The continuous state for observer state w (the same coordinates)."""
        return np.asarray(w, float).copy()

    def observer_state(self, internal) -> np.ndarray:
        return np.asarray(internal, float).copy()

    def set_observer_state(self, context, w) -> None:
        """Writes observer state w = (ẑ, x̂, σ̂) into this system's context."""
        context.SetContinuousState(self.internal_state(w))

    def raw_peak(self, internal_abs) -> np.ndarray:
        """|observer state| from |continuous state| (w = c·sinh(s) is odd
        and monotone, so peaks map to peaks)."""
        return np.abs(self.observer_state(internal_abs))

    def saturated_estimate(self, w) -> np.ndarray:
        """(sat ẑ, sat x̂): what the controller sees (floats or Expressions)."""
        return np.array([saturate(w[i], self._sat_out[i]) for i in range(2 + self.r)])

    def DoCalcTimeDerivatives(self, context, derivatives):
        w = context.get_continuous_state_vector().CopyToVector()
        u = self._u_port.Eval(context)[0]
        y = self._y_port.Eval(context)[0]
        derivatives.get_mutable_vector().SetFromVector(self.derivatives(w, u, y))

    def _calc_estimate(self, context, output: BasicVector):
        w = context.get_continuous_state_vector().CopyToVector()
        output.SetFromVector(self.saturated_estimate(w))

    def _calc_raw(self, context, output: BasicVector):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    # -------------------------------------------------------------- checks
    def error_dynamics_matrix(self) -> np.ndarray:
        """∂(observer')/∂w at the origin (u = y = 0): with an exact model and
        inactive saturations this is the linearised estimation-error dynamics
        (ε' = f(X) − G(X_ext − ε, y) ⇒ ∂ε'/∂ε = ∂G/∂w)."""
        return self.jacobians(np.zeros(self.r + 3), 0.0, 0.0)[0]

    def error_eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.error_dynamics_matrix())


PEAKING_SCALES = (10.0, 1000.0)
"""Default scales c of the observer's peaking coordinates w = c·sinh(s),
(x̂_2..x̂_r, σ̂): chosen by measurement against the scipy reference
(benchmarks/integrators.py) on the Table 4.1 loop."""


def _expr(e) -> Expression:
    return e if isinstance(e, Expression) else Expression(e)


class SymbolicExtendedHighGainObserver(Diagram):
    """The same observer evaluated in C++: its equations are generated once as
    Drake symbolic expressions from `ExtendedHighGainObserver.derivatives`
    (the one implementation) and run in a SymbolicVectorSystem. Same ports
    and accessors as `ExtendedHighGainObserver`; ~30x cheaper per
    derivative evaluation, which is what the stiff integration needs."""

    def __init__(
        self,
        normal_form: NormalForm,
        config: ObserverConfig,
        name: str | None = None,
        peaking_scales: tuple[float, float] | None = PEAKING_SCALES,
    ):
        Diagram.__init__(self)
        self.reference = ExtendedHighGainObserver(normal_form, config, name)
        r = self.reference.r
        self.nf, self.config, self.r = normal_form, config, r
        # Internal coordinates for the states that peak (x̂_2..x̂_r, σ̂): the
        # exact change of variables w = c·sinh(s). Drake's error control is
        # absolute (IntegratorBase::CalcStateChangeNorm; its weights are not
        # settable from Python); in s it is absolute (≈ c·accuracy) for
        # |w| ≲ c and relative while w peaks (σ̂ reaches ~2e6 at e = 0.01,
        # where an absolute 1e-5 forced 1e-9 s steps).
        # peaking_scales = (c for x̂_2..x̂_r, c for σ̂); None: raw states.
        self.peaking_scale = np.full(r + 3, np.nan)
        if peaking_scales is not None:
            c_x, c_sigma = (float(v) for v in peaking_scales)
            if not (c_x > 0 and c_sigma > 0 and math.isfinite(c_x * c_sigma)):
                raise ValueError(
                    f"peaking_scales = {peaking_scales!r}: must be two positive "
                    "finite numbers, or None"
                )
            self.peaking_scale[3 : 2 + r] = c_x
            self.peaking_scale[2 + r] = c_sigma
        sv = np.array([Variable(f"s{i}") for i in range(r + 3)])
        w = np.array(
            [
                sv[i] if np.isnan(c) else c * sym_sinh(sv[i])
                for i, c in enumerate(self.peaking_scale)
            ]
        )
        u, y = Variable("u"), Variable("y")
        dyn_w = self.reference.derivatives(w, u, y)
        dyn = np.array(
            [
                dyn_w[i] if np.isnan(c) else dyn_w[i] / (c * sym_cosh(sv[i]))
                for i, c in enumerate(self.peaking_scale)
            ]
        )
        out = np.concatenate([self.reference.saturated_estimate(w), w])
        w = sv
        b = DiagramBuilder()
        mux = b.AddSystem(Multiplexer([1, 1]))
        svs = b.AddSystem(
            SymbolicVectorSystem(
                state=w,
                input=[u, y],
                dynamics=[_expr(e) for e in dyn],
                output=[_expr(e) for e in out],
            )
        )
        svs.set_name("observer_equations")
        demux = b.AddSystem(Demultiplexer([2 + r, r + 3]))
        b.Connect(mux.get_output_port(0), svs.get_input_port())
        b.Connect(svs.get_output_port(), demux.get_input_port(0))
        self._u_port = b.ExportInput(mux.get_input_port(0), "observed_system_input")
        self._y_port = b.ExportInput(mux.get_input_port(1), "observed_system_output")
        self._xhat_port = b.ExportOutput(demux.get_output_port(0), "estimated_state")
        self._raw_port = b.ExportOutput(demux.get_output_port(1), "observer_state")
        b.BuildInto(self)
        self.set_name(V.system_name(type(self).__name__, name, "observer"))

    def get_input_port_observed_system_input(self):
        return self.get_input_port(self._u_port)

    def get_input_port_observed_system_output(self):
        return self.get_input_port(self._y_port)

    def get_output_port_estimated_state(self):
        return self.get_output_port(self._xhat_port)

    def get_output_port_observer_state(self):
        return self.get_output_port(self._raw_port)

    def internal_state(self, w) -> np.ndarray:
        """The continuous state (internal coordinates) for observer state w."""
        w = np.asarray(w, float).copy()
        m = ~np.isnan(self.peaking_scale)
        w[m] = np.arcsinh(w[m] / self.peaking_scale[m])
        return w

    def observer_state(self, internal) -> np.ndarray:
        """Observer state (ẑ, x̂, σ̂) from the continuous state."""
        s = np.asarray(internal, float).copy()
        m = ~np.isnan(self.peaking_scale)
        s[m] = self.peaking_scale[m] * np.sinh(s[m])
        return s

    def set_observer_state(self, context, w) -> None:
        """Writes observer state w = (ẑ, x̂, σ̂) into this system's context."""
        context.SetContinuousState(self.internal_state(w))

    def raw_peak(self, internal_abs) -> np.ndarray:
        """|observer state| from |continuous state| (w = c·sinh(s) is odd
        and monotone, so peaks map to peaks)."""
        return np.abs(self.observer_state(internal_abs))

    # The analysis helpers of the reference implementation.
    def derivatives(self, w, u, y):
        return self.reference.derivatives(w, u, y)

    def jacobians(self, w, u, y):
        return self.reference.jacobians(w, u, y)

    def saturated_estimate(self, w):
        return self.reference.saturated_estimate(w)


def time_scale_separation(config: ObserverConfig, plant_rate: float) -> dict:
    """Designed EHGO and HGO eigenvalues and whether |EHGO| > |HGO| > plant.

    plant_rate: the plant's fastest natural rate [rad/s], e.g.
    max |λ(A)| of the linearisation."""
    ehgo, hgo = designed_eigenvalues(config)
    slowest_ehgo = float(np.min(np.abs(ehgo)))
    fastest_hgo = float(np.max(np.abs(hgo)))
    slowest_hgo = float(np.min(np.abs(hgo)))
    return {
        "ehgo": ehgo,
        "hgo": hgo,
        "slowest_ehgo": slowest_ehgo,
        "fastest_hgo": fastest_hgo,
        "slowest_hgo": slowest_hgo,
        "plant_rate": float(plant_rate),
        "separated": slowest_ehgo > fastest_hgo and slowest_hgo > plant_rate,
    }
