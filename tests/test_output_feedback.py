import dataclasses

import numpy as np
import pytest
from budget import unlimited
from reference import reference_closed_loop

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.studies.analysis import error_vs_reference
from drake_ofnmpc.systems.diagrams import build_closed_loop


def test_diagram_is_wired_and_named():
    d, parts = build_closed_loop(load_scenario("output_feedback"))
    names = {s.get_name() for s in d.GetSystems()}
    assert {"manipulator", "observer", "nmpc"} <= names
    assert d.get_name() == "output_feedback_loop"


@pytest.mark.slow
def test_chapter4_closed_loop():
    s = load_scenario("output_feedback")
    r = simulate(s, duration=5.0)
    ref = simulate(dataclasses.replace(s, observer=None), duration=5.0)
    # measured: ‖X(5)‖ 1.3e-5; bounds ≥ 10× the measured values
    assert np.linalg.norm(r.X[-1]) < 1e-3
    # the solver's own inputs, before any clip (QP feasibility tolerance)
    assert np.nanmax(r.diag("max_abs_u_plan")) <= 20.0 + 1e-6
    # Theorem 4.2: the OF loop recovers the SF one; the gap in the link and
    # rotor angles decays (measured 9.5e-4 after 2 s, 8.9e-6 after 4 s).
    e = error_vs_reference(r, ref)
    assert e["max_err_vs_sf_after_2s"] < 1e-2
    assert e["max_err_vs_sf_after_4s"] < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["converged", "rti"])
def test_agrees_with_independent_tight_integration(mode):
    """Drake's closed loop (the scenario's integrator settings: radau3,
    accuracy 5e-6, restarted at every sample) against scipy Radau with the
    analytic Jacobian, inputs held between samples and computed by the same
    controller (tests/reference.py), over the whole 5 s. Measured (2-core
    x86-64, drake 1.51.1): X 4.7e-6, X̂ 4.8e-5, u 4.0e-5 in both modes;
    bounds ≥ 10× those."""
    s = load_scenario("output_feedback", [f"controller.mode={mode}", *unlimited(mode)])
    r = simulate(s)
    ts, Xr, Wr, Ur = reference_closed_loop(s, s.duration)
    idx = [int(np.argmin(np.abs(r.t - t))) for t in ts]
    assert np.allclose(r.t[idx], ts, atol=1e-9)
    assert np.abs(r.X[idx] - Xr).max() < 5e-5
    assert np.abs(r.observer_state[idx, :4] - Wr[:, :4]).max() < 5e-4
    assert np.abs(r.u_samples[:, 0] - Ur).max() < 5e-4


def test_integrator_restart_changes_only_integration_error():
    """Re-initialising the integrator at every sample (the default) against
    one uninterrupted AdvanceTo. Initialize() keeps the step size and drops
    only what an implicit integrator reuses (its Jacobian), so with the
    explicit runge_kutta3 of the state-feedback loop the two runs agree to
    the integration accuracy (1e-8 per unit time; measured: identical), and
    the sample instants are the same: the sampled-data semantics are
    unchanged."""
    s = load_scenario("state_feedback", ["duration=1.0"])
    a = simulate(s)
    b = simulate(dataclasses.replace(s, restart_integrator=False))
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.X, b.X, rtol=0, atol=1e-7)
    np.testing.assert_allclose(a.u_samples, b.u_samples, rtol=0, atol=1e-5)


def test_reference_is_converged():
    """The oracle's rtol 1e-7 agrees with rtol 1e-8 where both finish, far
    inside the tolerances it is used with (5e-5 for X, 5e-4 for X̂ above).
    Measured (2-core x86-64, scipy 1.17.1): X 1.4e-9, X̂ 1.6e-6; bounds at
    ≥ 10× those."""
    s = load_scenario("output_feedback")
    _, Xa, Wa, _ = reference_closed_loop(s, 0.15, 1e-7, 1e-9)
    _, Xb, Wb, _ = reference_closed_loop(s, 0.15, 1e-8, 1e-10)
    assert np.abs(Xa - Xb).max() < 2e-8
    assert np.abs(Wa[:, :4] - Wb[:, :4]).max() < 2e-5


def test_integrator_restart_cuts_the_stiff_loops_steps():
    """What the restart is for: on the stiff output-feedback loop a fresh
    Jacobian at every sample lets radau3 take ~5x fewer steps (a
    deterministic count, not a timing). Measured over 1 s: 1880 steps with
    the restart, 9327 without (ratio 0.20); bound 0.5."""
    s = load_scenario("output_feedback", ["duration=1.0"])
    a = simulate(s)
    b = simulate(dataclasses.replace(s, restart_integrator=False))
    assert a.integrator_steps > 0
    assert a.integrator_steps < 0.5 * b.integrator_steps
