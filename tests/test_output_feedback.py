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
def test_agrees_with_independent_tight_integration():
    """Drake's closed loop (radau3, accuracy 1e-5, the scenario default)
    against scipy Radau with the analytic Jacobian, inputs held between
    samples (tests/reference.py), over the whole 5 s: X and X̂ to 1e-4."""
    s = load_scenario("output_feedback")
    r = simulate(s)
    ts, Xr, Wr, Ur = reference_closed_loop(s, s.duration)
    idx = [int(np.argmin(np.abs(r.t - t))) for t in ts]
    assert np.allclose(r.t[idx], ts, atol=1e-9)
    assert np.abs(r.X[idx] - Xr).max() < 1e-4
    assert np.abs(r.observer_state[idx, :4] - Wr[:, :4]).max() < 1e-4
    assert np.abs(r.u_samples[:, 0] - Ur).max() < 1e-3


def test_reference_is_converged():
    """The oracle's rtol 1e-7 agrees with rtol 1e-8 where both finish."""
    s = load_scenario("output_feedback")
    _, Xa, Wa, _ = reference_closed_loop(s, 0.15, 1e-7, 1e-9)
    _, Xb, Wb, _ = reference_closed_loop(s, 0.15, 1e-8, 1e-10)
    assert np.abs(Xa - Xb).max() < 1e-8
    assert np.abs(Wa[:, :4] - Wb[:, :4]).max() < 1e-6
