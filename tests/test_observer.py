import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from drake_ofnmpc import (
    ExtendedHighGainObserver,
    FlexibleJointManipulator,
    ManipulatorParams,
    ObserverConfig,
    designed_eigenvalues,
    manipulator_normal_form,
    time_scale_separation,
)
from drake_ofnmpc.estimation.observer import (
    PEAKING_SCALES,
    SymbolicExtendedHighGainObserver,
    injection_matrices,
)
from drake_ofnmpc.models.flexible_joint import SymbolicFlexibleJointManipulator
from drake_ofnmpc.models.interface import NormalForm

P = ManipulatorParams()
NF = manipulator_normal_form(P)


def open_loop(
    cfg, X0, w0, T, amplitude=2.0, accuracy=1e-5, symbolic=True, scales=PEAKING_SCALES
):
    """Plant + observer under u = amplitude·sin(3t), logged every 1 ms.
    symbolic: the C++ (SymbolicVectorSystem) versions of both, shown equal
    to the LeafSystems below; False: the LeafSystems themselves."""
    b = DiagramBuilder()
    if symbolic:
        plant = b.AddSystem(SymbolicFlexibleJointManipulator(P))
        zero = b.AddSystem(ConstantVectorSource(np.zeros(1)))
        b.Connect(zero.get_output_port(), plant.get_input_port_disturbance())
        obs = b.AddSystem(
            SymbolicExtendedHighGainObserver(NF, cfg, peaking_scales=scales)
        )
    else:
        plant = b.AddSystem(FlexibleJointManipulator(P))
        obs = b.AddSystem(ExtendedHighGainObserver(NF, cfg))
    src = b.AddSystem(Sine(amplitude, 3.0, 0.0, 1))
    b.Connect(src.get_output_port(0), plant.get_input_port_u())
    b.Connect(src.get_output_port(0), obs.get_input_port_observed_system_input())
    b.Connect(plant.get_output_port_y(), obs.get_input_port_observed_system_output())
    lx = LogVectorOutput(plant.get_output_port_state(), b, 1e-3)
    le = LogVectorOutput(obs.get_output_port_estimated_state(), b, 1e-3)
    lr = LogVectorOutput(obs.get_output_port_observer_state(), b, 1e-3)
    d = b.Build()
    sim = Simulator(d)
    sc = SimulatorConfig()
    sc.integration_scheme = "radau3"
    sc.accuracy = accuracy
    sc.max_step_size = 1e-2
    ApplySimulatorConfig(sc, sim)
    ctx = sim.get_mutable_context()
    plant.GetMyMutableContextFromRoot(ctx).SetContinuousState(X0)
    obs.set_observer_state(obs.GetMyMutableContextFromRoot(ctx), w0)
    sim.AdvanceTo(T)
    t = lx.FindLog(ctx).sample_times()
    return (
        t,
        lx.FindLog(ctx).data().T,
        le.FindLog(ctx).data().T,
        lr.FindLog(ctx).data().T,
    )


def test_normal_form_from_plant_model():
    assert NF.r == 2 and NF.c_sigma == pytest.approx(P.k / P.J_r, rel=1e-15)
    # x2' = c_σ z1 + a(x, u): a = −(k/J_r) x1 + u/J_r (the sign docs/theory.md §8 corrects).
    assert NF.a(np.array([0.3, 0.0]), 2.0) == pytest.approx(-100 * 0.3 + 2.0)
    assert NF.phi(np.array([0.2, 0.0]), np.array([0.1, 0.0])) == pytest.approx(
        -9.8 * np.sin(0.2) - 100 * (0.2 - 0.1)
    )


def test_exact_initial_estimate_tracks():
    X0 = np.array([0.4, -0.2, 0.3, 0.5])
    w0 = np.concatenate([X0, [NF.c_sigma * X0[0]]])
    t, X, Xh, _ = open_loop(
        ObserverConfig(initial_estimate=list(w0)), X0, w0, 1.0, accuracy=1e-6
    )
    assert np.abs(X - Xh).max() < 1e-6


def test_designed_eigenvalues_exact():
    """Oracle: the characteristic polynomials written out by hand. The EHGO
    chain with gains β_i/e^(2i) has s³ + (β1/e²)s² + (β2/e⁴)s + β3/e⁶, the
    HGO s² + (α1/e)s + α2/e²; their coefficients, and the roots of those
    polynomials, must match the package's matrices and eigenvalues."""
    b1, b2, b3 = 12.0, 14.0, 1.0
    a1, a2 = 15.0, 6.0
    for e in (0.01, 0.001):
        cfg = ObserverConfig(e=e, alpha=[a1, a2], beta=[b1, b2, b3])
        ME, MH = injection_matrices(cfg)
        pe = [1.0, b1 / e**2, b2 / e**4, b3 / e**6]
        ph = [1.0, a1 / e, a2 / e**2]
        np.testing.assert_allclose(np.poly(ME), pe, rtol=1e-12)
        np.testing.assert_allclose(np.poly(MH), ph, rtol=1e-12)
        ehgo, hgo = designed_eigenvalues(cfg)
        for lam, p in ((ehgo, pe), (hgo, ph)):
            # each designed eigenvalue is a root: |p(λ)| tiny relative to
            # the polynomial's terms at |λ| (cancellation of ~1e12-sized terms)
            scale = np.polyval(np.abs(p), np.abs(lam))
            assert np.all(np.abs(np.polyval(p, lam)) <= 1e-12 * scale)


def _drake_linearised_eigenvalues(e):
    """Eigenvalues of the observer's linearisation at the origin computed by
    Drake (`Linearize`: AutoDiff through the generated symbolic equations),
    independently of the package's hand-written Jacobians."""
    from pydrake.systems.primitives import Linearize

    obs = SymbolicExtendedHighGainObserver(NF, ObserverConfig(e=e), peaking_scales=None)
    ctx = obs.CreateDefaultContext()
    obs.get_input_port_observed_system_input().FixValue(ctx, [0.0])
    obs.get_input_port_observed_system_output().FixValue(ctx, [0.0])
    obs.set_observer_state(ctx, np.zeros(5))
    lin = Linearize(
        obs,
        ctx,
        input_port_index=obs.get_input_port_observed_system_input().get_index(),
        output_port_index=obs.get_output_port_observer_state().get_index(),
    )
    return np.linalg.eigvals(lin.A())


def test_full_error_dynamics_eigenvalues():
    """The linearised estimation-error dynamics (model terms included): the
    package's `error_eigenvalues` equal Drake's own linearisation (to 1e-9
    relative; measured: identical), and they approach the designed
    eigenvalues roots(β)/e², roots(α)/e as O(e) (docs/theory.md §4): the
    relative deviation shrinks ~10× from e = 0.01 to 0.001 (measured 11.5 %
    → 0.73 %)."""
    dev = {}
    for e in (0.01, 0.001):
        lam = np.sort(
            np.abs(
                ExtendedHighGainObserver(NF, ObserverConfig(e=e)).error_eigenvalues()
            )
        )
        drake = np.sort(np.abs(_drake_linearised_eigenvalues(e)))
        np.testing.assert_allclose(lam, drake, rtol=1e-9)
        ehgo, hgo = designed_eigenvalues(ObserverConfig(e=e))
        des = np.sort(np.abs(np.concatenate([ehgo, hgo])))
        dev[e] = np.max(np.abs(lam - des) / des)
    assert dev[0.01] < 0.3
    assert dev[0.001] < 0.2 * dev[0.01]  # O(e): ratio 0.1 predicted


def test_time_scale_separation_report():
    plant_rate = np.max(
        np.abs(
            np.linalg.eigvals(
                np.array(
                    [[0, 1, 0, 0], [-109.8, 0, 100, 0], [0, 0, 0, 1], [100, 0, -100, 0]]
                )
            )
        )
    )
    thesis = time_scale_separation(ObserverConfig(e=0.01), plant_rate)
    # Finding: at e = 0.01 the slowest EHGO mode (7.6e2) is slower than the
    # fastest HGO mode (1.46e3): the separation holds in order (1/e² vs 1/e),
    # not mode by mode.
    assert thesis["slowest_ehgo"] == pytest.approx(763, rel=1e-2)
    assert thesis["fastest_hgo"] == pytest.approx(1459, rel=1e-2)
    assert not thesis["separated"]
    assert time_scale_separation(ObserverConfig(e=0.001), plant_rate)["separated"]


@pytest.mark.slow
def test_error_small_after_transient_and_shrinks_with_e():
    X0 = np.array([0.5, 0.0, 0.5, 0.0])
    w0 = [0.9, 0.0, 0.9, 0.0, 0.0]
    errs = {}
    for e in (0.02, 0.01):
        t, X, Xh, raw = open_loop(ObserverConfig(e=e, initial_estimate=w0), X0, w0, 1.0)
        t_settle = 5 * e * np.log(1 / e)  # a few times e·ln(1/e)
        mask = t >= t_settle
        errs[e] = np.abs(X - Xh)[mask].max()
        assert errs[e] < 5 * e
    assert errs[0.01] < errs[0.02]


def test_saturated_estimate_respects_levels_during_peaking():
    cfg = ObserverConfig(e=0.01, initial_estimate=[0.9, 0.0, 0.9, 0.0, 0.0])
    X0 = np.array([0.5, 0.0, 0.5, 0.0])
    t, X, Xh, raw = open_loop(cfg, X0, cfg.initial_estimate, 0.03, accuracy=1e-3)
    assert np.abs(raw[:, 4]).max() > cfg.sat_sigma or np.abs(raw[:, 1]).max() > 5
    assert np.all(np.abs(Xh[:, 0]) <= cfg.sat_z1)
    assert np.all(np.abs(Xh[:, 1]) <= cfg.sat_z2)


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"alpha": [-1.0, 6.0]}, r"ObserverConfig\.alpha = .*Hurwitz"),
        ({"beta": [12.0, 14.0, -1.0]}, r"ObserverConfig\.beta = .*Hurwitz"),
        ({"beta": [1.0, 1.0, 5.0]}, r"ObserverConfig\.beta = .*Hurwitz"),  # s³+s²+s+5
        ({"e": 0.0}, r"ObserverConfig\.e = 0\.0"),
        ({"e": -0.01}, r"ObserverConfig\.e = -0\.01"),
        ({"sat_sigma": -1}, r"ObserverConfig\.sat_sigma = -1"),
        (
            {"initial_estimate": [0, 0, 0]},
            r"ObserverConfig\.initial_estimate = .*5 entries",
        ),
    ],
)
def test_bad_gains_raise(kw, needle):
    with pytest.raises(ValueError, match=needle):
        ExtendedHighGainObserver(NF, ObserverConfig(**kw))


def test_wrong_port_sizes_raise():
    b = DiagramBuilder()
    obs = b.AddSystem(ExtendedHighGainObserver(NF, ObserverConfig()))
    src = b.AddSystem(ConstantVectorSource(np.zeros(2)))
    with pytest.raises(RuntimeError, match="observed_system_output"):
        b.Connect(src.get_output_port(), obs.get_input_port_observed_system_output())


def test_no_direct_feedthrough():
    obs = ExtendedHighGainObserver(NF, ObserverConfig())
    for i in range(2):
        for o in range(2):
            assert not obs.HasDirectFeedthrough(i, o)


def test_analytic_jacobians_match_finite_differences():
    obs = ExtendedHighGainObserver(NF, ObserverConfig())
    rng = np.random.default_rng(7)
    for w in [*rng.uniform(-1, 1, size=(4, 5)), np.array([0.2, 7.0, 0.1, 0.3, 90.0])]:
        u, y = rng.uniform(-20, 20), rng.uniform(-1, 1)
        J, Ju, Jy = obs.jacobians(w, u, y)
        scale = np.maximum(1.0, np.abs(J).max(axis=1))
        for j in range(5):
            d = np.zeros(5)
            d[j] = 1e-6
            fd = (obs.derivatives(w + d, u, y) - obs.derivatives(w - d, u, y)) / 2e-6
            np.testing.assert_allclose(J[:, j] / scale, fd / scale, rtol=0, atol=1e-6)
        # w' is affine in u: a large step avoids round-off against ~1e9 terms
        fdu = (obs.derivatives(w, u + 0.5, y) - obs.derivatives(w, u - 0.5, y)) / 1.0
        fdy = (obs.derivatives(w, u, y + 1e-6) - obs.derivatives(w, u, y - 1e-6)) / 2e-6
        np.testing.assert_allclose(Ju[:, 0], fdu, rtol=0, atol=1e-6)
        np.testing.assert_allclose(Jy[:, 0] / scale, fdy / scale, rtol=0, atol=1e-6)
    # Generic path (no analytic gradients supplied) gives the same matrix.
    generic = dataclasses.replace(NF, phi_gradient=None, a_gradient=None)
    obs2 = ExtendedHighGainObserver(generic, ObserverConfig())
    np.testing.assert_allclose(
        obs2.error_dynamics_matrix(), obs.error_dynamics_matrix(), rtol=1e-7, atol=1e-6
    )


def test_symbolic_observer_matches_leaf_system():
    cfg = ObserverConfig()
    ref = ExtendedHighGainObserver(NF, cfg)
    fast = SymbolicExtendedHighGainObserver(NF, cfg)
    assert re.fullmatch(r"observer(_[0-9]+)?", fast.get_name())
    for i in range(2):
        for o in range(2):
            assert not fast.HasDirectFeedthrough(i, o)
    ctx = fast.CreateDefaultContext()
    rng = np.random.default_rng(11)
    pts = [
        *rng.uniform(-2, 2, size=(6, 5)),
        np.array([6.0, -8.0, 0.1, 0.2, -95.0]),
        np.array([0.5, -3.0, 0.4, -3.2e3, 2.1e6]),  # peaking values
    ]
    for w in pts:
        u, y = rng.uniform(-20, 20), rng.uniform(-1, 1)
        fast.set_observer_state(ctx, w)
        fast.get_input_port_observed_system_input().FixValue(ctx, [u])
        fast.get_input_port_observed_system_output().FixValue(ctx, [y])
        d = fast.EvalTimeDerivatives(ctx).CopyToVector()
        # internal coordinates s = asinh(w/c) for x̂2, σ̂: s' = w'/(c cosh s)
        s = fast.internal_state(w)
        c = fast.peaking_scale
        dw = ref.derivatives(w, u, y)
        expect = np.where(np.isnan(c), dw, dw / (c * np.cosh(s)))
        np.testing.assert_allclose(fast.observer_state(s), w, rtol=1e-14)
        np.testing.assert_allclose(d, expect, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(
            fast.get_output_port_estimated_state().Eval(ctx),
            ref.saturated_estimate(w),
            rtol=1e-14,
            atol=1e-14,
        )
        np.testing.assert_allclose(
            fast.get_output_port_observer_state().Eval(ctx), w, rtol=1e-14, atol=1e-14
        )


def test_peaking_coordinates_against_scipy_oracle():
    """The observer's peaking coordinates (w = c·sinh(s) for x̂2, σ̂) through
    the peaking of Table 4.1's initial error, open loop u = 2 sin 3t, 30 ms,
    against scipy's Radau (rtol 1e-7, analytic Jacobian) in raw coordinates.

    Measured (2-core x86-64, drake 1.51.1): plant 9.8e-12; observer error
    1.1e-3 at 14 ms, when σ̂ falls through its saturation level 70 (a
    relative error on σ̂ shifts the switch and ẑ follows), 1.1e-4 at 30 ms,
    decaying with the HGO; x̂2 (peak ~3e3) 7.0e-5. Bounds ≥ 10× those. Raw
    coordinates at 1e-6: 7e-6, but 8.4 s of wall time against 0.3 s
    (benchmarks/integrators.py for the closed loop)."""
    from reference import thesis_plant_jacobian
    from scipy.integrate import solve_ivp

    from drake_ofnmpc import manipulator_dynamics

    cfg = ObserverConfig()
    X0 = np.array([0.5, 0.0, 0.5, 0.0])
    w0 = [0.9, 0.0, 0.9, 0.0, 0.0]
    t, X, _, W = open_loop(cfg, X0, w0, 0.03, accuracy=1e-6)
    obs = ExtendedHighGainObserver(NF, cfg)

    def rhs(t, y):
        u = 2.0 * np.sin(3 * t)
        return np.concatenate(
            [manipulator_dynamics(y[:4], u, P), obs.derivatives(y[4:], u, y[2])]
        )

    def jac(t, y):
        u = 2.0 * np.sin(3 * t)
        J = np.zeros((9, 9))
        J[:4, :4] = thesis_plant_jacobian(y[:4], P.J_l, P.J_r, P.Mgl, P.k)
        Jw, _, Jy = obs.jacobians(y[4:], u, y[2])
        Jy = Jy[:, 0]
        J[4:, 4:] = Jw
        J[4:, 2] = Jy
        return J

    n = len(t)
    ref = solve_ivp(
        rhs,
        (0, t[-1]),
        np.concatenate([X0, w0]),
        method="Radau",
        rtol=1e-7,
        atol=1e-9,
        jac=jac,
        t_eval=t,
    )
    Xs, Ws = ref.y.T[:, :4], ref.y.T[:, 4:]
    assert np.abs(W[:, 4]).max() > 1e5  # σ̂ peaks (1.2e5 at the 1 ms sample)
    np.testing.assert_allclose(X, Xs, rtol=0, atol=1e-10)
    err = np.abs(W[:n, :4] - Ws[:, :4]).max(axis=1)
    assert err.max() < 1.2e-2
    assert err[-1] < 1.2e-3
    assert err[-1] < err.max() / 5  # the transient decays (measured ÷10)
    np.testing.assert_allclose(W[:, 3], Ws[:, 3], rtol=0, atol=1e-3)


@pytest.mark.parametrize("bad", [(0.0, 1.0), (1.0, -2.0), (np.inf, 1.0)])
def test_bad_peaking_scales(bad):
    with pytest.raises(ValueError, match="peaking_scales"):
        SymbolicExtendedHighGainObserver(NF, ObserverConfig(), peaking_scales=bad)


# Two channels, r = 2, a non-diagonal C_σ, and a saturation level that is
# different for every observer state: a level taken from the wrong channel
# or the wrong block changes the answer.
C2 = np.array([[2.0, 0.7], [-0.4, 1.5]])


def _phi2(z, x):
    return np.array(
        [-np.sin(z[0]) + 0.3 * (x[0] - z[0]) - 0.2 * z[3], 0.5 * (x[1] - z[1]) * z[2]]
    )


def _a2(x, u):
    return np.array([-x[0] + u[0] + 0.1 * x[3], -2.0 * x[1] + 0.5 * u[1] - 0.2 * x[2]])


NF2 = NormalForm(r=2, phi=_phi2, a=_a2, c_sigma=C2.tolist(), m=2)
LEVELS2 = [0.8, 1.9, 1.1, 2.6, 0.7, 3.3, 2.2, 0.9, 40.0, 15.0]


def _points(levels):
    """States with each entry between its own level and its channel twin's
    (above one, below the other), both ways, plus a few inside all."""
    lv = np.array(levels)
    twin = lv.reshape(-1, 2)[:, ::-1].reshape(-1)
    mid = 0.5 * (lv + twin)
    sign = np.where(np.arange(lv.size) % 3 == 0, -1.0, 1.0)
    rng = np.random.default_rng(5)
    # and magnitudes spread over all the levels (log-uniform), so that any
    # two different levels have entries between them
    spread = np.exp(rng.uniform(np.log(0.3), np.log(50.0), size=(12, lv.size)))
    spread *= rng.choice([-1.0, 1.0], size=spread.shape)
    return [sign * mid, -sign * mid, *rng.uniform(-0.5, 0.5, (3, lv.size)), *spread]


@pytest.mark.parametrize(
    "cfg",
    [
        ObserverConfig(e=0.1, saturation=LEVELS2, initial_estimate=[0.0] * 10),
        ObserverConfig(
            e=0.1,
            sat_z1=0.8,
            sat_z2=1.9,
            sat_x=[2.6, 0.7],
            sat_sigma=15.0,
            initial_estimate=[0.0] * 10,
        ),
    ],
    ids=["per-state levels", "per-block levels"],
)
def test_two_channel_observer_against_the_written_out_equations(cfg):
    """Both observers (the LeafSystem and the C++ one with its peaking
    coordinates) against tests/reference.py's equations and saturation,
    at states between the levels of the two channels."""
    from reference import reference_estimate, reference_levels, reference_observer_rates

    ref = ExtendedHighGainObserver(NF2, cfg)
    fast = SymbolicExtendedHighGainObserver(NF2, cfg)
    ctx = fast.CreateDefaultContext()
    levels = reference_levels(cfg, 2, 2)
    assert len(set(levels.tolist())) >= 5  # the levels do differ
    rng = np.random.default_rng(3)
    for w in _points(levels):
        u, y = rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)
        want = reference_observer_rates(w, u, y, _phi2, _a2, C2, cfg, 2, 2)
        # round-off of the gains 1/e^6 = 1e6 times |y − x̂1| ~ 1: 1e-9 abs
        np.testing.assert_allclose(
            ref.derivatives(w, u, y), want, rtol=1e-12, atol=1e-9
        )
        est = reference_estimate(w, levels, 2, 2)
        np.testing.assert_allclose(ref.saturated_estimate(w), est, rtol=0, atol=0)
        fast.set_observer_state(ctx, w)
        fast.get_input_port_observed_system_input().FixValue(ctx, u)
        fast.get_input_port_observed_system_output().FixValue(ctx, y)
        s = fast.internal_state(w)
        c = fast.peaking_scale
        d = fast.EvalTimeDerivatives(ctx).CopyToVector()
        expect = np.where(np.isnan(c), want, want / (c * np.cosh(s)))
        np.testing.assert_allclose(d, expect, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(
            fast.get_output_port_estimated_state().Eval(ctx), est, rtol=1e-14, atol=0
        )


@pytest.mark.parametrize(
    "extra", [[], ["dynamics=python"], ["uncertainty.noise_std=1e-5"]]
)
def test_an_observer_clone_keeps_its_type_and_equations(extra):
    """Clone() of the observer (C++ or Python, with the held-noise split)
    gives the same Python type, name and accessors, and the same derivatives
    from the same estimate and inputs."""
    from drake_ofnmpc import load_scenario
    from drake_ofnmpc.systems.diagrams import build_closed_loop

    _, parts = build_closed_loop(load_scenario("output_feedback", extra))
    obs = parts["observer"]
    clone = obs.Clone()
    assert type(clone) is type(obs) and clone.get_name() == obs.get_name()
    out = []
    for o in (obs, clone):
        ctx = o.CreateDefaultContext()
        o.get_input_port_observed_system_input().FixValue(ctx, [0.4])
        o.get_input_port_observed_system_output().FixValue(ctx, [0.2])
        for i in range(o.num_input_ports()):  # e.g. the noise's own inputs
            if not o.get_input_port(i).HasValue(ctx):
                o.get_input_port(i).FixValue(ctx, np.zeros(o.get_input_port(i).size()))
        out.append(
            (
                o.EvalTimeDerivatives(ctx).CopyToVector(),
                o.get_output_port_estimated_state().Eval(ctx),
            )
        )
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])


# ---------------------------------------------------- the observer's config
THEORY = (Path(__file__).resolve().parents[1] / "docs" / "theory.md").read_text()


def test_the_default_gains_and_levels_are_table_4_1s():
    """ObserverConfig() carries Table 4.1's gains and saturation levels, as
    docs/theory.md §4 states them."""
    c = ObserverConfig()
    assert "Table 4.1: e = 0.01, α = (15, 6), β = (12, 14, 1)." in THEORY
    assert "(|ẑ1| ≤ 5, |ẑ2| ≤ 5), the observer uses sat_σ (|σ̂| ≤ 70)" in THEORY
    assert (c.e, c.alpha, c.beta) == (0.01, [15.0, 6.0], [12.0, 14.0, 1.0])
    assert (c.sat_z1, c.sat_z2, c.sat_sigma) == (5.0, 5.0, 70.0)
    assert c.sat_x1 == c.sat_x2 == np.inf and c.sat_x is c.saturation is None


# m = 60: m·(r + 3) = 300, past the small integers CPython caches (a size
# compared with `is` instead of `==` fails there)
@pytest.mark.parametrize("r, m", [(2, 1), (3, 1), (3, 2), (1, 4), (2, 60)])
def test_what_the_relative_degree_and_channels_size(r, m):
    """β has r + 1 coefficients, sat_x r levels, `saturation` and the
    initial estimate m·(r + 3) entries: one more or one fewer is refused."""
    from math import comb

    beta = [float(comb(r + 1, i)) for i in range(1, r + 2)]  # (s + 1)^(r+1)
    ObserverConfig(beta=beta).validate(r, m)
    for bad in (beta[:-1], beta + [1.0]):
        with pytest.raises(ValueError, match=r"^ObserverConfig\.beta = "):
            ObserverConfig(beta=bad).validate(r, m)
    ObserverConfig(beta=beta, sat_x=[1.0] * r).validate(r, m)
    for bad in ([1.0] * (r - 1), [1.0] * (r + 1), 1.0):
        msg = f"must be {r} levels > 0 (inf: no saturation), one per x̂1, …, x̂r"
        with pytest.raises(ValueError, match=re.escape(msg)):
            ObserverConfig(beta=beta, sat_x=bad).validate(r, m)
    k = m * (r + 3)
    ObserverConfig(beta=beta, saturation=[2.0] * k).validate(r, m)
    for bad in ([2.0] * (k - 1), [2.0] * (k + 1), 2.0):
        with pytest.raises(ValueError, match=rf"must be {k} levels > 0 \(inf: none\)"):
            ObserverConfig(beta=beta, saturation=bad).validate(r, m)
    ObserverConfig(beta=beta, initial_estimate=[0.1] * k).validate(r, m)
    with pytest.raises(ValueError, match=f"must have {k} entries, not {k + 1}"):
        ObserverConfig(beta=beta, initial_estimate=[0.1] * (k + 1)).validate(r, m)
    assert ObserverConfig().initial_state(r, m) == [0.0] * k
    given = ObserverConfig(initial_estimate=list(range(k))).initial_state(r, m)
    assert given == [float(i) for i in range(k)]


def test_observer_config_needs_the_model_sizes():
    with pytest.raises(TypeError):
        ObserverConfig().validate()  # r and m come from the model
    with pytest.raises(ValueError, match=r"^ObserverConfig\.validate\.r = 0:"):
        ObserverConfig().validate(0, 1)
    with pytest.raises(ValueError, match=r"^ObserverConfig\.validate\.m = 0:"):
        ObserverConfig().validate(2, 0)
