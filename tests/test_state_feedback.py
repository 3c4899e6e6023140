import numpy as np
import pytest
from reference import thesis_plant
from scipy.integrate import solve_ivp

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.studies.analysis import summary


@pytest.mark.slow
def test_chapter3_closed_loop_converges_within_bounds():
    s = load_scenario("state_feedback")
    r = simulate(s, duration=12.0)
    # The solver's own inputs (before any clip) respect |u| ≤ 20 up to the
    # QP solvers' feasibility tolerance (Clarabel ~1e-8): 1e-6.
    assert np.nanmax(r.diag("max_abs_u_plan")) <= 20.0 + 1e-6
    # The ball ‖X‖ < 0.05 is entered before 8 s (measured 5.71 s) and never
    # left again.
    norms = np.linalg.norm(r.X, axis=1)
    inside = norms < 0.05
    first = int(np.argmax(inside))
    assert inside[first] and r.t[first] < 8.0 and inside[first:].all()
    assert r.diag("success").all()
    sm = summary(r)
    # Hard problem infeasible at X(0) (docs/theory.md §8), feasible later.
    assert r.diag("hard_feasible")[0] == 0
    assert 0.0 < sm["hard_feasible_from_s"] < 2.0


def test_plant_receives_the_held_inputs():
    """The plant integrates exactly the zero-order hold of the logged inputs:
    scipy's DOP853 (rtol 1e-11) on eqs 3.3-3.8 written out above, driven by
    u_samples held on each [t_i, t_{i+1}), reproduces X at every sample to
    1e-6 (Drake's runge_kutta3 at accuracy 1e-8; measured 1.4e-8)."""
    s = load_scenario("state_feedback", ["duration=1.0"])
    r = simulate(s)
    x = np.array(s.X0, float)
    for t0, u in zip(r.t_samples, r.u_samples[:, 0]):
        sol = solve_ivp(
            thesis_plant,
            (t0, t0 + s.controller.delta),
            x,
            args=(u,),
            method="DOP853",
            rtol=1e-11,
            atol=1e-12,
        )
        x = sol.y[:, -1]
        j = int(np.argmin(np.abs(r.t - (t0 + s.controller.delta))))
        if abs(r.t[j] - (t0 + s.controller.delta)) < 1e-9:
            np.testing.assert_allclose(r.X[j], x, rtol=0, atol=1e-6)


@pytest.mark.slow
def test_lemma_3_1_holds_with_the_qih_terminal_region():
    """Lemma 3.1 (docs/theory.md §7) along the 10 s loop with the QIH
    ellipsoid Ω_α as terminal set: ΔV + ∫S ≤ 0 on every interval whose ends
    are hard feasible (measured max −1.5e-7, against the tolerance 3.3e-3
    of the report). The thesis's box is not a QIH region; there the
    decrease fails on a few intervals near t = 0.45 s (docs/report.md)."""
    from drake_ofnmpc.studies.verdicts import (
        lemma_tolerance,
        stage_integrals,
        value_decrease,
    )

    s = load_scenario("state_feedback", ["controller.terminal_set=ellipsoid"])
    r = simulate(s)
    c = s.controller
    S = stage_integrals(r.t, r.X, r.t_samples, r.u_samples, c.Q, c.R)
    V, feas = r.diag("cost"), r.diag("hard_feasible") > 0.5
    res = value_decrease(V, S, feas, lemma_tolerance(V, feas))
    assert res["intervals_checked"] > 900 and res["holds"]
    assert res["max_margin"] < 1e-4
