import numpy as np
import pytest

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.analysis import summary


@pytest.mark.slow
def test_chapter3_closed_loop_converges_within_bounds():
    s = load_scenario("state_feedback")
    r = simulate(s, duration=12.0)
    assert np.all(np.abs(r.u_samples) <= 20.0)
    norms = np.linalg.norm(r.X, axis=1)
    below = r.t[norms < 0.05]
    assert below.size and below[0] < 15.0
    assert norms[-1] < 0.05
    assert r.diag("success").all()
    sm = summary(r)
    # Hard problem infeasible at X(0) (SPEC §2 finding), feasible later.
    assert r.diag("hard_feasible")[0] == 0
    assert 0.0 < sm["hard_feasible_from_s"] < 2.0
