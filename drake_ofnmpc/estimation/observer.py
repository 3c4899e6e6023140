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

import numpy as np
from pydrake.symbolic import Expression, Variable
from pydrake.symbolic import cos as sym_cos
from pydrake.symbolic import cosh as sym_cosh
from pydrake.symbolic import exp as sym_exp
from pydrake.symbolic import max as sym_max
from pydrake.symbolic import min as sym_min
from pydrake.symbolic import sin as sym_sin
from pydrake.symbolic import sinh as sym_sinh
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Adder,
    Demultiplexer,
    MatrixGain,
    Multiplexer,
    Saturation,
    SymbolicVectorSystem,
)

from .. import validation as V
from ..models.flexible_joint import ManipulatorParams
from ..models.interface import NormalForm
from .config import ObserverConfig


def manipulator_normal_form(params: ManipulatorParams) -> NormalForm:
    """The manipulator in the normal form of section 4.2.

    Derived from its one model (``flexible_joint_model(params).normal_form()``):
    φ(z, x) = f_z2, a(x, u) = f_x2 with z1 = 0, c_σ = ∂f_x2/∂z1 = k/J_r
    (f_x2 is affine in z1).

    Parameters
    ----------
    params : ManipulatorParams
        The manipulator's parameters.

    Returns
    -------
    NormalForm
        Its normal form.
    """
    from ..models.flexible_joint import flexible_joint_model

    return flexible_joint_model(params).normal_form()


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


def saturate_vector(v, levels):
    """sat applied entry by entry, each with its own level."""
    return np.array(
        [saturate(x, lv) for x, lv in zip(v, levels)],
        dtype=object
        if any(isinstance(x, (Expression, Variable)) for x in v)
        else float,
    )


def validate_gains(config: ObserverConfig, r: int = 2, m: int = 1) -> None:
    config.validate(r, m)
    _check_hurwitz("alpha", config.alpha)
    _check_hurwitz("beta", config.beta)


def designed_eigenvalues(config: ObserverConfig):
    """The designed eigenvalues of one channel of an observer.

    Every channel has the same.

    Parameters
    ----------
    config : ObserverConfig
        The observer's settings.

    Returns
    -------
    ehgo : numpy.ndarray
        roots(β)/e², the EHGO's (docs/theory.md §4).
    hgo : numpy.ndarray
        roots(α)/e, the HGO's.
    """
    e = config.e
    ehgo = np.roots(np.concatenate([[1.0], config.beta])) / e**2
    hgo = np.roots(np.concatenate([[1.0], config.alpha])) / e
    return ehgo, hgo


def injection_matrices(config: ObserverConfig):
    """One channel's output-injection chains: EHGO A − H C (r+1 × r+1) and
    HGO (2×2)."""
    e = config.e
    beta = np.asarray(config.beta, float)
    r1 = len(beta)
    ME = np.diag(np.ones(r1 - 1), 1)
    ME[:, 0] = -beta / e ** (2 * np.arange(1, r1 + 1))
    alpha = np.asarray(config.alpha, float)
    MH = np.array([[-alpha[0] / e, 1.0], [-alpha[1] / e**2, 0.0]])
    return ME, MH


def saturation_levels(config: ObserverConfig, r: int, m: int = 1) -> np.ndarray:
    """The level of every observer state (ẑ1, ẑ2, x̂1, …, x̂_r, σ̂; each
    block m wide): `config.saturation` if given, else the per-channel
    levels sat_z1, sat_z2, sat_x (or sat_x1, sat_x2), sat_sigma."""
    if config.saturation is not None:
        return np.array([float(v) for v in config.saturation])
    if config.sat_x is not None:
        sat_x = [float(v) for v in config.sat_x]
    else:
        sat_x = ([config.sat_x1, config.sat_x2] + [np.inf] * max(0, r - 2))[:r]
    per_block = [config.sat_z1, config.sat_z2, *sat_x, config.sat_sigma]
    return np.repeat(np.array(per_block, float), m)


class ExtendedHighGainObserver(LeafSystem):
    """The extended high-gain and high-gain observers of section 4.2.

    A continuous-state Drake system: one EHGO per output channel, and one HGO
    on the internal state z (docs/theory.md §4).

    Parameters
    ----------
    normal_form : NormalForm
        The plant's normal form (r, m, φ, a, C_σ).
    config : ObserverConfig
        e, α, β, saturation levels and initial estimate, sized for it.
    name : str or None
        The system's name; None: 'observer'.

    Raises
    ------
    ValueError
        A config that does not fit the normal form, the field named.
    """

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
        m = int(normal_form.m)
        if m < 1:
            raise ValueError(f"NormalForm.m = {normal_form.m}: must be >= 1")
        try:
            C = normal_form.C
        except ValueError:
            raise ValueError(
                f"NormalForm.c_sigma = {V.show(normal_form.c_sigma)}: must be an "
                f"{m}×{m} matrix (a number for m = 1)"
            ) from None
        if (
            not np.all(np.isfinite(C))
            or np.linalg.matrix_rank(C) < m
            or np.linalg.cond(C) > 1e12
        ):
            raise ValueError(
                f"NormalForm.c_sigma = {V.show(C.tolist())}: must be finite and "
                "invertible (σ = C_σ z1 must determine z1)"
            )
        validate_gains(config, r, m)
        self.nf, self.config, self.r, self.m = normal_form, config, r, m
        self.n_state = m * (r + 3)
        """Size of the observer state (ẑ, x̂, σ̂)."""
        self._C = C
        diag = np.allclose(C, np.diag(np.diag(C)), rtol=0.0, atol=0.0)
        self._c_diag = np.diag(C).copy() if diag else None
        self._C_inv = np.linalg.inv(C)
        e = config.e
        self._H0 = np.array([config.alpha[0] / e, config.alpha[1] / e**2])
        self._H1 = np.array([config.beta[i] / e ** (2 * (i + 1)) for i in range(r)])
        self._H2 = config.beta[r] / e ** (2 * (r + 1))
        sat = saturation_levels(config, r, m)
        self._sat_out = sat[: m * (2 + r)]
        self._sat_z2 = sat[m : 2 * m]
        self._sat_sigma = sat[m * (2 + r) :]
        self._u_port = self.DeclareVectorInputPort("observed_system_input", m)
        self._y_port = self.DeclareVectorInputPort("observed_system_output", m)
        # the default Context holds the config's initial estimate
        initial = self._checked_state(config.initial_state(r, m))
        self.DeclareContinuousState(BasicVector(initial))
        self._xhat_port = self.DeclareVectorOutputPort(
            "estimated_state",
            m * (2 + r),
            self._calc_estimate,
            prerequisites_of_calc={self.xc_ticket()},
        )
        self._raw_port = self.DeclareVectorOutputPort(
            "observer_state",
            self.n_state,
            self._calc_raw,
            prerequisites_of_calc={self.xc_ticket()},
        )
        self.set_name(V.system_name(type(self).__name__, name, "observer"))

    def Clone(self):
        """A new observer of the same normal form, configuration and name
        (pydrake's Clone of a Python system returns a wrapper without the
        port accessors)."""
        return type(self)(self.nf, dataclasses.replace(self.config), self.get_name())

    # ---------------------------------------------------------------- ports
    def get_input_port_observed_system_input(self):
        """The input port of the plant's input u (m wide)."""
        return self._u_port

    def get_input_port_observed_system_output(self):
        """The input port of the measured output y (m wide)."""
        return self._y_port

    def get_output_port_estimated_state(self):
        """The output port of the saturated estimate X̂ = (sat ẑ, sat x̂), what the controller reads."""
        return self._xhat_port

    def get_output_port_observer_state(self):
        """The output port of the raw observer state (ẑ, x̂, σ̂), unsaturated."""
        return self._raw_port

    # ------------------------------------------------------------ equations
    def _virtual_output(self, sigma_sat):
        """C_σ⁻¹ sat(σ̂): the HGO's measurement of z1."""
        if self._c_diag is not None:
            return np.array([s / c for s, c in zip(sigma_sat, self._c_diag)])
        return self._C_inv @ sigma_sat

    def _sigma_drive(self, z2_sat):
        """C_σ sat(ẑ2): σ̂'s model term (σ' = C_σ z1' = C_σ z2)."""
        if self._c_diag is not None:
            return np.array([c * s for s, c in zip(z2_sat, self._c_diag)])
        return self._C @ z2_sat

    def derivatives(self, w, u, y) -> np.ndarray:
        """The observer's right-hand side.

        Parameters
        ----------
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).
        u : array_like
            The plant's input, shape (m,).
        y : array_like
            The measured output, shape (m,).

        Returns
        -------
        numpy.ndarray
            (ẑ, x̂, σ̂)', of the arguments' scalar type (floats or symbolic
            Expressions).
        """
        nf, r, m = self.nf, self.r, self.m
        w = np.asarray(w).reshape(-1)
        u = np.asarray(u).reshape(-1)
        y = np.asarray(y).reshape(-1)
        z1, z2 = w[0:m], w[m : 2 * m]
        x = w[2 * m : (2 + r) * m]
        sigma = w[(2 + r) * m :]
        innov_z = self._virtual_output(saturate_vector(sigma, self._sat_sigma)) - z1
        innov_y = y - x[0:m]
        phi = np.asarray(nf.phi(w[: 2 * m], x)).reshape(-1)
        a = np.asarray(nf.a(x, u)).reshape(-1)
        d = [z2 + self._H0[0] * innov_z, phi + self._H0[1] * innov_z]
        for i in range(r - 1):
            d.append(x[(i + 1) * m : (i + 2) * m] + self._H1[i] * innov_y)
        d.append(sigma + a + self._H1[r - 1] * innov_y)
        d.append(
            self._sigma_drive(saturate_vector(z2, self._sat_z2)) + self._H2 * innov_y
        )
        return np.concatenate(d)

    def jacobians(self, w, u, y):
        """The analytic Jacobians of `derivatives`.

        A saturated signal has zero derivative while it saturates.

        Parameters
        ----------
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).
        u : array_like
            The plant's input, shape (m,).
        y : array_like
            The measured output, shape (m,).

        Returns
        -------
        dw, du, dy : numpy.ndarray
            ∂w'/∂w, ∂w'/∂u, ∂w'/∂y, of shapes (n_w, n_w), (n_w, m), (n_w, m).
        """
        nf, r, m = self.nf, self.r, self.m
        nw = self.n_state
        w = np.asarray(w, float).reshape(-1)
        u = np.asarray(u, float).reshape(-1)
        I = np.eye(m)
        Z1, Z2 = slice(0, m), slice(m, 2 * m)

        def X(i):  # block x_{i+1}, i = 0 … r − 1
            return slice((2 + i) * m, (3 + i) * m)

        S = slice((2 + r) * m, nw)
        z2, x, sigma = w[Z2], w[2 * m : (2 + r) * m], w[S]
        ds = (np.abs(sigma) < self._sat_sigma).astype(float)
        dz2 = (np.abs(z2) < self._sat_z2).astype(float)
        J = np.zeros((nw, nw))
        Ju = np.zeros((nw, m))
        Jy = np.zeros((nw, m))
        # innov_z = C⁻¹ sat(σ) − z1 ; innov_y = y − x_1
        dinnov_z = np.zeros((m, nw))
        dinnov_z[:, Z1] = -I
        dinnov_z[:, S] = self._C_inv * ds[None, :]
        dinnov_y = np.zeros((m, nw))
        dinnov_y[:, X(0)] = -I
        J[Z1, Z2] = I
        J[Z1] += self._H0[0] * dinnov_z
        J[Z2, : (2 + r) * m] = nf.grad_phi(w[: 2 * m], x)
        J[Z2] += self._H0[1] * dinnov_z
        for i in range(r - 1):
            J[X(i), X(i + 1)] = I
            J[X(i)] += self._H1[i] * dinnov_y
            Jy[X(i)] = self._H1[i] * I
        ga = nf.grad_a(x, u)
        J[X(r - 1), 2 * m : (2 + r) * m] += ga[:, : r * m]
        J[X(r - 1), S] += I
        J[X(r - 1)] += self._H1[r - 1] * dinnov_y
        Ju[X(r - 1)] = ga[:, r * m :]
        Jy[X(r - 1)] = self._H1[r - 1] * I
        J[S, Z2] = self._C * dz2[None, :]
        J[S] += self._H2 * dinnov_y
        Jy[S] = self._H2 * I
        return J, Ju, Jy

    def internal_state(self, w) -> np.ndarray:
        """The continuous state that holds an observer state.

        Parameters
        ----------
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).

        Returns
        -------
        numpy.ndarray
            The continuous state (here the same coordinates).
        """
        return self._checked_state(w).copy()

    def _checked_state(self, w) -> np.ndarray:
        w = np.asarray(w, float).reshape(-1)
        if w.size != self.n_state:
            raise ValueError(
                f"{type(self).__name__}: observer state has {w.size} entries, must have "
                f"{self.n_state} (ẑ1, ẑ2, x̂1, …, x̂_r, σ̂; each {self.m} wide)"
            )
        return w

    def observer_state(self, internal) -> np.ndarray:
        """The observer state a continuous state holds.

        Parameters
        ----------
        internal : array_like
            The continuous state.

        Returns
        -------
        numpy.ndarray
            (ẑ, x̂, σ̂) (here the same coordinates).
        """
        return np.asarray(internal, float).copy()

    def set_observer_state(self, context, w) -> None:
        """Writes an observer state into a context.

        Parameters
        ----------
        context : pydrake.systems.framework.Context
            This system's context.
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).
        """
        context.SetContinuousState(self.internal_state(w))

    def raw_peak(self, internal_min, internal_max) -> np.ndarray:
        """The peak |observer state| over a range of continuous states.

        Parameters
        ----------
        internal_min, internal_max : array_like
            The least and the greatest value of each continuous state.

        Returns
        -------
        numpy.ndarray
            The peak |value| of each entry of (ẑ, x̂, σ̂).
        """
        return np.maximum(np.abs(internal_min), np.abs(internal_max))

    def saturated_estimate(self, w) -> np.ndarray:
        """What the controller sees: the saturated estimate.

        Parameters
        ----------
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).

        Returns
        -------
        numpy.ndarray
            (sat ẑ, sat x̂), of w's scalar type (floats or Expressions).
        """
        k = self.m * (2 + self.r)
        return saturate_vector(np.asarray(w).reshape(-1)[:k], self._sat_out)

    def DoCalcTimeDerivatives(self, context, derivatives):
        w = context.get_continuous_state_vector().CopyToVector()
        u = self._u_port.Eval(context)
        y = self._y_port.Eval(context)
        derivatives.get_mutable_vector().SetFromVector(self.derivatives(w, u, y))

    def _calc_estimate(self, context, output: BasicVector):
        w = context.get_continuous_state_vector().CopyToVector()
        output.SetFromVector(self.saturated_estimate(w))

    def _calc_raw(self, context, output: BasicVector):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    # -------------------------------------------------------------- checks
    def error_dynamics_matrix(self) -> np.ndarray:
        """∂(observer')/∂w at the origin (u = y = 0).

        With an exact model and inactive saturations this is the linearised
        estimation-error dynamics (ε' = f(X) − G(X_ext − ε, y) ⇒ ∂ε'/∂ε = ∂G/∂w).

        Returns
        -------
        numpy.ndarray
            Shape (n_w, n_w).
        """
        zero = np.zeros(self.m)
        return self.jacobians(np.zeros(self.n_state), zero, zero)[0]

    def error_eigenvalues(self) -> np.ndarray:
        """The eigenvalues of `error_dynamics_matrix`.

        Returns
        -------
        numpy.ndarray
            Complex, shape (n_w,); compare with `designed_eigenvalues`.
        """
        return np.linalg.eigvals(self.error_dynamics_matrix())


PEAKING_SCALES = (10.0, 1000.0)
"""Default scales c of the observer's peaking coordinates w = c·sinh(s),
(x̂_2..x̂_r, σ̂): chosen by measurement against the scipy reference
(benchmarks/integrators.py) on the Table 4.1 loop."""


def _expr(e) -> Expression:
    return e if isinstance(e, Expression) else Expression(e)


def _modal_expressions(modes, m: int, t, resp):
    """The transient M(τ) d of `NoiseModes` as Expressions of time t and the
    response vector [t_k, n_k, d, q∞] (estimation/held_noise.py), then q∞:
    ξ = T (q∞ + M(τ) d) and ξ' = T Λ M(τ) d, Λ = `modes.Ab`."""
    n = modes.n
    tau = t - resp[0]
    d = resp[1 + m : 1 + m + n]
    tr = [None] * n
    for j, a, b in modes.blocks:
        ea = sym_exp(a * tau)
        if b == 0.0:
            tr[j] = ea * d[j]
        else:
            c, s = sym_cos(b * tau), sym_sin(b * tau)
            tr[j] = ea * (c * d[j] + s * d[j + 1])
            tr[j + 1] = ea * (-s * d[j] + c * d[j + 1])
    return [*tr, *resp[1 + m + n :]]


class SymbolicExtendedHighGainObserver(Diagram):
    """The same observer evaluated in C++.

    Its equations are generated once as Drake symbolic expressions from
    `ExtendedHighGainObserver.derivatives` (the one implementation) and run
    in a SymbolicVectorSystem. Same ports and accessors as
    `ExtendedHighGainObserver`; ~30x cheaper per derivative evaluation, which
    is what the stiff integration needs.

    Its continuous state s is in internal coordinates, w = g(s + s₀) with g
    the identity or c·sinh (peaking states) and s₀ = g⁻¹(the config's
    initial estimate), so that the default Context holds the initial
    estimate (s = 0). Read and write the estimate with `observer_state`,
    `set_observer_state`, never the continuous state directly.

    Parameters
    ----------
    normal_form : NormalForm
        As `ExtendedHighGainObserver`.
    config : ObserverConfig
        As `ExtendedHighGainObserver`.
    name : str or None
        As `ExtendedHighGainObserver`.
    peaking_scales : tuple of float or None
        The scales c of the peaking coordinates (x̂_2..x̂_r, σ̂); None: none.
    held_noise : HeldNoise or None
        Noise added to y, split off in closed form (w = v + ξ(t)).
    """

    def __init__(
        self,
        normal_form: NormalForm,
        config: ObserverConfig,
        name: str | None = None,
        peaking_scales: tuple[float, float] | None = PEAKING_SCALES,
        held_noise=None,
    ):
        Diagram.__init__(self)
        self._args = (normal_form, config, name, peaking_scales, held_noise)
        self.reference = ExtendedHighGainObserver(normal_form, config, name)
        ref = self.reference
        r, m, nw = ref.r, ref.m, ref.n_state
        self.nf, self.config, self.r, self.m = normal_form, config, r, m
        self.n_state = nw
        # Internal coordinates for the states that peak (x̂_2..x̂_r, σ̂): the
        # exact change of variables w = c·sinh(s). Drake's error control is
        # absolute (IntegratorBase::CalcStateChangeNorm; its weights are not
        # settable from Python); in s it is absolute (≈ c·accuracy) for
        # |w| ≲ c and relative while w peaks (σ̂ reaches ~2e6 at e = 0.01,
        # where an absolute 1e-5 forced 1e-9 s steps).
        # peaking_scales = (c for x̂_2..x̂_r, c for σ̂); None: raw states.
        self.peaking_scale = np.full(nw, np.nan)
        if peaking_scales is not None:
            try:
                c_x, c_sigma = (float(v) for v in peaking_scales)
            except (TypeError, ValueError):
                c_x = c_sigma = math.nan
            if not (c_x > 0 and c_sigma > 0 and math.isfinite(c_x * c_sigma)):
                raise ValueError(
                    f"peaking_scales = {peaking_scales!r}: must be two positive "
                    "finite numbers, or None"
                )
            self.peaking_scale[3 * m : (2 + r) * m] = c_x
            self.peaking_scale[(2 + r) * m :] = c_sigma
        self._scaled = ~np.isnan(self.peaking_scale)
        # s₀ = g⁻¹(initial estimate): the default Context (s = 0) holds it
        self._offset = self._g_inverse(
            ref._checked_state(config.initial_state(ref.r, ref.m))
        )
        sv = np.array([Variable(f"s{i}") for i in range(nw)])
        arg = [sv[i] + o if o != 0.0 else sv[i] for i, o in enumerate(self._offset)]
        w = np.array(
            [
                arg[i] if np.isnan(c) else c * sym_sinh(arg[i])
                for i, c in enumerate(self.peaking_scale)
            ]
        )
        u = np.array([Variable(f"u{i}") for i in range(m)])
        y = np.array([Variable(f"y{i}") for i in range(m)])
        b = DiagramBuilder()
        self.noise = None
        if held_noise is None:
            with np.errstate(all="ignore"):  # numpy's object loops warn spuriously
                dyn_w = ref.derivatives(w, u, y)
            out = np.concatenate([ref.saturated_estimate(w), w])
            mux = b.AddSystem(Multiplexer([m, m]))
            svs = b.AddSystem(
                SymbolicVectorSystem(
                    state=sv,
                    input=[*u, *y],
                    dynamics=[_expr(e) for e in self._internal_rates(dyn_w, arg)],
                    output=[_expr(e) for e in out],
                )
            )
            svs.set_name("observer_equations")
            b.Connect(mux.get_output_port(0), svs.get_input_port())
            demux = b.AddSystem(Demultiplexer([(2 + r) * m, nw]))
            b.Connect(svs.get_output_port(), demux.get_input_port(0))
            est_port, raw_port = demux.get_output_port(0), demux.get_output_port(1)
        else:
            mux, est_port, raw_port = self._build_split(b, held_noise, sv, arg, w, u, y)
        mux.set_name("observer_inputs")
        self._u_port = b.ExportInput(mux.get_input_port(0), "observed_system_input")
        self._y_port = b.ExportInput(mux.get_input_port(1), "observed_system_output")
        self._xhat_port = b.ExportOutput(est_port, "estimated_state")
        self._raw_port = b.ExportOutput(raw_port, "observer_state")
        b.BuildInto(self)
        self.set_name(V.system_name(type(self).__name__, name, "observer"))

    def _build_split(self, b, held_noise, sv, arg, w, u, y):
        """The observer as w = v + ξ(t) (estimation/held_noise.py), all in
        C++ but for the noise samples' update:

            noise response ─► clock: (ξ(t), ξ'(t)) ─┬─► equations: v' = F(v + ξ, u, y + n) − ξ'
                                                    └─► w = v + ξ ─► sat ─► estimated_state

        The clock carries one constant dummy state: Drake asserts on the
        derivatives of a stateless SymbolicVectorSystem in a continuous
        diagram. Returns (input mux, estimated_state port, observer_state port)."""
        from .held_noise import HeldNoiseResponse, NoiseModes

        ref, r, m, nw = self.reference, self.r, self.m, self.n_state
        J, _, Jy = ref.jacobians(np.zeros(nw), np.zeros(m), np.zeros(m))
        modes = NoiseModes(J, Jy)
        noise = HeldNoiseResponse(held_noise.samples(m), held_noise.period, modes)
        self.noise = b.AddSystem(noise)
        # the equations first: the observer's continuous state is (v, dummy)
        n_in = np.array([Variable(f"n{i}") for i in range(m)])
        xi_in = np.array([Variable(f"xi{i}") for i in range(nw)])
        dxi_in = np.array([Variable(f"dxi{i}") for i in range(nw)])
        w_full = np.array([w[i] + xi_in[i] for i in range(nw)])
        with np.errstate(all="ignore"):  # numpy's object loops warn spuriously
            dyn_w = ref.derivatives(w_full, u, y + n_in) - dxi_in
        self._equations = b.AddSystem(
            SymbolicVectorSystem(
                state=sv,
                input=[*u, *y, *n_in, *xi_in, *dxi_in],
                dynamics=[_expr(e) for e in self._internal_rates(dyn_w, arg)],
                output=[_expr(e) for e in w],  # v, a function of the state
            )
        )
        self._equations.set_name("observer_equations")
        t = Variable("t")
        resp = np.array([Variable(f"r{i}") for i in range(noise.size)])
        clock_out = _modal_expressions(modes, m, t, resp)
        dummy = Variable("clock_dummy")
        clock = b.AddSystem(
            SymbolicVectorSystem(
                time=t,
                state=[dummy],
                input=resp,
                dynamics=[Expression(0.0)],
                output=[_expr(e) for e in clock_out],
            )
        )
        clock.set_name("noise_response_clock")
        b.Connect(noise.GetOutputPort("response"), clock.get_input_port())
        T, TL = modes.T, modes.T @ modes.Ab
        to_xi = b.AddSystem(MatrixGain(np.block([[T, T], [TL, 0.0 * T]])))
        to_xi.set_name("noise_response_modes")  # (ξ, ξ') from (M(τ) d, q∞)
        b.Connect(clock.get_output_port(), to_xi.get_input_port())
        mux = b.AddSystem(Multiplexer([m, m, m, 2 * nw]))
        b.Connect(noise.GetOutputPort("noise"), mux.get_input_port(2))
        b.Connect(to_xi.get_output_port(), mux.get_input_port(3))
        b.Connect(mux.get_output_port(0), self._equations.get_input_port())
        split_xi = b.AddSystem(Demultiplexer([nw, nw]))
        split_xi.set_name("noise_response_split")
        b.Connect(to_xi.get_output_port(), split_xi.get_input_port(0))
        add = b.AddSystem(Adder(2, nw))
        add.set_name("estimate_v_plus_xi")
        b.Connect(self._equations.get_output_port(), add.get_input_port(0))
        b.Connect(split_xi.get_output_port(0), add.get_input_port(1))
        k = (2 + r) * m
        part = b.AddSystem(Demultiplexer([k, m]))
        part.set_name("estimate_part")
        b.Connect(add.get_output_port(), part.get_input_port(0))
        lv = saturation_levels(self.config, r, m)[:k]
        sat = b.AddSystem(Saturation(-lv, lv))
        sat.set_name("estimate_saturation")
        b.Connect(part.get_output_port(0), sat.get_input_port())
        return mux, sat.get_output_port(), add.get_output_port()

    def _internal_rates(self, dyn_w, arg):
        """ds/dt from dw/dt: divided by g'(s + s₀) = c·cosh(s + s₀) for the
        peaking states."""
        return np.array(
            [
                dyn_w[i] if np.isnan(c) else dyn_w[i] / (c * sym_cosh(arg[i]))
                for i, c in enumerate(self.peaking_scale)
            ]
        )

    def Clone(self):
        """A new observer built from the same arguments, with the same name
        (Drake's Clone of a Python Diagram returns a plain Diagram, without
        these accessors and `set_observer_state`)."""
        nf, config, _, scales, noise = self._args
        return type(self)(
            nf, dataclasses.replace(config), self.get_name(), scales, noise
        )

    def get_input_port_observed_system_input(self):
        """The input port of the plant's input u (m wide)."""
        return self.get_input_port(self._u_port)

    def get_input_port_observed_system_output(self):
        """The input port of the measured output y (m wide)."""
        return self.get_input_port(self._y_port)

    def get_output_port_estimated_state(self):
        """The output port of the saturated estimate X̂ = (sat ẑ, sat x̂), what the controller reads."""
        return self.get_output_port(self._xhat_port)

    def get_output_port_observer_state(self):
        """The output port of the raw observer state (ẑ, x̂, σ̂), unsaturated."""
        return self.get_output_port(self._raw_port)

    def _g_inverse(self, w) -> np.ndarray:
        """g⁻¹(w): asinh(w/c) for the peaking states, w for the others."""
        v = np.asarray(w, float).copy()
        k = self._scaled
        v[k] = np.arcsinh(v[k] / self.peaking_scale[k])
        return v

    def internal_state(self, w) -> np.ndarray:
        """The continuous state (internal coordinates) that holds an observer state.

        Parameters
        ----------
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).

        Returns
        -------
        numpy.ndarray
            s with w = g(s + s₀).
        """
        return self._g_inverse(self.reference._checked_state(w)) - self._offset

    def observer_state(self, internal) -> np.ndarray:
        """The observer state a continuous state holds.

        Parameters
        ----------
        internal : array_like
            The continuous state s.

        Returns
        -------
        numpy.ndarray
            (ẑ, x̂, σ̂) = g(s + s₀).
        """
        v = np.asarray(internal, float) + self._offset
        k = self._scaled
        v[k] = self.peaking_scale[k] * np.sinh(v[k])
        return v

    def set_observer_state(self, context, w) -> None:
        """Writes an observer state into a context.

        With held noise, v = w − ξ(t) at the context's time is written.

        Parameters
        ----------
        context : pydrake.systems.framework.Context
            This system's context.
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).
        """
        w = self.reference._checked_state(w)
        if self.noise is None:
            context.SetContinuousState(self.internal_state(w))
            return
        v = w - self.noise.xi(self.GetSubsystemContext(self.noise, context))
        eq = self.GetMutableSubsystemContext(self._equations, context)
        eq.SetContinuousState(self.internal_state(v))

    def raw_peak(self, internal_min, internal_max) -> np.ndarray:
        """The peak |observer state| over a range of continuous states.

        w is monotone in each internal coordinate, so the extremes suffice. With
        held noise the continuous state is v, not w: the run's monitor tracks the
        `observer_state` port instead.

        Parameters
        ----------
        internal_min, internal_max : array_like
            The least and the greatest value of each continuous state.

        Returns
        -------
        numpy.ndarray
            The peak |value| of each entry of (ẑ, x̂, σ̂).
        """
        return np.maximum(
            np.abs(self.observer_state(internal_min)),
            np.abs(self.observer_state(internal_max)),
        )

    def error_eigenvalues(self) -> np.ndarray:
        """`ExtendedHighGainObserver.error_eigenvalues` of the same observer.

        Returns
        -------
        numpy.ndarray
            Complex, shape (n_w,).
        """
        return self.reference.error_eigenvalues()

    def error_dynamics_matrix(self) -> np.ndarray:
        """`ExtendedHighGainObserver.error_dynamics_matrix` of the same observer.

        Returns
        -------
        numpy.ndarray
            Shape (n_w, n_w).
        """
        return self.reference.error_dynamics_matrix()

    # The analysis helpers of the reference implementation.
    def derivatives(self, w, u, y):
        """The observer's right-hand side (`ExtendedHighGainObserver.derivatives`).

        Parameters
        ----------
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).
        u : array_like
            The plant's input, shape (m,).
        y : array_like
            The measured output, shape (m,).

        Returns
        -------
        numpy.ndarray
            (ẑ, x̂, σ̂)'.
        """
        return self.reference.derivatives(w, u, y)

    def jacobians(self, w, u, y):
        """Its Jacobians in w, u and y (`ExtendedHighGainObserver.jacobians`).

        Parameters
        ----------
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).
        u : array_like
            The plant's input, shape (m,).
        y : array_like
            The measured output, shape (m,).

        Returns
        -------
        dw, du, dy : numpy.ndarray
            ∂w'/∂w, ∂w'/∂u, ∂w'/∂y.
        """
        return self.reference.jacobians(w, u, y)

    def saturated_estimate(self, w):
        """The saturated estimate (`ExtendedHighGainObserver.saturated_estimate`).

        Parameters
        ----------
        w : array_like
            Observer state (ẑ, x̂, σ̂), shape (n_w,).

        Returns
        -------
        numpy.ndarray
            (sat ẑ, sat x̂).
        """
        return self.reference.saturated_estimate(w)


def time_scale_separation(config: ObserverConfig, plant_rate: float) -> dict:
    """Whether an observer's time scales are separated from each other and the plant.

    Parameters
    ----------
    config : ObserverConfig
        The observer's settings.
    plant_rate : float
        The plant's fastest natural rate [rad/s], e.g. max |λ(A)| of the
        linearisation.

    Returns
    -------
    dict
        The designed eigenvalues 'ehgo' and 'hgo'; 'slowest_ehgo',
        'fastest_hgo' and 'slowest_hgo' (moduli); 'plant_rate'; and
        'separated': |EHGO| > |HGO| > plant.
    """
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
