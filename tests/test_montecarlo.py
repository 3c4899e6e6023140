import json

import numpy as np
import pytest

from drake_ofnmpc.cli import main
from drake_ofnmpc.studies.engine import Engine
from drake_ofnmpc.studies.montecarlo import make_cases, run_montecarlo
from drake_ofnmpc.studies.sweep import read_table
from drake_ofnmpc.systems.scenario import load_scenario


def test_cases_are_seeded_and_bounded():
    spread = dict(mismatch=0.2, disturbance=1.5, x0_spread=0.1, noise_std=1e-4)
    a = make_cases("state_feedback", [], 5, seed=3, **spread)
    b = make_cases("state_feedback", [], 5, seed=3, **spread)
    c = make_cases("state_feedback", [], 5, seed=4, mismatch=0.2)
    assert [x["overrides"] for x in a] == [x["overrides"] for x in b]
    assert [x["overrides"] for x in a] != [x["overrides"] for x in c]
    for case in a:
        v = case["values"]
        assert 0.8 <= v["k"] / 100.0 <= 1.2 and abs(v["disturbance"]) <= 1.5
        assert abs(v["z1_0"] - 0.9) <= 0.1
        s = load_scenario("state_feedback", case["overrides"])
        assert s.plant.k == 100.0 and s.nominal.k == pytest.approx(v["k"])
        assert s.uncertainty.noise_seed == 3 + v["case"]


def test_tiny_study_writes_distributions(tmp_path):
    out = tmp_path / "mc"
    study = dict(n=3, seed=1, mismatch=0.1, disturbance=1.0, engine=Engine(jobs=1))
    s = run_montecarlo("state_feedback", ["duration=0.05"], out, **study)
    assert s["counts"]["cases"] == 3 and s["counts"]["errors"] == 0
    # the statistics are those of the per-case table (recomputed here)
    rows = read_table(out / "montecarlo.csv")
    cost = np.array([float(r["cost"]) for r in rows])
    assert s["stats"]["cost"]["median"] == pytest.approx(np.median(cost), rel=1e-12)
    assert s["stats"]["cost"]["max"] == pytest.approx(cost.max(), rel=1e-12)
    assert (out / "distributions.png").exists()
    assert json.loads((out / "montecarlo.json").read_text())["settings"]["n"] == 3
    # Resumable: a second call recomputes nothing and gives the same numbers.
    mtimes = sorted(p.stat().st_mtime_ns for p in (out / "cases").iterdir())
    s2 = run_montecarlo("state_feedback", ["duration=0.05"], out, **study)
    assert sorted(p.stat().st_mtime_ns for p in (out / "cases").iterdir()) == mtimes
    assert s2["stats"] == s["stats"]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--n", "0"], "montecarlo.n = 0"),
        (["--mismatch", "1.5"], "mismatch = 1.5"),
        (["--noise-std", "-1"], "--noise-std: '-1'"),
        (["--disturbance", "nan"], "--disturbance: 'nan'"),
    ],
)
def test_bad_arguments(tmp_path, capsys, argv, needle):
    assert main(["montecarlo", *argv, "--out", str(tmp_path / "x")]) == 2
    assert needle in capsys.readouterr().err


def _draws(seed, n, n_params, disturbance, x0_spread):
    """The study's draws made again with numpy's generator: per case the
    parameter factors, the torque, the two X(0) shifts, in that order."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        f = rng.uniform(0.9, 1.1, size=n_params)
        d = rng.uniform(-disturbance, disturbance)
        dx = rng.uniform(-x0_spread, x0_spread, size=2)
        out.append((f, d, dx))
    return out


@pytest.mark.parametrize("base, z1, x1", [("state_feedback", 0, 2), ("two_link", 0, 4)])
def test_the_initial_state_shifts_z1_and_x1_by_the_draws(base, z1, x1):
    """z1(0) and x1(0) are X[0] and X[2m] (the arm's q1 and θ1); nothing
    else moves, and the table's columns are the shifted values."""
    cases = list(make_cases(base, [], 3, seed=5, x0_spread=0.2))
    X0 = np.array(load_scenario(base).X0)
    n_params = 4 if base == "state_feedback" else 13  # factors drawn all the same
    for case, (_, _, dx) in zip(cases, _draws(5, 3, n_params, 0.0, 0.2)):
        got = np.array(load_scenario(base, case["overrides"]).X0)
        want = X0.copy()
        want[[z1, x1]] += dx
        np.testing.assert_array_equal(got, want)
        assert (case["values"]["z1_0"], case["values"]["x1_0"]) == (got[z1], got[x1])


def test_a_drawn_torque_is_the_case_value_and_its_override():
    cases = list(make_cases("state_feedback", [], 3, seed=2, disturbance=0.5))
    for case, (_, d, _) in zip(cases, _draws(2, 3, 4, 0.5, 0.0)):
        assert case["values"]["disturbance"] == d
        s = load_scenario("state_feedback", case["overrides"])
        assert s.uncertainty.disturbance_offset == d and s.model is None


@pytest.mark.parametrize(
    "fixed, draws, refused",
    [
        (["uncertainty.disturbance_offset=1"], dict(disturbance=0.5), True),
        (["model=!FlexibleJoint {k: 90}"], dict(mismatch=0.1), True),
        (["model.k=90"], dict(mismatch=0.1), True),
        (["model.k=90"], dict(disturbance=0.5), False),
        (["uncertainty.noise_seed=4"], dict(noise_std=1e-4), True),
        (["uncertainty.noise_seed=4"], dict(x0_spread=0.1), False),
    ],
)
def test_a_fixed_override_of_a_varied_field_is_refused(fixed, draws, refused):
    if refused:
        with pytest.raises(ValueError, match="varies"):
            make_cases("state_feedback", fixed, 2, **draws)
    else:
        assert len(list(make_cases("state_feedback", fixed, 2, **draws))) == 2


@pytest.mark.parametrize(
    "draws",
    [
        dict(mismatch=0.1),
        dict(disturbance=0.5),
        dict(noise_std=1e-4),
        dict(x0_spread=0.1),
    ],
)
def test_any_one_varied_quantity_makes_a_study(draws):
    cases = list(make_cases("output_feedback", [], 2, **draws))
    assert cases[0]["overrides"] != cases[1]["overrides"]


@pytest.mark.parametrize(
    "name, value, needle",
    [
        ("n", 0, "montecarlo.n = 0: must be an integer in [1, 1000000]"),
        ("seed", -1, "montecarlo.seed = -1: must be an integer in [0, "),
        (
            "mismatch",
            1.0,
            "montecarlo.mismatch = 1.0: must be a finite number in [0, 1)",
        ),
        (
            "x0_spread",
            10.5,
            "montecarlo.x0_spread = 10.5: must be a finite number in [0, 10]",
        ),
    ],
)
def test_arguments_are_refused_naming_their_range(name, value, needle):
    with pytest.raises(ValueError) as err:
        make_cases("state_feedback", [], **{"n": 2, "mismatch": 0.1, name: value})
    assert needle in str(err.value)


def test_the_largest_seed_is_the_last_whose_noise_seeds_fit():
    from drake_ofnmpc import validation as V

    top = V.MAX_SEED - 1_000_000
    assert len(list(make_cases("state_feedback", [], 1, seed=top, mismatch=0.1))) == 1
    with pytest.raises(ValueError, match="seed"):
        make_cases("state_feedback", [], 1, seed=top + 1, mismatch=0.1)


def test_the_statistics_and_counts_of_the_rows():
    """Against numpy's percentiles of the finite values and counts made by
    hand: an error, a run that did not converge, solver failures in three
    rows of five (one of the others None), one violation just above the 1e-6 tolerance
    and one just below."""
    from drake_ofnmpc.studies.montecarlo import METRICS, _statistics

    rows = [
        dict(status="ok", converged=True, solve_failures=0, max_state_violation=0.0),
        dict(
            status="error: x",
            converged=False,
            solve_failures=3,
            max_state_violation=9e-7,
        ),
        dict(
            status="timeout",
            converged=True,
            solve_failures=None,
            max_state_violation=1.1e-6,
        ),
        dict(status="ok", converged=True, solve_failures=1, max_state_violation=None),
        dict(status="ok", converged=True, solve_failures=2, max_state_violation=0.0),
    ]
    others = [m for m in METRICS if m != "max_state_violation"]
    for i, r in enumerate(rows):
        r.update({m: [1.0, 4.0, None, 2.5, 3.0][i] for m in others})
    stats, counts = _statistics(rows)
    for m in METRICS:
        fin = np.array(
            [0.0, 9e-7, 1.1e-6, 0.0] if m not in others else [1.0, 4.0, 2.5, 3.0]
        )
        assert stats[m] == dict(
            median=np.median(fin), p5=np.percentile(fin, 5), p95=np.percentile(fin, 95),
            max=fin.max(), finite=4,
        ), m  # fmt: skip
    assert counts == dict(
        cases=5, errors=2, not_converged=1, with_solver_failures=3,
        solver_failures=6, constraint_violations=1,
    )  # fmt: skip


def test_a_study_that_varies_nothing_is_refused():
    with pytest.raises(ValueError, match="nothing varies"):
        make_cases("state_feedback", [], 2)


def test_the_draws_vary_only_what_they_are_given():
    """MonteCarloDraws' defaults draw nothing: with the mismatch alone, X(0)
    is the scenario's and the torque column is the scenario's own offset."""
    from drake_ofnmpc.studies.montecarlo import MonteCarloDraws, MonteCarloStudy

    base = "state_feedback"
    study = MonteCarloStudy(
        base, ("uncertainty.disturbance_offset=0.5",), MonteCarloDraws(2, mismatch=0.1)
    )
    for case in study.plan():
        s = load_scenario(base, case["overrides"])
        assert s.X0 == load_scenario(base).X0
        assert case["values"]["disturbance"] == 0.5 == s.uncertainty.disturbance_offset
        assert s.uncertainty.noise_std == 0.0


@pytest.mark.parametrize(
    "name, ok, refused",
    [
        ("n", [1, 1_000_000], [0, 1_000_001]),
        ("noise_std", [0.0, 10.0], [-1e-9, 10.5]),
        ("disturbance", [0.0, 1e6], [-1e-9, 1.1e6]),
        ("mismatch", [0.0, 0.999], [-1e-9, 1.0]),
        ("x0_spread", [0.0, 10.0], [-1e-9, 10.5]),
    ],
)
def test_each_argument_at_and_past_its_bounds(name, ok, refused):
    """At each end of its range an argument is accepted, just past it
    refused naming it (the plan is lazy: nothing is drawn here)."""
    vary = {"n": 2, "x0_spread": 0.1, "disturbance": 0.5}
    for v in ok:
        make_cases("state_feedback", [], **{**vary, name: v})
    for v in refused:
        with pytest.raises(ValueError, match=f"montecarlo.{name} = "):
            make_cases("state_feedback", [], **{**vary, name: v})


def test_the_default_seed_is_zero():
    from drake_ofnmpc.studies.montecarlo import MonteCarloDraws, MonteCarloStudy

    want = [
        c["overrides"]
        for c in make_cases("state_feedback", [], 3, seed=0, mismatch=0.1)
    ]
    got = [c["overrides"] for c in make_cases("state_feedback", [], 3, mismatch=0.1)]
    study = MonteCarloStudy("state_feedback", (), MonteCarloDraws(3, mismatch=0.1))
    assert got == want == [c["overrides"] for c in study.plan()]


def test_a_user_system_without_parameters_takes_every_other_draw(tmp_path):
    """Only --mismatch needs the model's parameters; and a system of one
    state has only z1(0) to shift."""
    (tmp_path / "one.py").write_text(
        "from drake_ofnmpc import SystemModel\n"
        "def make():\n"
        "    return SystemModel(lambda X, u: -X + u, n=1, m=1, name='one')\n"
    )
    path = tmp_path / "s.yaml"
    path.write_text("plant: one.py:make\nX0: [0.5]\n")
    cases = list(make_cases(str(path), [], 2, seed=1, x0_spread=0.1, disturbance=0.0))
    rng = np.random.default_rng(1)
    for case in cases:
        rng.uniform(1.0, 1.0, size=0)
        rng.uniform(-0.0, 0.0)
        dx = rng.uniform(-0.1, 0.1, size=2)
        assert load_scenario(str(path), case["overrides"]).X0 == [0.5 + dx[0]]


def test_the_study_settings_cannot_change_under_it():
    import dataclasses

    from drake_ofnmpc.studies.montecarlo import MonteCarloDraws, MonteCarloStudy

    draws = MonteCarloDraws(3, mismatch=0.1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        draws.n = 4
    with pytest.raises(dataclasses.FrozenInstanceError):
        MonteCarloStudy("state_feedback", (), draws).base = "output_feedback"


def test_without_a_mismatch_the_model_is_the_plant():
    from drake_ofnmpc.studies.montecarlo import MonteCarloDraws, MonteCarloStudy

    study = MonteCarloStudy("state_feedback", (), MonteCarloDraws(2, x0_spread=0.1))
    for case in study.plan():
        assert load_scenario("state_feedback", case["overrides"]).model is None
