"""Quasi-infinite-horizon terminal ingredients (Chen & Allgöwer 1998; docs/theory.md §3).

Offline, for a model f with f(0, 0) = 0:

1. (A, B) = linearisation at the origin (`PredictionModel.jac`, which for
   the manipulator is the same as Drake's `Linearize` of the plant system).
2. K = LQR gain for (A, B, Q, R); A_K = A − BK.
3. κ = kappa_fraction · (−max Re λ(A_K)), so 0 < κ < −max Re λ(A_K).
4. P solves (A_K + κI)'P + P(A_K + κI) = −(Q + K'RK).
5. α = min(α_lin, α_nl), Ω_α = {X : X'PX ≤ α}:
   - α_lin (condition (a)) in closed form: for every constraint row
     |c'X| ≤ d (the input |K_i X| ≤ min(−u_lo,i, u_hi,i) and the state
     bounds |X_j| ≤ x_max_j), max_{X'PX≤α} |c'X| = √(α c'P⁻¹c) ≤ d, so
     α_lin = min_i d_i² / (c_i'P⁻¹c_i) (`certificate.alpha_linear_closed_form`;
     an SDP would give the same number, up to its solver's tolerance).
   - condition (b): with φ(X) = f(X, −KX) − A_K X,
     d/dt X'PX = −X'(Q+K'RK)X − 2κX'PX + 2X'Pφ, so the decrease
     d/dt X'PX ≤ −X'(Q+K'RK)X holds on Ω_α if X'Pφ(X) ≤ κ X'PX there.
     Three levels for it, and `alpha` picks one (`ControllerConfig.terminal_alpha`):
     * certified (the default): proved by `certificate.certify` (a Taylor
       expansion of φ with an interval-arithmetic remainder; §3.1);
     * falsified: the smallest level at which a multi-start local search
       finds a violation (`certificate.falsify`) — an upper bound of the
       true level, not a proof;
     * sampled: rays X = √a · L⁻ᵀw (P = LL', |w| = 1) for `samples` random
       directions, each on a grid of `radii` levels a ∈ (0, α_lin]; the
       largest level below which no sample violates it — a quick estimate,
       not a proof;
     * a number: a level the user brings (e.g. certified elsewhere).
"""

import dataclasses
import math
import typing

import numpy as np
from pydrake.math import RealContinuousLyapunovEquation
from pydrake.systems.controllers import LinearQuadraticRegulator


@dataclasses.dataclass
class TerminalIngredients:
    """The quasi-infinite-horizon terminal penalty X'PX and region
    Ω_α = {X'PX ≤ α} of a model and weights (docs/theory.md §3), with the
    local law u = −KX they rest on."""

    A: np.ndarray
    """∂f/∂X at the origin (n × n)."""
    B: np.ndarray
    """∂f/∂u at the origin (n × m)."""
    K: np.ndarray
    """The LQR gain of (A, B, Q, R) (m × n): the local law u = −KX."""
    kappa: float
    """κ of the Lyapunov equation (A_K + κI)'P + P(A_K + κI) = −(Q + K'RK)."""
    P: np.ndarray
    """The terminal penalty's matrix and the region's shape (n × n, PD)."""
    alpha: float
    """The level of Ω_α the controller uses (see alpha_source)."""
    alpha_linear: float
    """Largest α for which u = −KX meets input and state bounds (closed form)."""
    alpha_nonlinear: float
    """Largest sampled α (≤ alpha_linear) for which the decrease condition
    holds on the samples."""
    alpha_source: str = "sampled"
    """'certified', 'falsified', 'sampled' or 'given' (a number)."""
    alpha_sampled: float = math.nan
    """min(alpha_linear, alpha_nonlinear): the sampled estimate."""
    alpha_certified: float | None = None
    """α_cert (None when not computed)."""
    alpha_falsified: float | None = None
    """α_fals (None when not computed)."""
    certificate: typing.Any = None
    """The `certificate.TerminalCertificate` behind alpha_certified."""
    falsification: typing.Any = None
    """The `certificate.Falsification` behind alpha_falsified."""


def lqr(A, B, Q, R):
    K, S = LinearQuadraticRegulator(A, B, Q, R)
    return np.asarray(K), np.asarray(S)


def solve_terminal_lyapunov(A_K, kappa, Qstar):
    """P with (A_K + κI)'P + P(A_K + κI) = −Q*."""
    n = A_K.shape[0]
    # Drake: RealContinuousLyapunovEquation(A, Q) solves A'X + XA + Q = 0.
    return np.asarray(RealContinuousLyapunovEquation(A_K + kappa * np.eye(n), Qstar))


def decrease_condition_ratio(f, K, P, A_K, X: np.ndarray) -> np.ndarray:
    """X'Pφ(X) / X'PX at the rows of X, φ = f(X, −KX) − A_K X."""
    X = np.atleast_2d(np.asarray(X, float))
    try:  # vectorised: f evaluated on columns (works for numpy-ufunc models)
        F = np.asarray(f(X.T, -K @ X.T), float)
        if F.shape != X.T.shape:
            raise ValueError
        F = F.T
    except (ValueError, TypeError, IndexError):
        F = np.array([np.asarray(f(x, -K @ x), float) for x in X])
    phi = F - X @ A_K.T
    return np.einsum("ij,jk,ik->i", X, P, phi) / np.einsum("ij,jk,ik->i", X, P, X)


def alpha_nonlinear_sampled(
    f, K, P, A_K, kappa, alpha_max, samples=2000, radii=40, seed=0
):
    """Largest level a ≤ alpha_max below which X'Pφ ≤ κX'PX on all samples."""
    n = P.shape[0]
    rng = np.random.default_rng(seed)
    W = rng.normal(size=(samples, n))
    W /= np.linalg.norm(W, axis=1, keepdims=True)
    L = np.linalg.cholesky(P)
    D = np.linalg.solve(L.T, W.T).T  # D'PD = 1 per row
    levels = alpha_max * (np.arange(1, radii + 1) / radii) ** 2
    good = 0.0
    for a in levels:
        with np.errstate(all="ignore"):  # f may overflow far out: a violation
            r = decrease_condition_ratio(f, K, P, A_K, math.sqrt(a) * D)
        if not np.all(r <= kappa):  # NaN counts as a violation
            break
        good = a
    return good


def _check_stabilisable(o: str, A, B, Q) -> None:
    """ValueError naming the modes of A at the origin that no input reaches
    (Hautus test: rank [A − λI, B] < n for an eigenvalue with Re λ ≥ 0),
    in place of the Riccati solver's bare failure."""
    n = A.shape[0]
    bad = []
    for lam in np.linalg.eigvals(A):
        if lam.real < -1e-9:
            continue
        M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        if np.linalg.matrix_rank(M, tol=1e-9 * max(1.0, np.abs(M).max())) < n:
            bad.append(complex(lam))
    if bad:
        show = ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" for z in bad[:4])
        raise ValueError(
            f"{o}: the model's linearisation at the origin is not stabilisable: "
            f"no input reaches its mode(s) at λ = {show} (Hautus test); the "
            "terminal ingredients need (A, B) stabilisable — check that every "
            "input enters f and that the origin is the intended equilibrium"
        )


def compute_terminal_ingredients(
    model,
    Q,
    R,
    u_max,
    x_max=None,
    kappa_fraction: float = 0.5,
    samples: int = 2000,
    seed: int = 0,
    alpha="certified",
    falsify: bool = False,
) -> TerminalIngredients:
    """The quasi-infinite-horizon ingredients of a model (docs/theory.md §3).

    Parameters
    ----------
    model : PredictionModel
        The model, linearised at the origin.
    Q, R : array_like
        The stage cost's weights (n × n positive semidefinite, m × m positive
        definite).
    u_max : float or array_like or tuple
        The input bound: one number for every channel, a vector, or (lower,
        upper) per channel.
    x_max : array_like or None
        The state bound |X_j| ≤ x_max_j the terminal set must keep; None:
        none.
    kappa_fraction : float
        κ = kappa_fraction·(−max Re λ(A_K)) (docs/theory.md §3).
    samples, seed : int
        The random states of the sampled estimate of α.
    alpha : str or float
        Which level the ingredients' `alpha` is: 'certified' (proved, the
        default), 'falsified', 'sampled', or a positive number (used as is).
    falsify : bool
        Also run the falsifier when `alpha` is not 'falsified' (for reports:
        it takes seconds).

    Returns
    -------
    TerminalIngredients
        K, P, κ, the levels and, where computed, the certificate and the
        falsification.
    """
    from .. import validation as V

    o = "compute_terminal_ingredients"
    n, m = model.n, model.m
    Q = V.matrix(o, "Q", Q, n, definite="semi")
    R = V.matrix(o, "R", R, m, definite="positive")
    u_sym = _symmetric_input_bound(o, u_max, m)
    if x_max is not None:
        x_max = V.vector(o, "x_max", x_max, n, positive=True, min_positive=1e-6)
    V.number(o, "kappa_fraction", kappa_fraction, 0.0, 1.0, True, True)
    V.integer(o, "samples", samples, 1, 10**7)
    alpha = check_alpha_choice(o, "alpha", alpha)
    A, B, K, A_K, kappa, P = _linear_ingredients(o, model, Q, R, kappa_fraction)
    rows, bounds = _bound_rows(K, u_sym, x_max)
    from . import certificate as C

    a_lin = C.alpha_linear_closed_form(P, rows, bounds)
    a_nl = alpha_nonlinear_sampled(model.f, K, P, A_K, kappa, a_lin, samples, seed=seed)
    ti = TerminalIngredients(
        A=A,
        B=B,
        K=K,
        kappa=kappa,
        P=P,
        alpha=min(a_lin, a_nl),
        alpha_linear=a_lin,
        alpha_nonlinear=a_nl,
        alpha_source="sampled",
        alpha_sampled=min(a_lin, a_nl),
    )
    _set_alpha(o, ti, alpha, falsify, model, rows, bounds, seed)
    return ti


def _symmetric_input_bound(o, u_max, m):
    """The bound |u_i| ≤ b_i the terminal set keeps. u_max: one bound for
    every channel, or (lower, upper) per channel; the ellipsoid is
    symmetric, so channel i is bounded by min(−lo_i, hi_i)."""
    from .. import validation as V

    if isinstance(u_max, (tuple, list)) and len(u_max) == 2:
        u_lo, u_hi = V.input_bounds(o, 1.0, m, u_max[0], u_max[1])
    else:
        u_lo, u_hi = V.input_bounds(o, u_max, m)
    return np.minimum(-u_lo, u_hi)


def _linear_ingredients(o, model, Q, R, kappa_fraction):
    """(A, B, K, A_K, κ, P) at the origin, which must be an equilibrium with
    a stabilisable linearisation; each failure named in one line."""
    from .. import validation as V

    n, m = model.n, model.m
    f0 = np.asarray(model.f(np.zeros(n), np.zeros(m)), float)
    if not np.all(np.isfinite(f0)) or np.abs(f0).max() > 1e-9:
        raise ValueError(
            f"{o}: f(0, 0) = {V.show(f0.tolist())}: the origin must be an "
            "equilibrium of the model (f(0, 0) = 0), around which the terminal "
            "ingredients are computed"
        )
    A, B = model.jac(np.zeros(n), np.zeros(m))
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ValueError(f"{o}: the model's Jacobians at the origin are not finite")
    _check_stabilisable(o, A, B, Q)
    try:
        K, _ = lqr(A, B, Q, R)
    except RuntimeError as err:  # Drake's Riccati solver, e.g. Q not detectable
        msg = (str(err).strip().splitlines() or ["failed"])[0][:160]
        raise ValueError(
            f"{o}: no LQR gain for the linearisation at the origin ({msg}): "
            "(A, Q^½) must have no unobservable mode on the imaginary axis; "
            "weight every state in Q (e.g. Q = I)"
        ) from None
    A_K = A - B @ K
    decay = -np.max(np.linalg.eigvals(A_K).real)
    if decay <= 0:
        raise ValueError(
            f"{o}: the LQR closed loop A − BK is not asymptotically stable "
            f"(max Re λ = {-decay:.3g})"
        )
    kappa = kappa_fraction * decay
    Qstar = Q + K.T @ R @ K
    P = solve_terminal_lyapunov(A_K, kappa, Qstar)
    P = 0.5 * (P + P.T)
    return A, B, K, A_K, kappa, P


def _bound_rows(K, u_sym, x_max):
    """The rows c_i and bounds d_i of |c_i'X| ≤ d_i the terminal set keeps:
    the inputs −KX (symmetric bounds) and the state bounds."""
    n, m = K.shape[1], K.shape[0]
    rows = [K[i] for i in range(m)]
    bounds = [float(b) for b in u_sym]
    if x_max is not None:
        for j in range(n):
            e = np.zeros(n)
            e[j] = 1.0
            rows.append(e)
            bounds.append(float(np.asarray(x_max).reshape(n)[j]))
    return rows, bounds


def _set_alpha(o, ti, alpha, falsify, model, rows, bounds, seed):
    """Sets the level `alpha` asks for (certified, falsified, sampled or
    given), with the certificate and the falsification where computed."""
    from . import certificate as C

    K, P, kappa, a_lin = ti.K, ti.P, ti.kappa, ti.alpha_linear
    A_K = ti.A - ti.B @ K
    if alpha == "certified":
        try:
            cert = _certify_cached(model, K, P, A_K, kappa, a_lin)
        except C.CertificateUnavailable as err:
            raise ValueError(
                f"{o}: no certificate for the terminal level: {err}"
            ) from None
        if not cert.alpha > 0:
            raise ValueError(
                f"{o}: no terminal level α > 0 was certified: the decrease "
                f"condition X'Pφ ≤ κX'PX binds (bound at the smallest level "
                f"tried: {cert.bound['total']:.3g} > κ = {kappa:.3g}); set "
                "controller.terminal_alpha to 'falsified', 'sampled' or a number, "
                "or lower kappa_fraction"
            )
        ti.certificate, ti.alpha_certified = cert, cert.alpha
        ti.alpha, ti.alpha_source = cert.alpha, "certified"
    if alpha == "falsified" or falsify:
        fa = C.falsify(
            model.f_batch,
            K,
            P,
            A_K,
            kappa,
            C.alpha_linear_closed_form(P, rows, bounds),
            seed=seed,
        )
        ti.falsification, ti.alpha_falsified = fa, fa.alpha
        if alpha == "falsified":
            ti.alpha, ti.alpha_source = fa.alpha, "falsified"
    if not isinstance(alpha, str):
        ti.alpha, ti.alpha_source = float(alpha), "given"


ALPHA_CHOICES = ("certified", "falsified", "sampled")


def check_alpha_choice(o: str, name: str, value):
    """'certified' | 'falsified' | 'sampled' | a finite number > 0."""
    from .. import validation as V

    if isinstance(value, str):
        return V.choice(o, name, value, ALPHA_CHOICES)
    if (
        isinstance(value, bool)
        or not V.is_number(value)
        or not (math.isfinite(float(value)) and float(value) > 0)
    ):
        raise ValueError(
            f"{o}.{name} = {V.show(value)}: must be one of "
            f"{', '.join(ALPHA_CHOICES)} or a finite level > 0"
        )
    return float(value)


_CERTIFICATES: dict = {}


def _certify_cached(model, K, P, A_K, kappa, alpha_linear):
    """`certificate.certify`, once per model and ingredients in a process
    (the two-link arm's takes seconds; every controller on it reuses it)."""
    from . import certificate as C

    key = (
        id(model.dynamics),
        K.tobytes(),
        P.tobytes(),
        float(kappa),
        float(alpha_linear),
    )
    hit = _CERTIFICATES.get(key)
    if hit is not None and hit[0] is model.dynamics:
        return hit[1]
    cert = C.certify(model, K, P, A_K, kappa, alpha_linear)
    _CERTIFICATES[key] = (model.dynamics, cert)
    return cert
