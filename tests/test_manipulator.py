import math
import re

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.symbolic import Evaluate, Variable
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Linearize, LogVectorOutput, MatrixGain

from drake_ofnmpc.models.flexible_joint import (
    FlexibleJointManipulator,
    FlexibleJointManipulator_,
    ManipulatorParams,
    ManipulatorState,
    manipulator_dynamics,
    manipulator_jacobians,
    mechanical_energy,
    zero_dynamics_lyapunov,
)

P = ManipulatorParams(J_l=1.3, J_r=0.7, Mgl=9.8, k=100.0)


def closed_form(X, u, p):
    z1, z2, x1, x2 = X
    return np.array(
        [
            z2,
            -(p.Mgl / p.J_l) * math.sin(z1) - (p.k / p.J_l) * (z1 - x1),
            x2,
            (p.k / p.J_r) * (z1 - x1) + u / p.J_r,
        ]
    )


def grid():
    vals = np.linspace(-1.5, 1.5, 4)
    for z1 in vals:
        for x1 in vals:
            for v in (-1.0, 0.7):
                for u in (-20.0, 0.0, 13.0):
                    yield np.array([z1, v, x1, -v]), u


def test_table_3_1_defaults():
    p = ManipulatorParams()
    assert (p.J_l, p.J_r, p.Mgl, p.k) == (1.0, 1.0, 9.8, 100.0)


def test_time_derivatives_match_closed_form():
    plant = FlexibleJointManipulator(P)
    ctx = plant.CreateDefaultContext()
    for X, u in grid():
        ctx.SetContinuousState(X)
        plant.get_input_port_u().FixValue(ctx, [u])
        xd = plant.EvalTimeDerivatives(ctx).CopyToVector()
        np.testing.assert_allclose(xd, closed_form(X, u, P), rtol=0, atol=1e-12)


def test_disturbance_port_adds_torque():
    plant = FlexibleJointManipulator(P)
    ctx = plant.CreateDefaultContext()
    ctx.SetContinuousState([0.1, 0.2, 0.3, 0.4])
    plant.get_input_port_u().FixValue(ctx, [1.0])
    plant.get_input_port_disturbance().FixValue(ctx, [2.0])
    xd = plant.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose(
        xd, closed_form([0.1, 0.2, 0.3, 0.4], 3.0, P), rtol=0, atol=1e-12
    )


def test_scalar_types_agree_and_gradient_is_analytic():
    ad_plant = FlexibleJointManipulator_[AutoDiffXd](P)
    sym_plant = FlexibleJointManipulator(P).ToSymbolic()
    float_plant = FlexibleJointManipulator(P)
    for X, u in list(grid())[::7]:
        fctx = float_plant.CreateDefaultContext()
        fctx.SetContinuousState(X)
        float_plant.get_input_port_u().FixValue(fctx, [u])
        f = float_plant.EvalTimeDerivatives(fctx).CopyToVector()
        xu = InitializeAutoDiff(np.concatenate([X, [u]]))[:, 0]
        actx = ad_plant.CreateDefaultContext()
        actx.SetContinuousState(xu[:4])
        ad_plant.get_input_port_u().FixValue(actx, xu[4:])
        fad = ad_plant.EvalTimeDerivatives(actx).CopyToVector()
        np.testing.assert_allclose([v.value() for v in fad], f, rtol=0, atol=1e-12)
        A, B = manipulator_jacobians(X, u, P)
        np.testing.assert_allclose(
            ExtractGradient(fad), np.hstack([A, B]), rtol=0, atol=1e-12
        )
        v = [Variable(n) for n in ("z1", "z2", "x1", "x2")]
        sctx = sym_plant.CreateDefaultContext()
        sctx.SetContinuousState(v)
        sym_plant.get_input_port_u().FixValue(sctx, [u])
        fs = sym_plant.EvalTimeDerivatives(sctx).CopyToVector()
        env = dict(zip(v, X))
        np.testing.assert_allclose(
            [Evaluate([e], env)[0, 0] for e in fs], f, rtol=0, atol=1e-12
        )


def test_linearize_at_origin():
    plant = FlexibleJointManipulator(P)
    ctx = plant.CreateDefaultContext()
    plant.get_input_port_u().FixValue(ctx, [0.0])
    lin = Linearize(
        plant,
        ctx,
        input_port_index=plant.get_input_port_u().get_index(),
        output_port_index=plant.get_output_port_state().get_index(),
    )
    A = np.array(
        [
            [0, 1, 0, 0],
            [-(P.Mgl + P.k) / P.J_l, 0, P.k / P.J_l, 0],
            [0, 0, 0, 1],
            [P.k / P.J_r, 0, -P.k / P.J_r, 0],
        ]
    )
    B = np.array([[0], [0], [0], [1 / P.J_r]])
    np.testing.assert_allclose(lin.A(), A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lin.B(), B, rtol=0, atol=1e-12)


def _simulate(p, X0, gain, T):
    builder = DiagramBuilder()
    plant = builder.AddSystem(FlexibleJointManipulator(p))
    k = builder.AddSystem(MatrixGain(np.asarray(gain, float).reshape(1, 4)))
    builder.Connect(plant.get_output_port_state(), k.get_input_port())
    builder.Connect(k.get_output_port(), plant.get_input_port_u())
    logger = LogVectorOutput(plant.get_output_port_state(), builder, 0.05)
    d = builder.Build()
    sim = Simulator(d)
    ResetIntegratorFromFlags(sim, "runge_kutta5", 0.01)
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    ctx = sim.get_mutable_context()
    plant.GetMyMutableContextFromRoot(ctx).SetContinuousState(X0)
    sim.AdvanceTo(T)
    return logger.FindLog(ctx).data().T


def test_energy_conserved_with_zero_input():
    X = _simulate(P, [0.8, 0.0, -0.3, 0.5], np.zeros(4), 10.0)
    E = np.array([mechanical_energy(x, P) for x in X])
    # RK5 with error control at accuracy 1e-10: drift well below 1e-6 relative.
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-6
    assert np.ptp(X[:, 0]) > 0.5  # it actually moved


def test_zero_dynamics_lyapunov_constant():
    # u = −k(z1 − x1) keeps x1 ≡ x2 ≡ 0 from x1(0) = x2(0) = 0: zero dynamics.
    X = _simulate(P, [0.9, 0.3, 0.0, 0.0], [-P.k, 0.0, P.k, 0.0], 10.0)
    assert np.max(np.abs(X[:, 2:])) < 1e-6  # stays on x1 = 0 to integrator accuracy
    V = np.array([zero_dynamics_lyapunov(x[:2], P) for x in X])
    assert np.max(np.abs(V - V[0])) / V[0] < 1e-6


def test_no_direct_feedthrough_and_named_view():
    plant = FlexibleJointManipulator()
    for i in range(plant.num_input_ports()):
        for o in range(plant.num_output_ports()):
            assert not plant.HasDirectFeedthrough(i, o)
    s = ManipulatorState([1.0, 2.0, 3.0, 4.0])
    assert (s.z1, s.z2, s.x1, s.x2) == (1.0, 2.0, 3.0, 4.0)
    assert re.fullmatch(r"manipulator(_[0-9]+)?", plant.get_name())  # unique default
    assert plant.get_output_port_y().get_name() == "y"


def test_dynamics_function_generic_numpy():
    X = np.array([0.3, -0.2, 0.1, 0.5])
    np.testing.assert_allclose(
        manipulator_dynamics(X, 2.0, P), closed_form(X, 2.0, P), rtol=0, atol=1e-14
    )


def test_batch_functions_equal_closed_form_and_jacobians():
    """The manipulator through the model interface: its generated batch
    functions equal the closed form written out in this file and the
    Jacobian written out in tests/reference.py, to round-off."""
    from reference import thesis_plant_jacobian

    from drake_ofnmpc.models.flexible_joint import flexible_joint_model

    pts = list(grid())
    X = np.array([x for x, _ in pts])
    U = np.array([[u] for _, u in pts])
    model = flexible_joint_model(P)
    F = model.f_batch(np.hstack([X, U]))
    D = model.jac_batch(np.hstack([X, U]))
    A, B = D[:, :, :4], D[:, :, 4:]
    for i, (x, u) in enumerate(pts):
        np.testing.assert_allclose(F[i], closed_form(x, u, P), rtol=0, atol=1e-12)
        Aref = thesis_plant_jacobian(x, P.J_l, P.J_r, P.Mgl, P.k)
        np.testing.assert_allclose(A[i], Aref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            B[i], [[0.0], [0.0], [0.0], [1.0 / P.J_r]], rtol=0, atol=1e-15
        )


@pytest.mark.parametrize("field", ["J_l", "J_r", "Mgl", "k"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "x"])
def test_param_validation(field, bad):
    with pytest.raises(ValueError, match=field):
        ManipulatorParams(**{field: bad})


def test_plant_rejects_wrong_params_type():
    with pytest.raises(ValueError, match="params"):
        FlexibleJointManipulator({"k": 1})


def test_symbolic_plant_matches_leaf_system():
    from drake_ofnmpc.models.flexible_joint import SymbolicFlexibleJointManipulator

    fast = SymbolicFlexibleJointManipulator(P)
    assert re.fullmatch(r"manipulator(_[0-9]+)?", fast.get_name())
    assert [fast.get_input_port(i).get_name() for i in range(2)] == ["u", "disturbance"]
    for i in range(2):
        for o in range(2):
            assert not fast.HasDirectFeedthrough(i, o)
    ctx = fast.CreateDefaultContext()
    for X, u in grid():
        ctx.SetContinuousState(X)
        fast.get_input_port_u().FixValue(ctx, [u - 1.0])
        fast.get_input_port_disturbance().FixValue(ctx, [1.0])
        xd = fast.EvalTimeDerivatives(ctx).CopyToVector()
        np.testing.assert_allclose(xd, closed_form(X, u, P), rtol=0, atol=1e-12)
        assert fast.get_output_port_y().Eval(ctx)[0] == X[2]
        np.testing.assert_array_equal(fast.get_output_port_state().Eval(ctx), X)


def test_unconnected_disturbance_is_named_in_the_error():
    """The C++ plant needs `disturbance` connected (or fixed); Drake's error
    then names the system that reads it, not an anonymous Multiplexer."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    b = DiagramBuilder()
    from drake_ofnmpc import SymbolicFlexibleJointManipulator

    p = b.AddSystem(SymbolicFlexibleJointManipulator())
    c = b.AddSystem(ConstantVectorSource([0.0]))
    b.Connect(c.get_output_port(), p.get_input_port_u())
    sim = Simulator(b.Build())
    with pytest.raises(
        RuntimeError, match=r"\(u1\) of System .*inputs_u_and_disturbance"
    ):
        sim.AdvanceTo(0.01)


def _plants():
    from drake_ofnmpc.models.flexible_joint import SymbolicFlexibleJointManipulator
    from drake_ofnmpc.models.multibody import MultibodyFlexibleJointManipulator
    from drake_ofnmpc.models.two_link import two_link_model

    return {
        "python": lambda: FlexibleJointManipulator(name="a"),
        "symbolic": lambda: SymbolicFlexibleJointManipulator(name="b"),
        "multibody": lambda: MultibodyFlexibleJointManipulator(name="c"),
        "user model": lambda: two_link_model().plant("d"),
    }


@pytest.mark.parametrize("kind", ["python", "symbolic", "multibody", "user model"])
def test_a_plant_clone_keeps_its_type_and_dynamics(kind):
    """Clone() of every plant gives the same Python type, name and port
    accessors, and the same derivatives at a state and input (pydrake's
    own Clone of a Python system returns a wrapper without accessors)."""
    plant = _plants()[kind]()
    clone = plant.Clone()
    assert type(clone) is type(plant) and clone.get_name() == plant.get_name()
    derivs = []
    for sys_ in (plant, clone):
        ctx = sys_.CreateDefaultContext()
        n = ctx.get_continuous_state_vector().size()
        ctx.SetContinuousState(np.random.default_rng(4).uniform(-0.5, 0.5, n))
        m = sys_.get_input_port_u().size()
        sys_.get_input_port_u().FixValue(ctx, np.full(m, 0.3))
        if hasattr(sys_, "get_input_port_disturbance"):
            sys_.get_input_port_disturbance().FixValue(ctx, [0.0])
        derivs.append(sys_.EvalTimeDerivatives(ctx).CopyToVector())
        assert sys_.get_output_port_y().Eval(ctx).size >= 1
    np.testing.assert_array_equal(derivs[0], derivs[1])
