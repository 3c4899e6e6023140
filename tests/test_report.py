"""The report's words come from the configuration and the results, never
from text written for the thesis's settings (studies/report.py)."""

import math

from drake_ofnmpc import load_scenario
from drake_ofnmpc.studies import report


def test_roa_setup_names_the_grid_weights_and_estimate_it_was_given():
    of = load_scenario(
        "output_feedback",
        [
            "X0=[0.7, 0.0, 0.5, 0.0]",
            "observer.initial_estimate=[0.8, 0.0, 0.7, -0.1, 0.0]",
            "controller.Q=[[3,0,0,0],[0,3,0,0],[0,0,3,0],[0,0,0,3]]",
            "controller.R=[[0.5]]",
        ],
    )
    rows = [{"z1": -1.0, "x1": -2.0}, {"z1": 1.0, "x1": 2.0}, {"z1": 0.0, "x1": 0.5}]
    text = report._roa_setup({"output": {"axes": ("z1", "x1"), "rows": rows}}, of)
    assert "(z1, x1) ∈ [-1, 1] × [-2, 2]" in text
    assert "Q = 3 I, R = 0.5" in text
    assert "X̂(0) − X(0) = (0.1, 0, 0.2, -0.1)" in text
    only_state = report._roa_setup({"state": {"axes": ("z1", "x1"), "rows": rows}}, of)
    assert "estimation error" not in only_state


def test_ball_radius_is_the_one_the_cases_used():
    assert report._ball_radius([{"ball_radius": 0.02}, {"ball_radius": "0.02"}]) == 0.02
    assert math.isnan(
        report._ball_radius([{"ball_radius": 0.02}, {"ball_radius": 0.1}])
    )
    assert math.isnan(report._ball_radius([{}]))


def test_terminal_set_in_words():
    c = load_scenario("state_feedback", ["controller.terminal_box=[0.1,0.2,0.3,0.4]"])
    assert report._terminal_text(c.controller) == "box |X_j| ≤ [0.1, 0.2, 0.3, 0.4]"
    e = load_scenario("two_link").controller
    assert report._terminal_text(e) == "QIH ellipsoid Ω_α (certified α)"


def test_best_e_is_chosen_among_converged_loops_only():
    """Where the cheapest loop has not settled and a dearer one has, the
    dearer one is best; with none converged there is no best."""
    from drake_ofnmpc.studies.robustness import _delay_finding, best_converged

    rows = [
        {"e": 0.01, "cost": 20.0, "converged": False},  # cheapest, not settled
        {"e": 0.02, "cost": 30.0, "converged": "True"},
        {"e": 0.04, "cost": 25.0, "converged": True},
    ]
    assert best_converged(rows)["e"] == 0.04
    assert best_converged(rows[:1]) is None
    finding = _delay_finding(
        [
            {"delay": 0.0, "compensation": False, "cost": 7.0},
            {"delay": 0.01, "compensation": "False", "cost": 9.0},
            {"delay": 0.01, "compensation": "True", "cost": 7.5},
        ]
    )
    assert finding == (
        "Finding: with no delay the cost is 7; τ = 0.01 s: cost 9 without "
        "compensation, 7.5 with."
    )
