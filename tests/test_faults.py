"""Faults: the loop keeps running, u stays finite and within bounds, and the
diagnostics say what happened. Nothing raises mid-simulation."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.systems.diagrams import MeasurementChannel
from drake_ofnmpc.systems.scenario import FaultConfig


def check_loop(r):
    assert r.ok and np.all(np.isfinite(r.X))
    assert np.all(np.isfinite(r.u_samples))
    # the solutions' own inputs (not the clipped output) within the bound
    plan_u = r.diag("max_abs_u_plan")
    assert np.all(np.nan_to_num(plan_u) <= 20.0 + 1e-6)
    if r.observer_state is not None:
        assert np.all(np.isfinite(r.observer_state))


def test_solver_failure_window_falls_back_and_recovers():
    r = simulate(
        load_scenario(
            "output_feedback",
            [
                "duration=0.3",
                "faults.solver_failure_start=0.1",
                "faults.solver_failure_end=0.2",
            ],
        )
    )
    check_loop(r)
    inside = (r.t_samples >= 0.1 - 1e-9) & (r.t_samples < 0.2 - 1e-9)
    assert np.all(r.diag("success")[inside] == 0)
    assert np.all(r.diag("fallback")[inside] > 0)
    assert np.all(r.diag("success")[~inside] == 1)


def test_infeasible_hard_problem_uses_fallback():
    # Hard constraints (no slacks) with the thesis's X(0): infeasible.
    r = simulate(
        load_scenario(
            "state_feedback", ["duration=0.1", "controller.soft_constraints=false"]
        )
    )
    check_loop(r)
    assert r.diag("success")[0] == 0 and r.diag("fallback")[0] == 2
    assert r.diag("hard_feasible").sum() == 0


@pytest.mark.parametrize("kind", ["measurement_nan", "dropout"])
def test_measurement_faults_keep_the_observer_finite(kind):
    r = simulate(
        load_scenario(
            "output_feedback",
            ["duration=0.3", f"faults.{kind}_start=0.1", f"faults.{kind}_end=0.15"],
        )
    )
    check_loop(r)
    assert np.all(r.diag("invalid_state") == 0)  # the channel held y
    # The diagnostics port says the measurement was faulty (held). At the
    # window's edges the controller and the channel update at the same
    # instant (to round-off), so the edge samples may show either value.
    t = r.t_samples
    inside = (t > 0.1 + 1e-6) & (t < 0.15 - 1e-6)
    outside = (t < 0.1 - 1e-6) | (t > 0.15 + 1e-6)
    assert inside.sum() == 4
    assert np.all(r.diag("measurement_fault")[inside] == 1)
    assert np.all(r.diag("measurement_fault")[outside] == 0)


def test_channel_holds_last_good_value():
    f = FaultConfig(
        measurement_nan_start=0.2,
        measurement_nan_end=0.3,
        dropout_start=0.5,
        dropout_end=0.6,
    )
    b = DiagramBuilder()
    src = b.AddSystem(Sine(1.0, 2.0, 0.0, 1))
    ch = b.AddSystem(MeasurementChannel(f))
    b.Connect(src.get_output_port(0), ch.get_input_port(0))
    ly = LogVectorOutput(ch.get_output_port(0), b, 1e-3)
    lf = LogVectorOutput(ch.get_output_port(1), b, 1e-3)
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(0.8)
    ctx = sim.get_context()
    t = ly.FindLog(ctx).sample_times()
    y = ly.FindLog(ctx).data()[0]
    flag = lf.FindLog(ctx).data()[0]
    assert np.all(np.isfinite(y))
    nan_win = (t > 0.201) & (t < 0.299)
    drop_win = (t > 0.501) & (t < 0.599)
    assert np.ptp(y[nan_win]) == 0 and np.ptp(y[drop_win]) == 0
    assert abs(y[nan_win][0] - math.sin(2 * 0.199)) < 3e-3
    assert np.all(flag[nan_win] == 1) and np.all(flag[drop_win] == 1)
    ok = (t < 0.199) | ((t > 0.301) & (t < 0.499)) | (t > 0.601)
    np.testing.assert_allclose(y[ok], np.sin(2 * t[ok]), rtol=0, atol=1e-12)
    assert np.all(flag[ok] == 0)


def test_fault_config_validation():
    with pytest.raises(ValueError, match="dropout_start"):
        load_scenario("output_feedback", ["faults.dropout_start=.nan"])
