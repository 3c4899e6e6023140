"""The `Study` protocol (`studies/study.py`): any object with plan,
tabulate and figures runs through `run_study`, resumably; the package's
studies are such objects."""

import json

from drake_ofnmpc.studies import (
    Engine,
    MonteCarloDraws,
    MonteCarloStudy,
    SweepStudy,
    run_study,
)
from drake_ofnmpc.studies.sweep import expand, read_table

FIXED = ("duration=0.05",)


class CountingStudy:
    """A study of one's own: two initial states, a table of their costs
    and a figure that is a text file."""

    base = "state_feedback"
    ball_radius = 0.05
    twin = False

    def plan(self):
        return expand(
            self.base, list(FIXED), {"X0": [[0.5, 0, 0.5, 0], [0.2, 0, 0.1, 0]]}
        )

    def tabulate(self, rows, folder):
        (folder / "costs.json").write_text(json.dumps([r["cost"] for r in rows]))
        return len(rows)

    def figures(self, rows, folder):
        (folder / "figure.txt").write_text("\n".join(r["status"] for r in rows))


def test_a_study_of_ones_own_runs_and_resumes(tmp_path):
    calls = []
    n = run_study(
        CountingStudy(),
        tmp_path / "s",
        Engine(jobs=1),
        progress=lambda d, t, c: calls.append((d, t)),
        stage=tmp_path / "t",
    )
    assert n == 2 and calls[0] == (0, 2) and calls[-1] == (2, 2)
    costs = json.loads((tmp_path / "t" / "costs.json").read_text())
    assert len(costs) == 2 and all(c > 0 for c in costs) and costs[0] != costs[1]
    assert (tmp_path / "t" / "figure.txt").read_text() == "ok\nok"
    assert len(list((tmp_path / "s" / "cases").glob("*.json"))) == 2
    calls.clear()
    assert (
        run_study(CountingStudy(), tmp_path / "s", Engine(jobs=1), stage=tmp_path / "t")
        == 2
    )
    again = []
    run_study(
        CountingStudy(),
        tmp_path / "s",
        Engine(jobs=1),
        progress=lambda d, t, c: again.append((d, t)),
    )
    assert again == [(2, 2)]  # everything read back, nothing run


def test_a_sweep_draws_maps_only_for_two_numeric_keys(tmp_path):
    two = SweepStudy(
        "state_feedback",
        FIXED,
        {"controller.R": [[[0.1]], [[1.0]]], "X0": [[0.5, 0, 0.5, 0]]},
        maps=True,
    )
    rows = run_study(two, tmp_path / "a", Engine(jobs=1))
    assert len(rows) == 2 and (tmp_path / "a" / "sweep.csv").exists()
    assert not list((tmp_path / "a").glob("*.png"))  # not numeric: no map
    numeric = SweepStudy(
        "state_feedback",
        FIXED,
        {"duration": [0.04, 0.05], "controller.kappa_fraction": [0.4, 0.5]},
        maps=True,
    )
    run_study(numeric, tmp_path / "b", Engine(jobs=1))
    assert (tmp_path / "b" / "cost.png").exists()
    assert len(read_table(tmp_path / "b" / "sweep.csv")) == 4


def test_a_monte_carlo_study_is_its_draws(tmp_path):
    draws = MonteCarloDraws(n=2, seed=3, mismatch=0.1)
    study = MonteCarloStudy("state_feedback", FIXED, draws)
    summary = run_study(study, tmp_path, Engine(jobs=1))
    assert summary["settings"]["n"] == 2 and summary["settings"]["mismatch"] == 0.1
    assert summary["counts"]["cases"] == 2
    assert (tmp_path / "distributions.png").exists()
    assert (tmp_path / "montecarlo.json").exists()
