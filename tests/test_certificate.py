"""The certified terminal level (control/certificate.py, docs/theory.md §3.1)
and the interval arithmetic under it (models/intervals.py).

Oracles: dense point evaluation for the interval enclosures; a bound derived
by hand for the single link (|sin z − z| ≤ |z|³/6); the falsifier (a local
search independent of the proof) for every certificate; theory for a
change of coordinates (α is invariant) and of the input bound (α_lin
scales with its square); finite differences of f for the Taylor data."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.symbolic import Variable, abs, atan2, cos, exp, log, sin, sqrt, tanh

from drake_ofnmpc import ControllerConfig, ManipulatorParams, SystemModel
from drake_ofnmpc.control import certificate as C
from drake_ofnmpc.control.terminal import compute_terminal_ingredients
from drake_ofnmpc.models.interface import PredictionModel
from drake_ofnmpc.models.intervals import interval_function
from drake_ofnmpc.models.two_link import two_link_model

x, y = Variable("x"), Variable("y")

EXPRESSIONS = [
    sin(x) * cos(y),
    x**2 - 3 * x * y + y**3,
    exp(-x) / (2 + cos(y)),
    sqrt(x**2 + 1) * tanh(y),
    abs(x - 0.5) * exp(y / 4),
    log(2 + sin(x)) - y**4,
    atan2(y, 3 + x),
    1 / (x - 0.25),
    sin(5 * x + y) ** 2,
    cos(x) ** 3 - x * sin(y) ** 2,
]


def test_interval_enclosures_contain_every_sampled_value():
    """For random boxes (some crossing the extrema of sin and cos, and the
    pole of 1/(x − 0.25)), every value at 2000 points of the box lies in
    the enclosure; a box without the pole gets a finite one."""
    f = interval_function(np.array(EXPRESSIONS, dtype=object), [x, y])
    rng = np.random.default_rng(0)
    centers = rng.uniform(-3, 3, size=(60, 2))
    widths = rng.uniform(0.0, 2.0, size=(60, 2))
    lo, hi = centers - widths, centers + widths
    elo, ehi = f(lo, hi)
    for b in range(lo.shape[0]):
        pts = rng.uniform(lo[b], hi[b], size=(2000, 2))
        pts = np.vstack([pts, lo[b], hi[b], [lo[b, 0], hi[b, 1]]])
        for k, e in enumerate(EXPRESSIONS):
            vals = np.array([e.Evaluate({x: p[0], y: p[1]}) for p in pts[::20]])
            assert np.all(vals >= elo[b, k]) and np.all(vals <= ehi[b, k]), (b, k)
    # a degenerate box is (nearly) a point: the enclosure is ~4 ulp wide
    p = np.array([[0.3, -0.7]])
    plo, phi = f(p, p)
    vals = np.array([e.Evaluate({x: 0.3, y: -0.7}) for e in EXPRESSIONS])
    assert np.all(plo[0] <= vals) and np.all(vals <= phi[0])
    assert np.all(phi[0] - plo[0] <= 1e-13 * (1 + np.abs(vals)))
    pole = [k for k, e in enumerate(EXPRESSIONS) if "0.25" in e.to_string()][0]
    crosses = (lo[:, 0] <= 0.25) & (hi[:, 0] >= 0.25)
    assert np.all(np.isinf(elo[crosses, pole]))
    assert np.all(np.isfinite(elo[~crosses, pole]))


def test_sin_enclosure_reaches_its_extrema_exactly():
    f = interval_function(np.array([sin(x), cos(x)], dtype=object), [x])
    lo, hi = f(np.array([[1.0], [-2.0], [3.0]]), np.array([[2.0], [-1.0], [3.2]]))
    # [1, 2] holds π/2 (sin = 1); [−2, −1] holds −π/2; [3, 3.2] holds π (cos = −1)
    assert hi[0, 0] == 1.0 and lo[0, 0] == pytest.approx(math.sin(1.0), abs=1e-12)
    assert lo[1, 0] == -1.0
    assert lo[2, 1] == -1.0 and hi[2, 1] == pytest.approx(math.cos(3.0), abs=1e-12)


def _single_link(u_max=1e3, x_max=None, Q=None, R=None, alpha="certified"):
    pm = PredictionModel.for_manipulator(ManipulatorParams())
    Q = np.eye(4) if Q is None else Q
    R = [[1.0]] if R is None else R
    return pm, compute_terminal_ingredients(
        pm, Q, R, u_max, x_max, 0.5, alpha=alpha, falsify=True
    )


def test_single_link_certificate_beats_the_hand_bound_and_stays_below_the_falsifier():
    """With no state bounds and a large input bound the decrease condition
    binds. φ has only −(Mgl/J_l)(sin z1 − z1) in the z2 row, so
    |X'Pφ| ≤ |(PX)_2|·(Mgl/J_l)|z1|³/6 ≤ C (X'PX)² with
    C = √P22·(Mgl/J_l)/6·((P⁻¹)11)^{3/2}: κ/C is a level proved by hand.
    The certificate must be at least that (it keeps the sign of the quartic
    term) and at most the falsifier's level."""
    pm, ti = _single_link()
    cert = ti.certificate
    assert cert.binding == "decrease condition"
    Pinv = np.linalg.inv(ti.P)
    p = ManipulatorParams()
    hand = ti.kappa / (np.sqrt(ti.P[1, 1]) * p.Mgl / p.J_l / 6 * Pinv[0, 0] ** 1.5)
    assert cert.alpha >= hand
    assert cert.alpha <= ti.alpha_falsified
    # the ratio to the falsifier is reported; here it is 0.78 (
    # measured; ≥ 0.3 required)
    assert cert.alpha >= 0.3 * ti.alpha_falsified
    AK = ti.A - ti.B @ ti.K
    rows, bounds, _ = C.linear_rows(ti.K, [1e3], None)
    check = C.recheck(cert, pm.f, ti.K, ti.P, AK, ti.kappa, rows, bounds)
    assert check["ok"], check


def test_taylor_coefficients_match_finite_differences_of_f():
    """The stored ⅙D³φ(0) of the single link against a central difference
    of the user's f in floats: for φ_2 = −(Mgl/J_l)(sin z1 − z1),
    ⅙∂³φ_2/∂z1³ = (Mgl/J_l)/6."""
    pm, ti = _single_link()
    cert = ti.certificate
    p = ManipulatorParams()
    k = cert.components.index(1)
    AK = ti.A - ti.B @ ti.K
    h = 1e-2

    def phi(s):
        X = np.array([s, 0.0, 0.0, 0.0])
        return (np.asarray(pm.f(X, -ti.K @ X), float) - AK @ X)[1]

    third = (phi(2 * h) - 2 * phi(h) + 2 * phi(-h) - phi(-2 * h)) / (2 * h**3)
    # central differences: error O(h²)·f⁽⁵⁾ ~ 1e-4 relative here
    assert cert.poly[3][k, 0, 0, 0] == pytest.approx(third / 6, rel=1e-3)
    assert cert.poly[3][k, 0, 0, 0] == pytest.approx(p.Mgl / p.J_l / 6, rel=1e-12)


def test_input_bound_scales_the_linear_level_with_its_square():
    """When the bounds bind, α = min d²/(c'P⁻¹c): scaling every bound by s
    scales α_cert by s² (theory), and the SDP agrees with the closed form."""
    _, a = _single_link(u_max=2.0, x_max=[1.5] * 4)
    _, b = _single_link(u_max=1.0, x_max=[0.75] * 4)
    assert a.certificate.binding == "input/state bounds"
    assert b.certificate.alpha == pytest.approx(a.certificate.alpha / 4, rel=1e-9)
    assert a.certificate.alpha == pytest.approx(a.alpha_linear, rel=1e-6)


def _scaled_two_link(c):
    """The arm in coordinates X = c·X̃: f̃(X̃, u) = f(cX̃, u)/c."""
    base = two_link_model()
    return SystemModel(
        lambda X, u: base.dynamics(c * np.asarray(X), u) / c,
        8,
        2,
        name=f"two_link_scaled_{c}",
    )


def test_two_link_certificate_below_falsifier_and_inflated_level_caught():
    """The arm (Table 4.1-like weights): α_cert ≤ α_fals; the re-check
    passes; at 2·α_fals both the re-check and the falsifier's search find
    the decrease condition violated. In coordinates X = 2X̃ (Q̃ = 4Q,
    x̃_max = x_max/2) the set Ω and the condition are the same, so α_cert is
    the same to the bisection's tolerance."""
    x_max = np.array([1.5, 1.5, 5, 5, 1.5, 1.5, 5, 5])
    pm = two_link_model().prediction_model()
    ti = compute_terminal_ingredients(
        pm, 8 * np.eye(8), 0.35 * np.eye(2), 20.0, x_max, falsify=True
    )
    cert = ti.certificate
    assert cert.binding == "decrease condition"
    assert 0 < cert.alpha <= ti.alpha_falsified
    AK = ti.A - ti.B @ ti.K
    rows, bounds, _ = C.linear_rows(ti.K, [20.0, 20.0], x_max)
    good = C.recheck(cert, pm.f, ti.K, ti.P, AK, ti.kappa, rows, bounds)
    assert good["ok"], good
    inflated = dataclasses.replace(cert, alpha=2 * ti.alpha_falsified)
    bad = C.recheck(inflated, pm.f, ti.K, ti.P, AK, ti.kappa, rows, bounds)
    assert not bad["ok"] and bad["decrease"] > 0
    worst, X = C.worst_on_level(
        pm.f_batch, ti.K, ti.P, AK, 2 * ti.alpha_falsified, 8, 0
    )
    assert worst > ti.kappa
    assert X @ ti.P @ X == pytest.approx(2 * ti.alpha_falsified, rel=1e-9)

    sm = _scaled_two_link(2.0)
    ts = compute_terminal_ingredients(
        sm.prediction_model(), 4 * 8 * np.eye(8), 0.35 * np.eye(2), 20.0, x_max / 2
    )
    np.testing.assert_allclose(ts.P, 4 * ti.P, rtol=1e-6)
    assert ts.kappa == pytest.approx(ti.kappa, rel=1e-9)
    assert ts.alpha == pytest.approx(cert.alpha, rel=C.REL_TOL)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "proved", True, [1.0]])
def test_terminal_alpha_refuses_what_is_not_a_choice_or_a_level(bad):
    with pytest.raises(
        ValueError, match=r"terminal_alpha = .*certified, falsified, sampled"
    ):
        ControllerConfig(terminal_alpha=bad).validate(n=4, m=1)


def test_a_given_level_is_used_as_is_and_sampled_is_the_old_estimate():
    pm = PredictionModel.for_manipulator(ManipulatorParams())
    ti = compute_terminal_ingredients(
        pm, np.eye(4), [[1.0]], 20.0, [1.5] * 4, alpha=0.5
    )
    assert ti.alpha == 0.5 and ti.alpha_source == "given"
    ts = compute_terminal_ingredients(
        pm, np.eye(4), [[1.0]], 20.0, [1.5] * 4, alpha="sampled"
    )
    assert ts.alpha == ts.alpha_sampled and ts.certificate is None


def test_a_model_without_symbolic_form_gets_a_one_line_error_naming_the_ways_out():
    model = PredictionModel(
        n=2,
        m=1,
        dynamics=lambda X, u: np.array([X[1], -math.sin(float(X[0])) + float(u[0])]),
        jacobians=lambda X, u: (
            np.array([[0.0, 1.0], [-math.cos(X[0]), 0.0]]),
            np.array([[0.0], [1.0]]),
        ),
    )
    with pytest.raises(
        ValueError, match=r"symbolic scalars.*'falsified', 'sampled' or a number"
    ) as err:
        compute_terminal_ingredients(model, np.eye(2), [[1.0]], 5.0)
    assert "\n" not in str(err.value)
    ti = compute_terminal_ingredients(model, np.eye(2), [[1.0]], 5.0, alpha="sampled")
    assert ti.alpha > 0


def test_an_origin_that_is_not_an_exact_equilibrium_is_not_certified():
    sm = SystemModel(lambda X, u: np.array([X[1], -np.sin(X[0]) + u[0] + 1e-12]), 2, 1)
    with pytest.raises(ValueError, match=r"not exactly zero in floating point"):
        compute_terminal_ingredients(sm.prediction_model(), np.eye(2), [[1.0]], 5.0)


def test_a_scalar_model_with_a_known_level_is_certified_close_below_it():
    """x' = u + c(sinh x − x): A = 0, B = 1, φ = c(sinh x − x), and the
    decrease condition xPφ ≤ κPx² is c(sinh x − x)/x ≤ κ, which holds
    exactly for |x| ≤ x*, the root of c(sinh x − x)/x = κ: the true level is
    α* = P x*². Every term of sinh's series is positive, so the Taylor
    remainder is real here: the certificate must stay at or below α*
    (a bound that is too tight passes it) and, being exact in the cubic
    term and cosh-bounded in the rest, within 5 % of it (the bisection's
    1 % and the remainder's O(x⁴)); the falsifier finds α* to its 1 %."""
    import scipy.optimize

    c = 3.0
    sm = SystemModel(lambda X, u: np.array([u[0] + c * (np.sinh(X[0]) - X[0])]), 1, 1)
    ti = compute_terminal_ingredients(
        sm.prediction_model(), [[1.0]], [[1.0]], 1e6, None, 0.5, falsify=True
    )
    x_star = scipy.optimize.brentq(
        lambda x: c * (math.sinh(x) - x) / x - ti.kappa, 1e-6, 20.0
    )
    exact = float(ti.P[0, 0]) * x_star**2
    assert ti.certificate.binding == "decrease condition"
    assert 0.95 * exact <= ti.alpha <= exact
    assert ti.alpha_falsified == pytest.approx(exact, rel=1.5e-2)


def test_a_model_too_large_to_differentiate_is_declined_at_once():
    """Two components of φ in 13 state entries each would need 2 × 8554
    derivatives of orders 2–5, above MAX_DERIVATIVES: a one-line error
    naming the ways out, before the symbolic work; 'sampled' still runs
    (its estimate here is 0: the samples violate the condition at every
    level of its grid)."""
    n = 13

    def f(X, u):  # a chain of integrators with a cubic coupling of all
        s = sum(np.sin(X[j]) - X[j] for j in range(n))
        head = [X[j + 1] for j in range(n - 2)]
        return np.array(head + [X[n - 1] + s, u[0] + s])

    sm = SystemModel(f, n, 1)
    with pytest.raises(
        ValueError, match=r"would differentiate it \d+ times.*'sampled'"
    ) as err:
        compute_terminal_ingredients(sm.prediction_model(), np.eye(n), [[1.0]], 1e3)
    assert "\n" not in str(err.value)
    ti = compute_terminal_ingredients(
        sm.prediction_model(), np.eye(n), [[1.0]], 1e3, alpha="sampled"
    )
    assert ti.alpha_source == "sampled" and math.isfinite(ti.alpha)


def test_an_enclosure_that_overflows_proves_nothing():
    """Where the interval enclosure of the top derivative overflows (inf
    entries: the two-link arm without state bounds, at its vast α_lin), the
    remainder bound is +inf — that level is not proved and the search goes
    down — never NaN or a linear-algebra error that ends the run."""
    c = 3.0
    sm = SystemModel(
        lambda X, u: np.array(
            [X[1], u[0] + c * (np.sinh(X[0]) - X[0]) + np.sinh(X[1]) - X[1]]
        ),
        2,
        1,
    )
    model = sm.prediction_model()
    ti = compute_terminal_ingredients(model, np.eye(2), [[1.0]], 1e3, None, 0.5)
    AK = ti.A - ti.B @ ti.K
    bound = C._Bound(C._Taylor(model, ti.K, AK), ti.P, ti.kappa)
    d = len(bound.t.variables)
    assert d == 2  # (0·inf in the bound's products is what gave NaN)
    D = np.full((d,) * bound.t.order, np.inf)
    assert bound.remainder_form(D) == math.inf
    assert math.isfinite(bound.remainder_form(np.ones((d,) * bound.t.order)))
