"""Every public constructor, config field and CLI option, fed invalid values:
each raises a clear error that names the parameter."""

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_ofnmpc import (
    DIAGNOSTICS,
    SAMPLE_STATUS,
    ControllerConfig,
    ExtendedHighGainObserver,
    FlexibleJointManipulator,
    ManipulatorParams,
    NmpcController,
    ObserverConfig,
    PredictionModel,
    load_scenario,
    manipulator_normal_form,
)
from drake_ofnmpc.cli import main
from drake_ofnmpc.systems.scenario import UncertaintyConfig

BAD_NUMBERS = [0.0, -1.0, math.nan, math.inf, -math.inf, "abc", None, [1.0]]


@pytest.mark.parametrize("field", ["J_l", "J_r", "Mgl", "k"])
@pytest.mark.parametrize("bad", BAD_NUMBERS)
def test_manipulator_params(field, bad):
    with pytest.raises(ValueError, match=re.escape(f"ManipulatorParams.{field} =")):
        ManipulatorParams(**{field: bad})


CONTROLLER_CASES = [
    ("Tp", [0.0, -0.2, math.nan, math.inf, "x"]),
    ("delta", [0.0, -0.01, math.nan, math.inf, 0.013, 0.5]),
    ("N", [0, -3, 2.5, "20", True]),
    ("rk4_substeps", [0, -1, 1.5]),
    ("u_max", [0.0, -20.0, math.nan, math.inf]),
    ("x_max", [[1.5] * 3, [1.5, 1.5, -1.0, 1.5], [math.nan] * 4, "abc"]),
    ("terminal_box", [[0.5] * 5, [0.0] * 4, [math.inf] * 4]),
    ("terminal_set", ["ball", "", None]),
    ("kappa_fraction", [0.0, 1.0, -0.5, math.nan]),
    ("slack_weight", [0.0, -1.0, math.inf]),
    ("soft_state", [1, "yes"]),
    ("soft_terminal", [0]),
    ("state_slack_weight", [0.0, math.nan]),
    ("terminal_slack_weight", [-1.0]),
    ("feasibility_tol", [0.0, math.nan]),
    ("mode", ["fast", ""]),
    ("solver", ["snopt", "gurobi", "mosek"]),
    ("sqp_max_iterations", [0, -1, 2.5]),
    ("condensed_qp", [1, "yes", None]),
    ("rti_preparation", [0, "no"]),
    ("sqp_tolerance", [0.0, -1e-8]),
    ("time_budget", [0.0, -1.0, math.inf, math.nan, 1.01]),
    ("delay", [-0.001, 0.02, math.nan]),
    (
        "Q",
        [
            np.eye(3).tolist(),
            (-np.eye(4)).tolist(),
            [[1, 2], [3, 4]],
            [[math.nan] * 4] * 4,
            "abc",
        ],
    ),
    ("R", [[[0.0]], [[-1.0]], [[1.0, 0.0]], [[math.inf]]]),
]


@pytest.mark.parametrize(
    "field, bad", [(f, b) for f, bs in CONTROLLER_CASES for b in bs]
)
def test_controller_config(field, bad):
    cfg = ControllerConfig(terminal_set="box", terminal_box=[0.5, 1.0, 0.5, 1.0])
    setattr(cfg, field, bad)
    needle = re.escape(f"ControllerConfig.{field} =")
    with pytest.raises(ValueError, match=needle):
        cfg.validate(n=4, m=1)
    with pytest.raises(ValueError, match=needle):
        NmpcController(cfg, PredictionModel.for_manipulator(ManipulatorParams()))


OBSERVER_CASES = [
    ("e", [0.0, -0.01, math.nan, math.inf]),
    ("alpha", [[1.0], [-15.0, 6.0], [15.0, -6.0], [math.nan, 1.0]]),
    ("beta", [[1.0, 2.0], [12.0, 14.0, -1.0], [1.0, 1.0, 5.0], [math.inf] * 3]),
    ("sat_z1", [0.0, -5.0, math.nan]),
    ("sat_z2", [0.0, "x"]),
    ("sat_sigma", [-70.0, math.nan]),
    ("initial_estimate", [[0.0] * 4, [math.nan] * 5]),
]


@pytest.mark.parametrize("field, bad", [(f, b) for f, bs in OBSERVER_CASES for b in bs])
def test_observer_config(field, bad):
    cfg = ObserverConfig()
    setattr(cfg, field, bad)
    with pytest.raises(ValueError, match=re.escape(f"ObserverConfig.{field} =")):
        ExtendedHighGainObserver(manipulator_normal_form(ManipulatorParams()), cfg)


@pytest.mark.parametrize(
    "field, bad",
    [
        ("noise_std", -1.0),
        ("noise_std", math.nan),
        ("noise_period", 0.0),
        ("noise_bandwidth", -5.0),
        ("noise_seed", -1),
        ("noise_seed", 1.5),
        ("disturbance_offset", math.inf),
        ("disturbance_frequency", math.nan),
    ],
)
def test_uncertainty_config(field, bad):
    cfg = UncertaintyConfig()
    setattr(cfg, field, bad)
    with pytest.raises(ValueError, match=re.escape(f"UncertaintyConfig.{field} =")):
        cfg.validate()


def test_wrong_types_to_constructors():
    with pytest.raises(ValueError, match="params"):
        FlexibleJointManipulator(3.0)
    with pytest.raises(ValueError, match="config"):
        ExtendedHighGainObserver(manipulator_normal_form(ManipulatorParams()), {})
    with pytest.raises(ValueError, match="normal_form"):
        ExtendedHighGainObserver(None, ObserverConfig())


@pytest.mark.parametrize(
    "text, needle",
    [
        ("controller:\n  nokey: 1\n", "nokey"),
        ("nokey: 1\n", "nokey"),
        ("observer:\n  e: -1\n", "ObserverConfig.e"),
        ("controller:\n  N: twenty\n", "controller.N = 'twenty'"),
        ("- a list\n", "mapping"),
        ("controller: [unclosed\n", "invalid YAML"),
        ("restart_integrator: 3\n", "restart_integrator"),
    ],
)
def test_yaml_files(tmp_path, text, needle):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    with pytest.raises(ValueError, match=needle):
        load_scenario(str(p))


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "--set", "plant.k=inf"], "Scenario.plant.k = inf"),
        (["run", "--set", "X0=[1, 2, nan, 0]"], "Scenario.X0 = "),
        (["run", "--set", "duration=-1"], "Scenario.duration = -1"),
        (["run", "--set", "dynamics=fortran"], "Scenario.dynamics = 'fortran'"),
        (
            ["run", "--set", "uncertainty.noise_std=-1"],
            "UncertaintyConfig.noise_std = -1",
        ),
        (["sweep", "--grid", "controller.N=0,10"], "ControllerConfig.N = 0"),
    ],
)
def test_cli_options(tmp_path, capsys, argv, needle):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    assert needle in capsys.readouterr().err


MODEL = PredictionModel.for_manipulator(ManipulatorParams())
CTRL = NmpcController(ControllerConfig(), MODEL)
RTI = NmpcController(ControllerConfig(mode="rti"), MODEL)
finite = st.floats(-50, 50, allow_nan=False)
weird = st.one_of(finite, st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x=st.lists(weird, min_size=4, max_size=4), rti=st.booleans())
def test_controller_output_always_finite_and_bounded(x, rti):
    """For random states, far outside the constraint box or not finite, u is
    finite and within bounds and the diagnostics are consistent."""
    c = RTI if rti else CTRL
    plan, meta = c.plan_and_meta(c.CreateDefaultContext())
    u, plan2, meta2, diag, _, _ = c.compute(np.array(x), plan, meta)
    d = dict(zip(DIAGNOSTICS, diag))
    assert np.all(np.isfinite(u))
    assert np.all(np.isfinite(plan2)) and np.all(np.isfinite(meta2))
    assert d["invalid_state"] == float(not np.all(np.isfinite(x)))
    status = SAMPLE_STATUS[int(d["status"])]
    if status == "invalid_input":
        assert d["invalid_state"] == 1 and d["success"] == 0
    if d["fallback"] == 0:  # a solution was applied: its own u, before any clip
        _, U = c.ocp.split(plan2)
        assert np.abs(U).max() <= 20.0 + 1e-6
        np.testing.assert_allclose(u, np.clip(U[0], -20, 20), rtol=0, atol=1e-12)
        assert np.isfinite(d["cost"])
        if d["hard_feasible"]:
            assert d["max_slack"] <= c.config.feasibility_tol
    else:
        assert status in ("solver_failure", "injected_failure")
        assert d["hard_feasible"] == 0 and d["success"] == 0
