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
        (["--n", "0"], "montecarlo n = 0"),
        (["--mismatch", "1.5"], "mismatch = 1.5"),
        (["--noise-std", "-1"], "--noise-std: '-1'"),
        (["--disturbance", "nan"], "--disturbance: 'nan'"),
    ],
)
def test_bad_arguments(tmp_path, capsys, argv, needle):
    assert main(["montecarlo", *argv, "--out", str(tmp_path / "x")]) == 2
    assert needle in capsys.readouterr().err
