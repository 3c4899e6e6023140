import dataclasses

import numpy as np
import pytest
from reference import reference_closed_loop

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.analysis import error_vs_reference
from drake_ofnmpc.diagrams import build_closed_loop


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
    assert np.linalg.norm(r.X[-1]) < 1e-2
    assert np.all(np.abs(r.u_samples) <= 20.0)
    n = min(len(r.t), len(ref.t))
    mask = r.t[:n] >= 3.0
    err = np.abs(r.X[:n, [0, 2]] - ref.X[:n, [0, 2]])[mask]
    assert err.max() < 1e-2
    e = error_vs_reference(r, ref)
    assert e["max_err_vs_sf_after_4s"] <= e["max_err_vs_sf_after_2s"]


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["converged", "rti"])
def test_agrees_with_independent_tight_integration(mode):
    """Drake's closed loop (the scenario's integrator settings: radau3,
    accuracy 5e-6, restarted at every sample) against scipy Radau with the
    analytic Jacobian, inputs held between samples and computed by the same
    controller (tests/reference.py), over the whole 5 s: X and X̂ to 1e-4
    (measured: 5e-6 and 5e-5 in both modes, u to 4e-5)."""
    s = load_scenario("output_feedback", [f"controller.mode={mode}"])
    r = simulate(s)
    ts, Xr, Wr, Ur = reference_closed_loop(s, s.duration)
    idx = [int(np.argmin(np.abs(r.t - t))) for t in ts]
    assert np.allclose(r.t[idx], ts, atol=1e-9)
    assert np.abs(r.X[idx] - Xr).max() < 1e-4
    assert np.abs(r.observer_state[idx, :4] - Wr[:, :4]).max() < 1e-4
    assert np.abs(r.u_samples[:, 0] - Ur).max() < 1e-3


def test_integrator_restart_changes_only_integration_error():
    """Re-initialising the integrator at every sample (the default) against
    one uninterrupted AdvanceTo. Initialize() keeps the step size and drops
    only what an implicit integrator reuses (its Jacobian): with the
    explicit runge_kutta3 of the state-feedback loop the two runs are
    identical, so the restart leaves the sampled-data semantics alone."""
    s = load_scenario("state_feedback", ["duration=1.0"])
    a = simulate(s)
    b = simulate(dataclasses.replace(s, restart_integrator=False))
    assert np.array_equal(a.t, b.t)
    assert np.array_equal(a.X, b.X)
    assert np.array_equal(a.u_samples, b.u_samples)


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
