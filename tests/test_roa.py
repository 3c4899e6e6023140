"""Region-of-attraction maps (`ofnmpc roa`, studies/roa.py): the grid and
its initial estimates, the verdict's description against hand-made maps,
a map point against a direct simulation, and the command."""

import csv
import math

import numpy as np
import pytest

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.cli import main
from drake_ofnmpc.studies.roa import describe, roa_cases, sentence


def _value(overrides, key):
    (v,) = [o.split("=", 1)[1] for o in overrides if o.startswith(key + "=")]
    return [float(x) for x in v.strip("[]").split(",")]


def test_grid_covers_the_state_box_symmetrically():
    cases, axes, grids = roa_cases("output_feedback", ["duration=0.1"], n=5)
    assert axes == ("z1", "x1")
    for g in grids:  # the whole box ±x_max = ±1.5, symmetric about 0
        np.testing.assert_allclose(g, [-1.5, -0.75, 0.0, 0.75, 1.5])
    assert len(cases) == 25
    X0s = {tuple(_value(c["overrides"], "X0")) for c in cases}
    assert (-1.5, 0.0, 1.5, 0.0) in X0s and (0.75, 0.0, -0.75, 0.0) in X0s
    assert all("observer=null" in c["overrides"] for c in cases)  # state loop


def test_output_feedback_initial_estimate_rules():
    base = load_scenario("output_feedback")
    err = np.array(base.observer.initial_estimate[:4]) - np.array(base.X0)
    cases, _, _ = roa_cases("output_feedback", [], n=3, loop="output")
    for c in cases:
        X0 = np.array(_value(c["overrides"], "X0"))
        w = np.array(_value(c["overrides"], "observer.initial_estimate"))
        np.testing.assert_allclose(w[:4], X0 + err)  # the scenario's own error
        assert w[4] == base.observer.initial_estimate[4]
    cases, _, _ = roa_cases(
        "output_feedback", [], n=3, loop="output", estimate="measured"
    )
    for c in cases:
        X0 = np.array(_value(c["overrides"], "X0"))
        w = np.array(_value(c["overrides"], "observer.initial_estimate"))
        np.testing.assert_array_equal(w, [0.0, 0.0, X0[2], 0.0, 0.0])  # x̂1 = y


def test_bad_slices_are_refused_with_named_errors():
    with pytest.raises(ValueError, match=r"roa.axes = \['z1', 'q9'\]"):
        roa_cases("output_feedback", [], axes=("z1", "q9"))
    with pytest.raises(ValueError, match="roa.axes"):
        roa_cases("output_feedback", [], axes=("z1", "z1"))
    with pytest.raises(ValueError, match="roa.loop = 'output': .* no observer"):
        roa_cases("state_feedback", [], loop="output")
    with pytest.raises(ValueError, match="roa.n = 1"):
        roa_cases("output_feedback", [], n=1)
    with pytest.raises(ValueError, match="lo < hi"):
        roa_cases("output_feedback", [], lo=1.0, hi=-1.0)


def test_describe_against_hand_made_maps():
    pts = [(a, b) for a in (-1.0, 0.0, 1.0) for b in (-1.0, 0.0, 1.0)]
    rows = [
        {
            "z1": a,
            "x1": b,
            "converged": not (a == 1.0 and b == 1.0),
            "hard_feasible_at_0": abs(a) + abs(b) <= 1.0,
            "ball_entry_time_s": 1.0 + abs(a) + 2 * abs(b),
        }
        for a, b in pts
    ]
    v = describe(rows, ("z1", "x1"))
    assert (v["points"], v["converged"], v["hard_feasible_at_0"]) == (9, 8, 5)
    assert v["nearest_failure"]["point"] == (1.0, 1.0)
    assert v["nearest_failure"]["radius"] == pytest.approx(math.sqrt(2))
    assert v["symmetric_pairs"] == "7/9"  # (1, 1) against (−1, −1) and back
    assert v["slowest"]["entry_s"] == 4.0
    text = sentence(v, ("z1", "x1"), "state")
    assert "8/9 initial states converge" in text and "(1, 1)" in text
    assert "does not converge within the run at 1 points" in text
    assert "agree (both converge, or both do not)" in text
    assert "(at (1, 1))" in text  # up to 8 failing points are listed
    ok = describe([dict(r, converged=True) for r in rows], ("z1", "x1"))
    assert "fails nowhere" in sentence(ok, ("z1", "x1"), "state")
    many = describe([dict(r, converged=r["z1"] > 0) for r in rows], ("z1", "x1"))
    assert many["failures"] and "(at " in sentence(many, ("z1", "x1"), "state")
    nine = describe([dict(r, converged=False) for r in rows], ("z1", "x1"))
    assert "(at " not in sentence(nine, ("z1", "x1"), "state")  # 9 > 8: box only


def test_a_map_point_equals_its_direct_simulation(tmp_path):
    """The command's point (0.75, −0.75) against `simulate` of the same
    scenario built here: the same convergence and cost (the same code
    path, to round-off)."""
    out = tmp_path / "roa"
    argv = [
        "roa",
        "--n",
        "3",
        "--range=-0.75:0.75",  # (= : a value that starts with a minus)
        "--duration",
        "1.0",
        "--loop",
        "state",
        "--jobs",
        "1",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    with open(out / "state" / "roa.csv") as fh:
        rows = {(float(r["z1"]), float(r["x1"])): r for r in csv.DictReader(fh)}
    assert len(rows) == 9
    s = load_scenario(
        "output_feedback",
        ["duration=1.0", "observer=null", "X0=[0.75, 0.0, -0.75, 0.0]"],
    )
    r = simulate(s)
    from drake_ofnmpc.studies.analysis import closed_loop_cost

    row = rows[(0.75, -0.75)]
    assert float(row["cost"]) == pytest.approx(closed_loop_cost(r), rel=1e-12)
    assert (row["converged"] == "True") == bool(np.linalg.norm(r.X[-1]) < 0.05)
    for f in (
        "converged.png",
        "ball_entry_time_s.png",
        "cost.png",
        "hard_feasible_at_0.png",
    ):
        assert (out / "state" / f).exists()
    # run again: every case is reused from out/runs
    assert main([*argv]) == 0


def test_roa_command_refuses_bad_arguments(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["roa", "--axes", "z1,nope", "--out", str(out)]) == 2
    assert "roa.axes" in capsys.readouterr().err
    assert main(["roa", "--range", "1:2:3", "--out", str(out)]) == 2
    assert "--range" in capsys.readouterr().err
    assert not out.exists()


def test_convergence_and_entry_use_the_2_norm_where_the_norms_disagree():
    """The ball is ‖X‖₂ < r (docs/theory.md §7). With r between ‖X(T)‖∞
    and ‖X(T)‖₂ of a run (they differ by > 10 % here), the run has not
    converged; with r just above ‖X(T)‖₂ it has; the entry time is the
    2-norm's, from numpy on the simulated trajectory."""
    from drake_ofnmpc.studies.cases import run_case
    from drake_ofnmpc.studies.verdicts import ball_entry_time

    over = ["duration=0.6", "observer=null"]
    r = simulate(load_scenario("output_feedback", over))
    XT = r.X[-1]
    n2, ninf = float(np.linalg.norm(XT)), float(np.abs(XT).max())
    assert n2 > 1.1 * ninf
    between = 0.5 * (n2 + ninf)
    m = run_case("output_feedback", over, ball_radius=between)
    assert m["converged"] is False and math.isnan(m["ball_entry_time_s"])
    m = run_case("output_feedback", over, ball_radius=1.01 * n2)
    assert m["converged"] is True
    norms = np.linalg.norm(r.X, axis=1)
    last_out = np.nonzero(norms > 1.01 * n2)[0][-1]
    assert m["ball_entry_time_s"] == pytest.approx(r.t[last_out + 1], abs=1e-12)
    assert ball_entry_time(r.t, r.X, between) != ball_entry_time(r.t, r.X, 1.01 * n2)
