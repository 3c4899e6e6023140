"""A user's system through every layer from YAML: `plant: !UserSystem
{module: file.py, function: ...}` in a scenario file, run by every CLI subcommand, and
from Python through load_scenario/simulate; bad references refused."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from budget import unlimited

from drake_ofnmpc import load_scenario, simulate
from drake_ofnmpc.cli import main

ROOT = Path(__file__).resolve().parents[1]

MODULE = """
import sys
sys.path.insert(0, {examples!r})
from custom_system import cart_pole, chain3
from drake_ofnmpc import SystemModel

def make_chain3():
    return SystemModel(chain3, n=5, m=1, output=lambda X: [X[2]], name="chain3")

def make_cart_pole():
    return SystemModel(cart_pole, n=4, m=1, name="cart_pole")

def not_a_model():
    return 42
"""

CHAIN3 = """plant: !UserSystem {module: mysys.py, function: make_chain3}
name: chain3_of
X0: [0.3, 0.0, 0.2, 0.0, 0.0]
duration: 10.0
controller: {R: [[0.1]], Tp: 1.0, N: 20, delta: 0.05, u_max: 10.0, mode: rti}
observer: {e: 0.05, beta: [4.0, 6.0, 4.0, 1.0], sat_sigma: 20.0}
"""

CART_POLE = """plant: mysys.py:make_cart_pole  # short for the same
X0: [0.5, 0.3, 0.0, 0.0]
duration: 4.0
controller:
  Q: [[1, 0, 0, 0], [0, 10, 0, 0], [0, 0, 0.1, 0], [0, 0, 0, 0.1]]
  R: [[0.1]]
  {Tp: 1.0, N: 25, delta: 0.04, u_max: 10.0, x_max: [2.0, 1.0, 5.0, 10.0], mode: rti}
"""


@pytest.fixture
def user_dir(tmp_path):
    (tmp_path / "mysys.py").write_text(MODULE.format(examples=str(ROOT / "examples")))
    (tmp_path / "chain3.yaml").write_text(CHAIN3)
    cp = CART_POLE.replace(
        "  {Tp: 1.0, N: 25, delta: 0.04, u_max: 10.0, x_max: [2.0, 1.0, 5.0, 10.0], mode: rti}\n",
        "  Tp: 1.0\n  N: 25\n  delta: 0.04\n  u_max: 10.0\n  x_max: [2.0, 1.0, 5.0, 10.0]\n  mode: rti\n",
    )
    (tmp_path / "cartpole.yaml").write_text(cp)
    return tmp_path


def test_defaults_follow_the_model(user_dir):
    s = load_scenario(str(user_dir / "chain3.yaml"))
    assert (
        s.plant.spec.endswith("mysys.py:make_chain3")
        and Path(s.plant.module).is_absolute()
    )
    assert np.array_equal(s.controller.Q, np.eye(5))  # Q = I_n by default
    assert s.controller.x_max is None and s.controller.terminal_set == "ellipsoid"
    assert s.observer.initial_estimate == [0.0] * 6  # zero unless given


@pytest.mark.parametrize("yaml_file", ["chain3.yaml", "cartpole.yaml"])
def test_user_systems_converge_from_yaml(user_dir, yaml_file):
    """Both loops reach ‖X‖ < 0.05 (measured 0.018 and 0.020)."""
    r = simulate(load_scenario(str(user_dir / yaml_file), unlimited("rti")))
    assert r.ok and r.diag("success").all()
    assert np.linalg.norm(r.X[-1]) < 0.05


def test_every_cli_subcommand_on_a_user_system(user_dir):
    y = str(user_dir / "chain3.yaml")
    out = user_dir / "results"
    assert (
        main(
            ["run", "--scenario", y, "--set", "duration=1.0", "--out", str(out / "run")]
        )
        == 0
    )
    s = json.loads((out / "run" / "summary.json").read_text())
    assert s["status"] == "ok" and "max_err_vs_sf_after_0.5s" in s
    for f in ("states.png", "input.png", "estimation_error.png", "trajectory.csv"):
        assert (out / "run" / f).exists(), f
    header = (out / "run" / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == ["t", "x0", "x1", "x2", "x3", "x4", "u", "status"]
    assert "xh3" in header  # r = 3: x̂1..x̂3
    assert (
        main(
            [
                "sweep",
                "--scenario",
                y,
                "--grid",
                "observer.e=0.05,0.04",
                "--set",
                "duration=0.5",
                "--jobs",
                "1",
                "--out",
                str(out / "sweep"),
            ]
        )
        == 0
    )
    assert len((out / "sweep" / "sweep.csv").read_text().splitlines()) == 3
    # a 3 × 3 map of both loops over the first states of z1 and x1
    argv = ["roa", "--scenario", y, "--n", "3", "--range=-0.2:0.2", "--duration", "0.3"]
    assert main([*argv, "--jobs", "1", "--out", str(out / "roa")]) == 0
    rows = (out / "roa" / "output" / "roa.csv").read_text().splitlines()
    assert len(rows) == 10 and rows[0].startswith("x0,x2,")
    assert (
        main(
            [
                "montecarlo",
                "--scenario",
                y,
                "--n",
                "2",
                "--x0-spread",
                "0.05",
                "--set",
                "duration=0.5",
                "--jobs",
                "1",
                "--out",
                str(out / "mc"),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "montecarlo",
                "--scenario",
                y,
                "--n",
                "2",
                "--mismatch",
                "0.1",
                "--out",
                str(out / "mc2"),
            ]
        )
        == 2
    )


@pytest.mark.parametrize(
    "system, needle",
    [
        ("mysys.py:nothing", "has no function 'nothing'"),
        ("mysys.py:not_a_model", "returned int, must return a SystemModel"),
        ("nosuchfile.py:f", "no file"),
        ("no.such.module:f", "cannot import 'no.such.module'"),
        ("flexible", "must be a tagged mapping (!FlexibleJoint"),
    ],
)
def test_bad_system_references_are_refused(user_dir, capsys, system, needle):
    p = user_dir / "bad.yaml"
    first, rest = CHAIN3.split("\n", 1)
    p.write_text(f"plant: {system}\n{rest}")
    assert main(["run", "--scenario", str(p), "--out", str(user_dir / "o")]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_settings_a_user_system_does_not_take_are_refused(user_dir, capsys):
    y = str(user_dir / "cartpole.yaml")
    for ov, needle in (
        ("plant.k=110", "unknown key 'plant.k' (known: module, function, parameters)"),
        ("uncertainty.disturbance_offset=1", "has no disturbance input"),
        ("X0=[1,2,3]", "Scenario.X0 = [1.0, 2.0, 3.0]: must have 4 entries"),
    ):
        assert (
            main(["run", "--scenario", y, "--set", ov, "--out", str(user_dir / "o")])
            == 2
        )
        assert needle in capsys.readouterr().err
    shutil.rmtree(user_dir / "o", ignore_errors=True)


def _wrapped(plant):
    """The plant inside a plain Drake Diagram that exports `u` and `y`."""
    from pydrake.systems.framework import DiagramBuilder

    b = DiagramBuilder()
    inner = b.AddSystem(plant)
    b.ExportInput(inner.get_input_port_u(), "u")
    b.ExportOutput(inner.get_output_port_y(), "y")
    b.ExportOutput(inner.get_output_port_state(), "state")
    d = b.Build()
    d.set_name("wrapped_plant")
    return d


def _loop_through_add_output_feedback(plant_of):
    """The two-link arm (m = 2) under output feedback, wired by
    add_output_feedback, 0.05 s from the scenario's X(0) and X̂(0)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from drake_ofnmpc.models.two_link import two_link_model
    from drake_ofnmpc.systems.diagrams import add_output_feedback

    sc = load_scenario(
        "two_link_output_feedback", ["controller.mode=rti", *unlimited("rti")]
    )
    model = two_link_model()
    b = DiagramBuilder()
    loop = add_output_feedback(
        b, model, sc.controller, sc.observer, plant=plant_of(model)
    )
    log = LogVectorOutput(loop["controller"].get_output_port_control(), b, 0.01)
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    plant = loop["plant"]
    plant.GetMyMutableContextFromRoot(ctx).SetContinuousState(sc.X0)
    loop["observer"].set_observer_state(
        loop["observer"].GetMyMutableContextFromRoot(ctx), sc.observer.initial_estimate
    )
    sim.AdvanceTo(0.05)
    return log.FindLog(ctx).data()


def test_add_output_feedback_for_two_channels_and_a_plain_diagram():
    """m = 2 (10 initial estimates) through add_output_feedback, with the
    model's own plant and with the same plant inside a plain Diagram that
    exports u and y: the same inputs (the wrapper changes nothing)."""
    own = _loop_through_add_output_feedback(lambda m: m.plant())
    wrapped = _loop_through_add_output_feedback(lambda m: _wrapped(m.plant()))
    assert own.shape[0] == 2 and own.shape[1] >= 5 and np.isfinite(own).all()
    np.testing.assert_allclose(wrapped, own, rtol=0, atol=1e-12)


def test_add_output_feedback_names_a_missing_port():
    from pydrake.systems.framework import DiagramBuilder

    from drake_ofnmpc.models.two_link import two_link_model
    from drake_ofnmpc.systems.diagrams import add_output_feedback

    model = two_link_model()
    b = DiagramBuilder()
    inner = b.AddSystem(model.plant())
    b.ExportInput(inner.get_input_port_u(), "u")
    b.ExportOutput(inner.get_output_port_state(), "state")
    d = b.Build()
    d.set_name("no_y")
    sc = load_scenario("two_link_output_feedback")
    with pytest.raises(ValueError, match="plant 'no_y' has no output port 'y'"):
        add_output_feedback(DiagramBuilder(), model, sc.controller, sc.observer, d)


def test_meshcat_on_a_user_system_says_there_is_nothing_to_draw(user_dir, capsys):
    """`--meshcat` on a system without geometry: one line saying so, no
    Meshcat server (no URL), and the run itself goes ahead."""
    y = str(user_dir / "chain3.yaml")
    out = user_dir / "o"
    argv = ["run", "--scenario", y, "--set", "duration=0.05", "--meshcat"]
    assert main([*argv, "--no-animation", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "has no geometry to draw" in err and "Meshcat at" not in err
    assert "give the scenario a `geometry:`" in err  # and says how to give one
    assert (out / "summary.json").exists()
