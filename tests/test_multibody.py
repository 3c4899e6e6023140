"""The multibody model (package SDF, Drake's MultibodyPlant) against the
closed-form manipulator, and the Meshcat scene."""

import dataclasses

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from drake_ofnmpc import (
    ManipulatorParams,
    load_scenario,
    manipulator_dynamics,
    simulate,
)
from drake_ofnmpc.models.multibody import (
    GRAVITY,
    MultibodyFlexibleJointManipulator,
    add_flexible_joint,
)
from drake_ofnmpc.systems.plants import FlexibleJoint

PARAMS = [ManipulatorParams(), ManipulatorParams(J_l=0.3, J_r=2.0, Mgl=20.0, k=55.0)]


@pytest.mark.parametrize("p", PARAMS)
def test_sdf_has_the_scenario_inertias(p):
    """Drake's own multibody dynamics of the SDF, in q = (θr, φ = θl − θr):
    M(q) = [[J_r + J_l, J_l], [J_l, J_l]] and the gravity generalized force
    −Mgl sin(θr + φ)·(1, 1), at random q, to round-off."""
    plant = MultibodyPlant(0.0)
    plant.mutable_gravity_field().set_gravity_vector([0, 0, -GRAVITY])
    add_flexible_joint(plant, p)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(2)
    for q in rng.uniform(-3, 3, size=(5, 2)):
        plant.SetPositions(ctx, q)
        M = plant.CalcMassMatrix(ctx)
        want = np.array([[p.J_r + p.J_l, p.J_l], [p.J_l, p.J_l]])
        np.testing.assert_allclose(M, want, rtol=1e-12, atol=1e-12)
        tau_g = plant.CalcGravityGeneralizedForces(ctx)
        np.testing.assert_allclose(
            tau_g, -p.Mgl * np.sin(q[0] + q[1]) * np.ones(2), rtol=1e-12, atol=1e-12
        )


@pytest.mark.parametrize("p", PARAMS)
def test_multibody_plant_derivatives_equal_the_closed_form(p):
    """X' of the multibody plant (mapped to X) equals manipulator_dynamics
    at random states and inputs, to round-off."""
    mb = MultibodyFlexibleJointManipulator(p)
    ctx = mb.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(5):
        X = rng.uniform(-2, 2, 4)
        u, d = rng.uniform(-20, 20, 2)
        mb.set_state(ctx, X)
        mb.get_input_port_u().FixValue(ctx, [u])
        mb.get_input_port_disturbance().FixValue(ctx, [d])
        np.testing.assert_allclose(
            mb.get_output_port_state().Eval(ctx), X, rtol=0, atol=1e-14
        )
        assert mb.get_output_port_y().Eval(ctx)[0] == pytest.approx(X[2], abs=1e-14)
        qv_dot = mb.EvalTimeDerivatives(ctx).CopyToVector()  # (θr', φ', θr'', φ'')
        Xdot = np.array(
            [qv_dot[0] + qv_dot[1], qv_dot[2] + qv_dot[3], qv_dot[0], qv_dot[2]]
        )
        np.testing.assert_allclose(
            Xdot, manipulator_dynamics(X, u + d, p), rtol=1e-10, atol=1e-10
        )


@pytest.mark.slow
def test_multibody_truth_plant_closed_loop_agrees_with_the_closed_form():
    """The state-feedback loop of Table 3.2 over 2 s with the MultibodyPlant
    as the true plant and with the closed form, both with runge_kutta3 at
    accuracy 1e-12: the same loop to 1e-8, the issue's bound (measured X
    9.2e-12, u 9.8e-10)."""
    ov = ["duration=2.0", "simulator.accuracy=1e-12"]
    a = simulate(load_scenario("state_feedback", ov))
    b = simulate(load_scenario("state_feedback", [*ov, "plant=!Multibody {}"]))
    assert a.ok and b.ok
    np.testing.assert_allclose(b.X, a.X, rtol=0, atol=1e-8)
    np.testing.assert_allclose(b.u_samples, a.u_samples, rtol=0, atol=1e-6)


def test_multibody_output_feedback_runs():
    s = load_scenario("output_feedback", ["duration=0.1", "plant=!Multibody {}"])
    r = simulate(s)
    ref = simulate(
        dataclasses.replace(s, plant=FlexibleJoint(**dataclasses.asdict(s.plant)))
    )
    # radau3 at 5e-6 on both: measured 4.3e-8; bound 1e-6
    assert r.ok and np.abs(r.X - ref.X).max() < 1e-6
