import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drake_ofnmpc import load_scenario, manipulator_dynamics, simulate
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
    """Plant + observer integrated by scipy Radau at rtol 1e-10 with the
    controller's input held between samples (the same controller logic,
    called at each sample from scipy's estimate)."""
    T = 0.02
    s = load_scenario("output_feedback")
    r = simulate(s, duration=T)
    _, parts = build_closed_loop(s)
    ctrl, obs = parts["controller"], parts["observer"]
    p = s.plant
    ctx = ctrl.CreateDefaultContext()
    plan = ctx.get_discrete_state(1).CopyToVector()
    meta = ctx.get_discrete_state(2).CopyToVector()
    y = np.concatenate([s.X0, s.observer.initial_estimate])
    delta = s.controller.delta
    Xs, Ws = [y[:4].copy()], [y[4:].copy()]

    def rhs(t, y, u):
        return np.concatenate(
            [
                manipulator_dynamics(y[:4], u, p),
                obs.derivatives(y[4:], u, y[2]),
            ]
        )

    for i in range(int(round(T / delta))):
        xhat = obs.saturated_estimate(y[4:])
        u, plan, meta, *_ = ctrl.compute(xhat, plan, meta)
        sol = solve_ivp(
            rhs,
            (i * delta, (i + 1) * delta),
            y,
            method="Radau",
            rtol=1e-10,
            atol=1e-12,
            args=(float(u[0]),),
        )
        y = sol.y[:, -1]
        Xs.append(y[:4].copy())
        Ws.append(y[4:].copy())
    Xs, Ws = np.array(Xs), np.array(Ws)
    idx = [int(np.argmin(np.abs(r.t - k * delta))) for k in range(len(Xs))]
    assert np.abs(r.X[idx] - Xs).max() < 1e-4
    assert np.abs(r.observer_state[idx, :4] - Ws[:, :4]).max() < 1e-4
