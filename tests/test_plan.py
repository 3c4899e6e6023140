"""A study's plan (`studies/sweep.CasePlan`): cases made one at a time, as
they are iterated, each the scenario `load_scenario` gives for its
overrides; `expand` checks each grid value once, not the product;
`run_cases` resolves and validates every case before the first one runs,
and a refused combination leaves nothing on disk."""

import itertools
from pathlib import Path

import pytest

from drake_ofnmpc.cli import main
from drake_ofnmpc.studies.cases import case_yaml, run_cases
from drake_ofnmpc.studies.engine import Engine
from drake_ofnmpc.studies.sweep import CasePlan, expand
from drake_ofnmpc.systems import scenario as scenario_module
from drake_ofnmpc.systems.scenario import load_scenario, scenario_to_yaml

GRID = {
    "observer.e": [0.01 + 1e-4 * i for i in range(200)],
    "X0": [[0.01 * j, 0.0, 0.0, 0.0] for j in range(200)],
}


def _count_resolutions(monkeypatch) -> list:
    calls = []
    original = scenario_module.ScenarioResolver.__call__

    def counted(self, extra=()):
        calls.append(list(extra))
        return original(self, extra)

    monkeypatch.setattr(scenario_module.ScenarioResolver, "__call__", counted)
    return calls


def test_expand_checks_each_value_once_not_the_product(monkeypatch):
    calls = _count_resolutions(monkeypatch)
    plan = expand("output_feedback", ["duration=1.0"], GRID)
    assert len(plan) == 200 * 200
    # the first point, then every other value of each key once
    assert len(calls) == 1 + 199 + 199


@pytest.mark.parametrize("i", [0, 1, 199, 200, 12_345, 39_999, -1])
def test_a_case_is_the_scenario_load_scenario_gives(i):
    plan = expand("output_feedback", ["duration=1.0"], GRID)
    combos = list(itertools.product(*GRID.values()))
    values = dict(zip(GRID, combos[i]))
    case = plan[i]
    assert case["values"] == values
    want = load_scenario(
        "output_feedback",
        ["duration=1.0", f"observer.e={values['observer.e']!r}", f"X0={values['X0']}"],
    )
    assert case_yaml(case) == scenario_to_yaml(want)


def test_iteration_is_in_grid_order_and_agrees_with_indexing():
    grid = {"observer.e": [0.01, 0.02, 0.03], "controller.N": [20, 40]}
    plan = expand("output_feedback", [], grid)
    listed = list(plan)
    assert [c["values"] for c in listed] == [
        {"observer.e": e, "controller.N": n}
        for e in grid["observer.e"]
        for n in (20, 40)
    ]
    assert all(case_yaml(plan[i]) == case_yaml(c) for i, c in enumerate(listed))
    with pytest.raises(IndexError):
        plan[6]


def test_a_plan_keeps_no_case(monkeypatch):
    """Iterating makes each case anew: nothing is cached per case."""
    plan = expand("output_feedback", [], {"observer.e": [0.01, 0.02]})
    calls = _count_resolutions(monkeypatch)
    for _ in range(3):
        list(plan)
    assert len(calls) == 6


# N = 30 fits δ = 0.04 (0.04 is 6 intervals of 0.2/30) but not δ = 0.01: each
# value is valid with the other key's first value, the combination is not.
BAD_COMBINATION = {"controller.N": [20, 30], "controller.delta": [0.04, 0.01]}


def test_run_cases_refuses_a_bad_combination_before_anything_runs(tmp_path):
    plan = expand("state_feedback", ["duration=0.1"], BAD_COMBINATION)  # each value ok
    with pytest.raises(ValueError, match="integer multiple"):
        run_cases("state_feedback", plan, tmp_path / "s", Engine(jobs=1))
    assert not (tmp_path / "s").exists()  # not even the case store


def test_the_sweep_command_refuses_it_with_nothing_written(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = [
        "sweep",
        "--scenario",
        "state_feedback",
        "--set",
        "duration=0.1",
        "--out",
        str(out),
    ]
    for k, v in BAD_COMBINATION.items():
        argv += ["--grid", f"{k}={','.join(map(str, v))}"]
    assert main(argv) == 2
    assert "integer multiple" in capsys.readouterr().err
    assert not out.exists()


def test_a_plan_runs_and_resumes_as_a_list_of_its_cases(tmp_path):
    plan = expand("state_feedback", ["duration=0.05"], {"controller.N": [20, 40]})
    rows = run_cases("state_feedback", plan, tmp_path, Engine(jobs=1))
    again = run_cases("state_feedback", list(plan), tmp_path, Engine(jobs=1))
    assert [r["controller.N"] for r in rows] == [20, 40]
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert [r["cost"] for r in again] == [r["cost"] for r in rows]
    assert len(list((tmp_path / "cases").glob("*.json"))) == 2


def test_the_plan_names_the_systems_its_cases_load():
    """What --force protects: the scenario's user systems and those the
    grid sets."""
    root = Path(__file__).resolve().parents[1]
    mismatch = str(root / "examples" / "mismatch" / "scenario.yaml")
    base = load_scenario(mismatch)
    assert expand(mismatch, [], {"observer.e": [0.01]}).systems() == set(
        base.user_systems()
    )
    assert expand("output_feedback", [], {"observer.e": [0.01]}).systems() == set()
    other = base.user_systems()[0]
    plan = CasePlan("state_feedback", [], lambda: iter([({}, [f"plant={other}"])]), 1)
    assert plan.systems() == {other}


def test_monte_carlo_and_roa_cases_are_plans_that_repeat_themselves():
    from drake_ofnmpc.studies.montecarlo import make_cases
    from drake_ofnmpc.studies.roa import roa_cases

    mc = make_cases("state_feedback", [], 6, seed=2, mismatch=0.1, x0_spread=0.1)
    first, again = list(mc), list(mc)
    assert len(mc) == 6 and [c["overrides"] for c in first] == [
        c["overrides"] for c in again
    ]
    assert case_yaml(mc[3]) == case_yaml(first[3])
    assert len({c["overrides"][-1] for c in first}) == 6  # six draws of X(0)
    roa, axes, grids = roa_cases("output_feedback", [], n=3, loop="output")
    assert len(roa) == 9
    for case in roa:
        want = load_scenario("output_feedback", case["overrides"])
        assert case_yaml(case) == scenario_to_yaml(want)
