import math

import numpy as np
import pytest
from pydrake.math import DiscreteAlgebraicRiccatiEquation

from drake_ofnmpc.studies.verdicts import (
    ball_entry_time,
    fit_order,
    max_error_after,
    stage_integrals,
    value_decrease,
)


def lqr_loop(n_steps=50):
    """A linear discrete loop with the exact quadratic value function."""
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    Q, R = np.eye(2), np.array([[0.5]])
    S = DiscreteAlgebraicRiccatiEquation(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
    x = np.array([1.0, -0.5])
    V, ell = [], []
    for _ in range(n_steps):
        u = -K @ x
        V.append(x @ S @ x)
        ell.append(x @ Q @ x + u @ R @ u)
        x = A @ x + B @ u
    V.append(x @ S @ x)
    return np.array(V), np.array(ell)


def test_value_decrease_exact_on_lqr():
    V, ell = lqr_loop()
    r = value_decrease(V, ell, np.ones(len(V), bool), tol=1e-12)
    # Bellman: V(x+) − V(x) = −ℓ(x, u) exactly.
    assert r["holds"] and abs(r["max_margin"]) < 1e-12
    assert r["intervals_checked"] == len(ell)


def test_value_decrease_detects_violation_and_skips_infeasible():
    V, ell = lqr_loop()
    V2 = V.copy()
    V2[10] += 1.0  # a jump up: violates at interval 10
    feas = np.ones(len(V), bool)
    r = value_decrease(V2, ell, feas, tol=1e-9)
    assert not r["holds"] and r["max_margin"] > 0.9
    feas[10] = False  # the violation is where the hard problem is infeasible
    r = value_decrease(V2, ell, feas, tol=1e-9)
    assert r["holds"] and r["max_margin_where_infeasible"] > 0.9
    assert r["intervals_checked"] == len(ell) - 2
    none = value_decrease(V, ell, np.zeros(len(V), bool), 1e-9)
    assert not none["holds"] and none["intervals_checked"] == 0


def test_stage_integrals_closed_form():
    t = np.linspace(0, 1, 101)
    X = np.column_stack([np.ones_like(t), t])  # X'QX = 1 + t² with Q = I
    ts = np.array([0.0, 0.5, 1.0])
    U = np.array([[2.0], [1.0], [0.0]])
    out = stage_integrals(t, X, ts, U, np.eye(2), [[3.0]])
    exact = [0.5 + 0.5**3 / 3 + 0.5 * 12, 0.5 + (1 - 0.5**3) / 3 + 0.5 * 3]
    np.testing.assert_allclose(out, exact, rtol=1e-4)


def test_fit_order_recovers_power_law():
    h = np.array([0.04, 0.02, 0.01, 0.005])
    r = fit_order(h, 3.0 * h**2)
    assert abs(r["order"] - 2.0) < 1e-12 and abs(r["C"] - 3.0) < 1e-10
    assert r["r2"] > 1 - 1e-12
    assert math.isnan(fit_order([0.1], [1.0])["order"])


def test_ball_entry_and_error_after():
    t = np.linspace(0, 5, 501)
    X = np.column_stack([np.exp(-t), np.zeros_like(t)])
    assert abs(ball_entry_time(t, X, 0.05) - (-math.log(0.05))) < 0.011
    assert math.isnan(ball_entry_time(t, X + 1.0, 0.05))
    Xs = X + 0.1 * np.exp(-t)[:, None]
    assert (
        abs(max_error_after(t, X, Xs, 1.0) - 0.1 * math.sqrt(2) * math.exp(-1)) < 1e-3
    )


def test_trend_classification_follows_the_stated_criterion():
    """p = −0.184 with R² = 0.999 is a trend (growth as e → 0) by the stated
    criterion (|p| ≥ 0.1, R² ≥ 0.8, ≥ 3 points), not 'no clear trend'."""
    from drake_ofnmpc.studies.verdicts import classify_trend

    h = np.array([0.04, 0.02, 0.01, 0.005])
    grows = fit_order(h, 3.0 * h**-0.184)
    assert classify_trend(grows, "e")[0] == "grows"
    assert "criterion" in classify_trend(grows, "e")[1]
    assert classify_trend(fit_order(h, 2.0 * h**1.0), "e")[0] == "shrinks"
    assert classify_trend(fit_order(h, 0.5 + 0 * h), "e")[0] == "flat"
    noisy = fit_order(h, np.array([1.0, 0.1, 2.0, 0.05]))
    assert classify_trend(noisy, "e")[0] == "undetermined"
    two = fit_order(h[:2], h[:2])
    assert classify_trend(two, "e")[0] == "undetermined"


def test_lemma_tolerance_ignores_slack_penalties():
    """The tolerance scales with V on hard-feasible samples only: a soft
    solution's V (with an L1 slack penalty of weight 1e4) does not inflate
    it."""
    from drake_ofnmpc.studies.verdicts import (
        LEMMA_ABS_TOL,
        LEMMA_REL_TOL,
        lemma_tolerance,
    )

    V = np.array([5e3, 4.0, 3.0, 2.5])  # the first sample needed slacks
    feas = np.array([False, True, True, True])
    assert lemma_tolerance(V, feas) == pytest.approx(
        LEMMA_ABS_TOL + LEMMA_REL_TOL * 4.0
    )


def test_value_decrease_points_the_right_way():
    """Synthetic series: V falling faster than ∫S (margin < 0) holds, V
    falling slower (margin > 0) does not; the boundary ΔV + ∫S = tol holds
    and tol + 1e-9 does not; V rising anywhere does not hold."""
    ell = np.full(10, 0.5)
    feas = np.ones(11, bool)
    V = 10.0 - np.arange(11) * 1.0  # ΔV = −1 < −∫S = −0.5: margin −0.5
    r = value_decrease(V, ell, feas, tol=1e-6)
    assert r["holds"] and r["max_margin"] == pytest.approx(-0.5)
    assert r["holds_fraction"] == 1.0
    slow = 10.0 - np.arange(11) * 0.25  # ΔV = −0.25: margin +0.25
    r = value_decrease(slow, ell, feas, tol=1e-6)
    assert not r["holds"] and r["max_margin"] == pytest.approx(0.25)
    assert r["holds_fraction"] == 0.0
    tol = 0.125
    edge = 10.0 - np.arange(11) * (0.5 - tol)  # margin exactly tol (binary)
    assert value_decrease(edge, ell, feas, tol=tol)["holds"]
    assert not value_decrease(edge, ell, feas, tol=tol - 1e-9)["holds"]
    up = V.copy()
    up[5:] += 2.0  # one jump up
    r = value_decrease(up, ell, feas, tol=1e-6)
    assert not r["holds"] and r["holds_fraction"] == pytest.approx(0.9)


def test_the_lemma_sentence_says_what_the_numbers_say():
    from drake_ofnmpc.studies.report import _lemma_sentence

    ell, feas = np.full(10, 0.5), np.ones(11, bool)
    holds = value_decrease(10.0 - np.arange(11.0), ell, feas, tol=1e-6)
    fails = value_decrease(10.0 - 0.25 * np.arange(11.0), ell, feas, tol=1e-6)
    fails["violations_at_s"] = [0.0, 0.09]
    assert "**holds**" in _lemma_sentence(holds, "Lemma 3.1")
    assert "not hold" not in _lemma_sentence(holds, "Lemma 3.1")
    text = _lemma_sentence(fails, "Lemma 3.1")
    assert "**does not hold** on 2 interval(s) (at t = 0.00–0.09 s)" in text
    assert "on 0 % of the 10 hard-feasible intervals" in text


def test_ball_entry_is_after_the_last_exit():
    """A trajectory that enters the ball, leaves it and enters again: the
    entry time is the second entry (all later points inside), not the
    first."""
    t = np.linspace(0.0, 4.0, 401)
    r = np.where(
        t < 1.0, 1.0 - t, np.where(t < 2.0, 0.5 * (t - 1.0), 0.5 - (t - 2.0) / 4)
    )
    X = np.column_stack([r, np.zeros_like(t)])
    # inside (≤ 0.05) on [0.95, 1.1] and again from t = 3.8
    assert ball_entry_time(t, X, 0.05) == pytest.approx(3.8, abs=0.011)


def test_fit_order_r2_is_the_squared_correlation_and_bad_points_are_dropped():
    """R² of a least-squares line equals the squared correlation of
    (log h, log err) (numpy's corrcoef, independently); points with err ≤ 0,
    h ≤ 0 or non-finite err are left out, and two points suffice."""
    h = np.array([0.04, 0.02, 0.01, 0.005, 0.0025])
    err = np.array([1.0, 0.6, 0.2, 0.15, 0.04])
    r = fit_order(h, err)
    rho = np.corrcoef(np.log(h), np.log(err))[0, 1]
    assert r["r2"] == pytest.approx(rho**2, rel=1e-12) and r["r2"] < 0.99
    p, c = np.polyfit(np.log(h), np.log(err), 1)
    assert r["order"] == pytest.approx(p, rel=1e-12)
    assert r["C"] == pytest.approx(math.exp(c), rel=1e-12)
    bad = fit_order(
        np.append(h, [0.001, 0.0005, -0.01, 0.0, 0.0002]),
        np.append(err, [0.0, math.nan, 0.3, 0.5, -0.1]),
    )
    assert bad["points"] == 5 and bad["order"] == pytest.approx(r["order"], rel=1e-12)
    two = fit_order([0.1, 0.01], [1.0, 0.1])
    assert two["points"] == 2 and two["order"] == pytest.approx(1.0, rel=1e-12)


def test_trend_verdicts_at_the_edges_of_their_criterion():
    """Three points are enough for a trend (the stated minimum); no order
    (None) is undetermined whatever the points."""
    from drake_ofnmpc.studies.verdicts import classify_trend

    h = np.array([0.04, 0.02, 0.01])
    assert classify_trend(fit_order(h, 2.0 * h), "e")[0] == "shrinks"
    none = {"order": None, "r2": 1.0, "points": 5}
    assert classify_trend(none, "e")[0] == "undetermined"


def test_value_decrease_counts_the_boundary_and_ignores_extra_values():
    """holds_fraction counts ΔV + ∫S = tol as holding; values of V beyond
    the n + 1 that n intervals need are ignored."""
    for n in (4, 5):  # an even and an odd count of intervals
        ell = np.full(n, 0.5)
        V = 10.0 - np.arange(n + 1) * (0.5 - 0.125)  # margin exactly 0.125
        extra = np.append(V, [99.0, -99.0])
        r = value_decrease(extra, ell, np.ones(n + 3, bool), tol=0.125)
        assert r["holds"] and r["holds_fraction"] == 1.0
        assert r["intervals_checked"] == n


def test_lemma_tolerance_without_feasible_samples_is_the_absolute_one():
    from drake_ofnmpc.studies.verdicts import LEMMA_ABS_TOL, lemma_tolerance

    assert lemma_tolerance([5.0, 4.0], [False, False]) == LEMMA_ABS_TOL
    assert lemma_tolerance([math.nan, 4.0], [True, False]) == LEMMA_ABS_TOL


def test_stage_integrals_count_every_interval():
    """Three intervals (four samples): one integral each, exact for a
    constant X and a held u."""
    t = np.linspace(0.0, 3.0, 31)
    X = np.ones((t.size, 2))
    ts = np.array([0.0, 1.0, 2.0, 3.0])
    U = np.array([[1.0], [2.0], [3.0], [0.0]])
    out = stage_integrals(t, X, ts, U, np.eye(2), [[1.0]])
    np.testing.assert_allclose(out, [2.0 + 1.0, 2.0 + 4.0, 2.0 + 9.0], rtol=1e-12)


def test_ball_entry_on_the_sphere_and_from_the_start():
    """On the sphere ‖X‖ = r counts as inside; a run inside from its
    first sample enters at its first time (here 0.5, not 0)."""
    t = np.array([0.5, 0.6, 0.7])
    X = np.array([[0.03, 0.04], [0.01, 0.0], [0.0, 0.0]])  # ‖X‖ = 0.05 first
    assert ball_entry_time(t, X, 0.05) == 0.5
    assert ball_entry_time(t, X, 0.049) == pytest.approx(0.6)


def test_max_error_after_includes_its_start_time():
    t = np.array([0.0, 0.5, 1.0])
    X = np.zeros((3, 2))
    Xs = np.array([[9.0, 0.0], [0.0, 3.0], [0.0, 1.0]])
    assert max_error_after(t, X, Xs, 0.5) == 3.0


def test_the_criteria_are_the_documented_ones():
    """The thresholds of the verdicts are those docs/theory.md §7 states."""
    import re
    from pathlib import Path

    from drake_ofnmpc.studies import verdicts as vd

    text = (Path(__file__).parents[1] / "docs" / "theory.md").read_text()
    text = " ".join(text.split())
    m = re.search(r"ΔV \+ ∫S ≤ ([0-9e.\-]+) \+ ([0-9e.\-]+)·max V", text)
    assert m and (float(m[1]), float(m[2])) == (vd.LEMMA_ABS_TOL, vd.LEMMA_REL_TOL)
    m = re.search(
        r"\|p\| ≥ ([0-9.]+) with R² ≥ ([0-9.]+) over at least (\d+) points", text
    )
    assert m and (float(m[1]), float(m[2]), int(m[3])) == (
        vd.TREND_MIN_ORDER,
        vd.TREND_MIN_R2,
        vd.TREND_MIN_POINTS,
    )


def test_trend_thresholds_are_inclusive():
    """|p| = 0.1 exactly and R² = 0.8 exactly are a trend (the criterion is
    |p| ≥ 0.1 with R² ≥ 0.8); just below either is not."""
    from drake_ofnmpc.studies.verdicts import classify_trend

    assert classify_trend({"order": 0.1, "r2": 0.8, "points": 3}, "e")[0] == "shrinks"
    assert classify_trend({"order": -0.1, "r2": 0.8, "points": 3}, "e")[0] == "grows"
    assert classify_trend({"order": 0.0999, "r2": 0.8, "points": 3}, "e")[0] == "flat"
    below = {"order": 0.5, "r2": 0.7999, "points": 3}
    assert classify_trend(below, "e")[0] == "undetermined"


def test_fit_order_r2_of_a_narrow_spread():
    """A spread of log err below 1 (Σ(y − ȳ)² = 0.07): R² is still the
    squared correlation, not 1."""
    h = np.array([0.04, 0.02, 0.01, 0.005])
    err = np.array([1.0, 0.8, 0.85, 0.7])
    r = fit_order(h, err)
    rho = np.corrcoef(np.log(h), np.log(err))[0, 1]
    assert r["r2"] == pytest.approx(rho**2, rel=1e-12) and r["r2"] < 0.9


def test_a_constant_error_fits_flat_with_r2_one():
    """No spread at all (Σ(y − ȳ)² = 0): order 0, R² = 1 by definition."""
    r = fit_order([0.04, 0.02, 0.01], [0.5, 0.5, 0.5])
    assert r["order"] == pytest.approx(0.0, abs=1e-12) and r["r2"] == 1.0


def test_max_error_after_a_time_between_samples():
    t = np.array([0.0, 0.5, 1.0])
    Xs = np.array([[9.0, 0.0], [0.0, 3.0], [0.0, 1.0]])
    assert max_error_after(t, np.zeros((3, 2)), Xs, 0.25) == 3.0


@pytest.mark.parametrize(
    "kind_e, kind_d, word",
    [
        ("shrinks", "shrinks", "holds"),
        ("shrinks", "flat", "holds"),
        ("shrinks", "grows", "holds in part"),
        ("shrinks", "undetermined", "holds in part"),
        ("flat", "shrinks", "holds in part"),
        ("grows", "shrinks", "does not hold"),
        ("undetermined", "shrinks", "cannot be judged"),
    ],
)
def test_recovery_verdict_in_every_direction(kind_e, kind_d, word):
    from drake_ofnmpc.studies.verdicts import recovery_verdict

    assert recovery_verdict(kind_e, kind_d) == word


@pytest.mark.parametrize(
    "entered, total, word",
    [
        (5, 5, "holds"),
        (4, 5, "holds in part"),
        (0, 5, "does not hold"),
        (0, 0, "cannot be judged"),
        (1, 1, "holds"),  # one case is a study
        (1, 2, "holds in part"),  # one case in is "some"
        (0, 1, "does not hold"),
        (300, 300, "holds"),  # counts past the integers CPython caches
        (299, 300, "holds in part"),
    ],
)
def test_ball_verdict_at_and_around_its_boundaries(entered, total, word):
    from drake_ofnmpc.studies.verdicts import ball_verdict

    # counts made at run time, as a study makes them (not the test's constants)
    assert ball_verdict(int(str(entered)), int(str(total))) == word
