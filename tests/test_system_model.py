"""The model interface: one f in, the derivatives and the plant derived.
Oracles: Drake's AutoDiff of the user's own function, the manipulator's
closed form, scipy's integration of the user's function."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.systems.analysis import Simulator
from scipy.integrate import solve_ivp

from drake_ofnmpc import (
    ManipulatorParams,
    PredictionModel,
    SystemModel,
    manipulator_dynamics,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))
from custom_system import cart_pole  # noqa: E402

P = ManipulatorParams()


def manipulator_model():
    return SystemModel(
        lambda X, u: manipulator_dynamics(X, u[0], P),
        4,
        1,
        output=lambda X: [X[2]],
        name="flexible_joint",
    )


@pytest.mark.parametrize(
    "f, n, m",
    [(cart_pole, 4, 1), (lambda X, u: manipulator_dynamics(X, u[0], P), 4, 1)],
)
def test_generated_jacobians_equal_autodiff(f, n, m):
    """The generated [∂f/∂X ∂f/∂u] equals Drake's AutoDiff of the user's
    function at random points, one at a time and stacked (bound 1e-12;
    measured 1.8e-15)."""
    model = SystemModel(f, n, m)
    rng = np.random.default_rng(4)
    XU = rng.uniform(-2, 2, size=(30, n + m))
    J = model.jac_batch(XU)
    F = model.f_batch(XU)
    for i, xu in enumerate(XU):
        ad = InitializeAutoDiff(xu).ravel()
        fa = np.array(f(ad[:n], ad[n:]))
        np.testing.assert_allclose(J[i], ExtractGradient(fa), rtol=0, atol=1e-12)
        np.testing.assert_allclose(F[i], [v.value() for v in fa], rtol=0, atol=1e-12)
        np.testing.assert_allclose(model.jac_batch(xu), J[i], rtol=0, atol=0)


def test_manipulator_through_the_interface_equals_the_closed_form():
    model = manipulator_model()
    hand = PredictionModel.for_manipulator(P)
    XU = np.random.default_rng(5).uniform(-2, 2, size=(40, 5))
    np.testing.assert_allclose(
        model.f_batch(XU), hand.f_batch_xu(XU), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        model.jac_batch(XU), hand.jac_batch_xu(XU), rtol=0, atol=1e-12
    )
    assert model.p == 1


def test_plant_system_integrates_the_users_function():
    """The generated Drake plant (SymbolicVectorSystem) against scipy on the
    user's own function, open loop with u = 1: to 1e-6 (Drake's default
    integrator at accuracy 1e-9; measured ~1e-9)."""
    model = SystemModel(cart_pole, 4, 1, name="cart_pole")
    plant = model.plant()
    sim = Simulator(plant)
    sim.get_mutable_integrator().set_target_accuracy(1e-9)
    ctx = sim.get_mutable_context()
    plant.get_input_port(0).FixValue(ctx, [1.0])
    x0 = [0.1, 0.2, 0.0, 0.0]
    ctx.SetContinuousState(x0)
    sim.AdvanceTo(0.5)
    ref = solve_ivp(
        lambda t, x: cart_pole(x, [1.0]),
        (0, 0.5),
        x0,
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        ctx.get_continuous_state_vector().CopyToVector(),
        ref.y[:, -1],
        rtol=0,
        atol=1e-6,
    )
    assert plant.get_name().startswith("cart_pole")
    X = plant.get_output_port_state().Eval(ctx)
    np.testing.assert_allclose(
        plant.get_output_port_y().Eval(ctx), X, rtol=0, atol=0
    )  # h = X


def _math_sin(X, u):
    return np.array([X[1], -math.sin(X[0]) + u[0]])


@pytest.mark.parametrize(
    "kw, needle",
    [
        (dict(dynamics=_math_sin, n=2, m=1), "not math.*"),
        (
            dict(
                dynamics=lambda X, u: np.array([X[1], -np.sin(X[0]) + u[0] + 1.0]),
                n=2,
                m=1,
            ),
            "f(0, 0) = [0.0, 1.0]: the origin must be an equilibrium",
        ),
        (
            dict(dynamics=lambda X, u: np.array([X[1]]), n=2, m=1),
            "returns 1 entries, must return 2",
        ),
        (
            dict(
                dynamics=lambda X, u: np.array(
                    [X[1], np.sqrt(X[0] + 0.5) - np.sqrt(0.5) + u[0]]
                ),
                n=2,
                m=1,
            ),
            "the derivatives of f are not finite at (X, u) = [-",
        ),
        (
            dict(
                dynamics=lambda X, u: np.array([X[1], X[0] ** (1 / 3) + u[0]]), n=2, m=1
            ),
            "the derivatives of f at the origin are not finite",
        ),
        (
            dict(
                dynamics=lambda X, u: np.array([X[1], -np.abs(X[0]) * X[0] + u[0]]),
                n=2,
                m=1,
            ),
            "write f with smooth functions",
        ),
        (
            dict(dynamics=lambda X, u: np.array([X[1], -X[0] + u[0]]), n=2, m=2),
            "do not enter f(X, u) (m = 2)",
        ),
        (dict(dynamics="f", n=2, m=1), "must be a function"),
        (dict(dynamics=lambda X, u: X, n=0, m=1), ".n = 0"),
        (dict(dynamics=lambda X, u: X, n=2, m=1, state_names=["a"]), "state_names"),
    ],
)
def test_rejections_name_the_problem(kw, needle):
    with pytest.raises(ValueError) as err:
        SystemModel(**kw)
    assert needle in str(err.value)


def _branching(X, u):
    if X[0] > 0:  # a Python branch on the state: cannot be traced
        return np.array([X[1], -X[0] + u[0]])
    return np.array([X[1], -2.0 * X[0] + u[0]])


def test_a_python_branch_on_the_state_is_named_with_its_line():
    """Drake's "You should not call `__bool__` on `Formula`" becomes one
    line naming the model, the function's file and line, and the fix."""
    import inspect

    line = inspect.getsourcelines(_branching)[1] + 1
    with pytest.raises(ValueError) as err:
        SystemModel(_branching, n=2, m=1, name="branchy")
    msg = str(err.value)
    assert msg.startswith("SystemModel('branchy').dynamics: branches on a symbolic")
    assert f"(test_system_model.py, line {line})" in msg
    assert "smooth functions" in msg and "__bool__" not in msg


def test_normal_form_of_the_manipulator_equals_the_hand_derived_one():
    """SystemModel.normal_form() of the manipulator (derived from f alone)
    against manipulator_normal_form (written from docs/theory.md §4): the
    same c_σ, φ, a and gradients at random points."""
    from drake_ofnmpc import manipulator_normal_form

    nf = manipulator_model().normal_form()
    ref = manipulator_normal_form(P)
    assert nf.r == 2 and nf.c_sigma == pytest.approx(ref.c_sigma, rel=1e-14)
    rng = np.random.default_rng(6)
    for _ in range(10):
        z, x, u = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2), rng.uniform(-20, 20)
        assert nf.phi(z, x) == pytest.approx(ref.phi(z, x), abs=1e-12)
        assert nf.a(x, u) == pytest.approx(ref.a(x, u), abs=1e-12)
        np.testing.assert_allclose(
            nf.grad_phi(z, x), ref.grad_phi(z, x), rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(
            nf.grad_a(x, u), ref.grad_a(x, u), rtol=0, atol=1e-12
        )


@pytest.mark.parametrize(
    "f, needle",
    [
        (
            lambda X, u: np.array([X[1] + X[2], -X[0], X[3], X[0] + u[0]]),
            "z1' must equal z2",
        ),
        (
            lambda X, u: np.array([X[1], -X[0] + u[0], X[3], X[0] + u[0]]),
            "must not depend on u",
        ),
        (lambda X, u: np.array([X[1], -X[0], X[3], X[0] ** 3 + u[0]]), "affine in z1"),
        (
            lambda X, u: np.array([X[1], -X[0], X[3], u[0] - X[2]]),
            "non-zero coefficient",
        ),
        (
            lambda X, u: np.array([X[1], -X[0], X[3] + X[1], X[0] + u[0]]),
            "x1' must equal x2",
        ),
    ],
)
def test_normal_form_rejects_systems_outside_the_class(f, needle):
    with pytest.raises(ValueError, match="not of the class") as err:
        SystemModel(f, 4, 1).normal_form()
    assert needle in str(err.value)


@pytest.mark.slow
@pytest.mark.parametrize("loop", ["state", "output"])
def test_custom_system_example_converges(loop):
    """examples/custom_system.py: the cart-pole under state feedback from
    (0.5, 0.3, 0, 0), and the relative-degree-3 system under output feedback
    (the observer of its derived normal form) from (0.3, 0, 0.2, 0, 0) with
    a zero initial estimate, both to ‖X‖ < 0.05 (exit 0; measured 0.019 and
    0.019), every sample successful — with the largest budget allowed
    (100·δ ≥ 4 s), so that a loaded machine cannot make one run out of time."""
    p = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "custom_system.py"),
            "--loop",
            loop,
            "--time-budget",
            "4.0",
        ],  # fmt: skip
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    assert '"all_succeeded": true' in p.stdout


def test_model_from_a_scalar_convertible_drake_system():
    """SystemModel.from_system on Drake's PendulumPlant: the generated
    Jacobians equal Drake's own first-order Taylor approximation of the
    system at random states (to 1e-12), the model drives an NMPC, and a
    Python system without scalar conversion is refused by name."""
    from pydrake.examples import PendulumPlant
    from pydrake.systems.framework import LeafSystem
    from pydrake.systems.primitives import FirstOrderTaylorApproximation

    from drake_ofnmpc import ControllerConfig, NmpcController

    plant = PendulumPlant()
    model = SystemModel.from_system(plant, name="pendulum")
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(8)
    for _ in range(5):
        x, u = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 1)
        ctx.SetContinuousState(x)
        plant.get_input_port(0).FixValue(ctx, u)
        lin = FirstOrderTaylorApproximation(plant, ctx)
        A, B = model.jacobians(x, u)
        np.testing.assert_allclose(A, lin.A(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(B, lin.B(), rtol=0, atol=1e-12)
    c = NmpcController(
        ControllerConfig(
            Q=np.eye(2).tolist(), R=[[1.0]], x_max=None, terminal_set="ellipsoid"
        ),
        model.prediction_model(),
    )
    plan, meta = c.plan_and_meta(c.CreateDefaultContext())
    u, *_, status = c.compute(np.array([0.5, 0.0]), plan, meta)
    assert status == "converged" and np.isfinite(u).all()

    class NotConvertible(LeafSystem):
        def __init__(self):
            LeafSystem.__init__(self)
            self.DeclareContinuousState(1)
            self.DeclareVectorInputPort("u", 1)

    with pytest.raises(ValueError, match="is not scalar-convertible"):
        SystemModel.from_system(NotConvertible())


def test_a_saturation_level_for_every_estimate():
    """ObserverConfig.sat_x: one level per x̂1, …, x̂r (here r = 3), applied
    to what the controller sees; a wrong number of levels is refused."""
    from custom_system import chain3

    from drake_ofnmpc import ExtendedHighGainObserver, ObserverConfig

    model = SystemModel(chain3, 5, 1, output=lambda X: [X[2]])
    cfg = ObserverConfig(
        e=0.05,
        beta=[4.0, 6.0, 4.0, 1.0],
        initial_estimate=[0.0] * 6,
        sat_x=[math.inf, 1.5, 0.5],
    )
    obs = ExtendedHighGainObserver(model.normal_form(), cfg)
    w = np.array([0.0, 9.0, 3.0, -2.0, 3.0, 0.0])  # (ẑ1, ẑ2, x̂1, x̂2, x̂3, σ̂)
    np.testing.assert_array_equal(obs.saturated_estimate(w), [0.0, 5.0, 3.0, -1.5, 0.5])
    with pytest.raises(
        ValueError, match="ObserverConfig.sat_x = \\[1.0, 1.0\\]: must be 3 levels"
    ):
        ObserverConfig(
            beta=[4.0, 6.0, 4.0, 1.0], initial_estimate=[0.0] * 6, sat_x=[1.0, 1.0]
        ).validate(r=3, m=1)
