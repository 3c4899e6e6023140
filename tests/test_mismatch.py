"""Model mismatch for a user's system (`Scenario.plant` beside
`Scenario.model`): the plant simulated is the plant — checked against its
own equations, written out here and integrated by scipy under the logged
zero-order-hold input — while the controller and the observer keep the
model; a model of another size is refused; an edit of the plant's module
changes the case key; examples/mismatch runs from the command line."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.studies.cases import case_key

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "mismatch"


def chain3_oracle(X, u, k, b):
    """The example's chain written again: the plant of examples/mismatch is
    k = 1.3, b = 0.1; the nominal model k = 1, b = 0."""
    z1, z2, x1, x2, x3 = X
    return [z2, -np.sin(z1) - k * (z1 - x1) - b * z2, x2, x3, k * (z1 - x1) - x3 + u]


def replay(result, k, b):
    """The states at the samples, integrated by DOP853 (rtol 1e-10) from X(0)
    with the inputs the run applied, held over each sample interval."""
    t, U = result.t_samples, result.u_samples[:, 0]
    X = [np.array(result.scenario.X0, float)]
    for i in range(len(t) - 1):
        sol = solve_ivp(
            lambda _t, x, u=U[i]: chain3_oracle(x, u, k, b),
            (t[i], t[i + 1]),
            X[-1],
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
        )
        X.append(sol.y[:, -1])
    return np.array(X)


@pytest.fixture
def example(tmp_path):
    """A copy of examples/mismatch (its paths are relative to its folder)."""
    shutil.copytree(EXAMPLE, tmp_path / "mismatch")
    return tmp_path / "mismatch"


def test_the_simulated_plant_is_the_plant(example):
    s = load_scenario(str(example / "scenario.yaml"), ["duration=2"])
    r = simulate(s)
    assert r.status == "ok"
    n = len(r.t_samples)
    np.testing.assert_allclose(
        r.t[:n], r.t_samples, rtol=0, atol=1e-12
    )  # at the samples
    X_log = r.X[:n]
    plant = replay(r, k=1.3, b=0.1)
    nominal = replay(r, k=1.0, b=0.0)
    err_plant = np.abs(X_log - plant).max()
    err_nominal = np.abs(X_log - nominal).max()
    # the run's integrator (radau3, accuracy 1e-6) against DOP853 at 1e-10
    # under the same inputs: measured 5e-9 (bound: 200×); the nominal
    # model's states part from the run by 0.063
    assert err_plant < 1e-6, err_plant
    assert err_nominal > 100 * err_plant, (err_nominal, err_plant)


def test_the_controller_and_observer_keep_the_model(example):
    s = load_scenario(str(example / "scenario.yaml"))
    assert s.plant_system_model().name == "chain3_plant"
    assert s.system_model().name == "chain3"
    from drake_ofnmpc.systems.diagrams import build_closed_loop

    _, parts = build_closed_loop(s)
    # the controller predicts with the nominal model: f at a state where the
    # two models differ (z1 − x1 = 1, z2 = 1)
    X, u = np.array([1.0, 1.0, 0.0, 0.0, 0.0]), np.array([0.0])
    f = parts["controller"].model.f(X, u)
    np.testing.assert_allclose(f, chain3_oracle(X, 0.0, 1.0, 0.0), rtol=0, atol=1e-14)


def test_a_plant_of_another_size_is_refused(example):
    (example / "other.py").write_text(
        "import numpy as np\nfrom drake_ofnmpc import SystemModel\n"
        "def make():\n"
        "    return SystemModel(lambda X, u: np.array([X[1], -X[0] + u[0]]), n=2, "
        "m=1, output=lambda X: [X[0]])\n"
    )
    with pytest.raises(ValueError, match=r"model = .*has 2 states.* has 5"):
        load_scenario(
            str(example / "scenario.yaml"),
            ["model=" + str(example / "other.py") + ":make"],
        )


def test_a_user_model_of_the_manipulator_of_another_size_is_refused(example):
    spec = str(example / "chain3.py") + ":model"
    with pytest.raises(
        ValueError, match=r"model = .*has 5 states.*FlexibleJoint has 4"
    ):
        load_scenario("output_feedback", [f"model={spec}"])


def test_an_edit_of_the_plant_module_changes_the_case_key(example):
    s = load_scenario(str(example / "scenario.yaml"))
    before = case_key(s, 0.05)
    assert case_key(s, 0.05) == before
    # the plant's own module only (the model's source is unchanged)
    (example / "plant_only.py").write_text(
        (example / "chain3.py").read_text().replace("k=1.3", "k=1.4")
    )
    s2 = load_scenario(
        str(example / "scenario.yaml"),
        [f"plant={example / 'plant_only.py'}:plant"],
    )
    k2 = case_key(s2, 0.05)
    (example / "plant_only.py").write_text(
        (example / "plant_only.py").read_text().replace("k=1.4", "k=1.5")
    )
    assert case_key(s2, 0.05) not in (before, k2)


@pytest.mark.slow
def test_the_example_runs_from_the_command_line(example, tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "drake_ofnmpc", "run", "--scenario",
         str(example / "scenario.yaml"), "--out", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "ok"
    # the loop regulates the mismatched plant into the report's ball
    assert summary["final_state_norm"] < 0.05, summary["final_state_norm"]
