"""Hostile input: every class of bad value, file and interrupt, through the
CLI (exit code, one line naming the field, nothing written) and the Python
API (a ValueError naming the parameter); the inputs that used to kill or
hang the process, in subprocesses; stale caches, logging and montecarlo
overrides; a property test over random scenario overrides."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ocps import make_ocp

from drake_ofnmpc import (
    ControllerConfig,
    ManipulatorParams,
    OcpDescription,
    PredictionModel,
    SolveStatus,
    SqpSolver,
    TerminalSet,
    compute_terminal_ingredients,
    load_scenario,
    simulate,
)
from drake_ofnmpc.cli import main
from drake_ofnmpc.studies.cases import run_case, run_cases
from drake_ofnmpc.studies.engine import Engine
from drake_ofnmpc.studies.montecarlo import make_cases
from drake_ofnmpc.studies.sweep import parse_grid

MODEL = PredictionModel.for_manipulator(ManipulatorParams())


def _description(**kw):
    """An OcpDescription of the single link (|u| ≤ 1, N = 20, Tp = 0.2)
    with the given fields."""
    return OcpDescription(MODEL, np.eye(4), [[1.0]], 0.2, 20, [-1], [1], **kw)


def cli(argv, tmp_path, capsys):
    """Runs the CLI in-process with --out under tmp_path; returns
    (exit code, stderr, out folder)."""
    out = tmp_path / "out"
    rc = main([*argv, "--out", str(out)])
    return rc, capsys.readouterr().err, out


def refused(rc, err, out, needle):
    lines = [line for line in err.strip().splitlines() if line]
    assert rc == 2, err
    assert len(lines) == 1 and needle in lines[0], err
    assert len(lines[0]) < 400  # bounded: user data is never embedded whole
    assert not out.exists()  # nothing staged, nothing written


RUN_REFUSED = [
    ("X0=[1e300,0,1e300,0]", "Scenario.X0 = [1e+300"),
    ("uncertainty.noise_std=1e300", "UncertaintyConfig.noise_std = 1e+300"),
    ("simulator.start_time=5", "simulator.start_time = 5.0: must be 0"),
    ("simulator.start_time=.nan", "simulator.start_time = nan"),
    ("simulator.accuracy=-1", "simulator.accuracy = -1.0"),
    ("simulator.accuracy=0", "simulator.accuracy = 0.0"),
    ("simulator.accuracy=.nan", "simulator.accuracy = nan"),
    ("simulator.max_step_size=0", "simulator.max_step_size = 0.0"),
    ("simulator.integration_scheme=foo", "simulator.integration_scheme = 'foo'"),
    ("observer.alpha=[-15,6]", "ObserverConfig.alpha = [-15.0, 6.0]: s^2"),
    ("observer.beta=[1,1,5]", "ObserverConfig.beta = [1.0, 1.0, 5.0]: s^3"),
    ("observer.e=1e-300", "ObserverConfig.e = 1e-300"),
    ("controller.N=100000000000000000000000", "ControllerConfig.N = 10000000000"),
    ("controller.N=100000", "ControllerConfig.N = 100000"),
    ("controller.N=400", "ControllerConfig.N = 400: must be an integer in [1, 200]"),
    ("controller.R=[[1e300]]", "ControllerConfig.R = [[1e+300]]"),
    ("plant.k=1e300", "Scenario.plant.k = 1e+300"),
    ("controller.u_max=1e300", "ControllerConfig.u_max = 1e+300"),
    ("controller.x_max=[1e-300,1,1,1]", "ControllerConfig.x_max = [1e-300"),
    (
        "uncertainty.noise_seed=18446744073709551616",
        "noise_seed = 18446744073709551616",
    ),
    ("uncertainty.noise_seed=4294967296", "noise_seed = 4294967296"),
    ("controller.terminal_penalty=maybe", "controller.terminal_penalty = 'maybe'"),
    ("controller.sqp_max_iterations=true", "controller.sqp_max_iterations = True"),
    ("controller.solver_options=5", "controller.solver_options = 5"),
    ("duration=1e9", "Scenario.duration = 1000000000.0"),
    ("controller.delta=1e-2", None),  # valid (YAML 1.1 float): not refused
]


@pytest.mark.parametrize("override, needle", RUN_REFUSED)
def test_run_refuses_bad_values(tmp_path, capsys, override, needle):
    if needle is None:
        s = load_scenario("output_feedback", [override])
        assert s.controller.delta == 0.01
        return
    rc, err, out = cli(["run", "--set", override], tmp_path, capsys)
    refused(rc, err, out, needle)


def test_override_into_a_non_mapping(tmp_path, capsys):
    rc, err, out = cli(
        ["run", "--set", "observer=5", "--set", "observer.e=0.02"], tmp_path, capsys
    )
    refused(rc, err, out, "observer is 5, not a mapping")


@pytest.mark.parametrize(
    "text, needle",
    [
        ("name: [a, b]\n", "name = ['a', 'b']: must be a string"),
        ("duration: 1\nduration: 2\n", "duplicate key 'duration'"),
        ("controller: [unclosed\n", "invalid YAML"),
        ("controller:\n  N: 10\n  N: 20\n", "duplicate key 'N'"),
    ],
)
def test_bad_scenario_files(tmp_path, capsys, text, needle):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    rc, err, out = cli(["run", "--scenario", str(p)], tmp_path, capsys)
    refused(rc, err, out, needle)


def test_binary_and_alias_bomb_files(tmp_path, capsys):
    binary = tmp_path / "b.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    rc, err, out = cli(["run", "--scenario", str(binary)], tmp_path, capsys)
    refused(rc, err, out, f"scenario file {binary}")
    # 9 levels of 9 aliases: 387 M values when expanded
    lines = ['a0: &a0 ["x","x","x","x","x","x","x","x","x"]']
    for i in range(1, 10):
        refs = ",".join([f"*a{i - 1}"] * 9)
        lines.append(f"a{i}: &a{i} [{refs}]")
    lines.append("controller:\n  solver_options: {bomb: *a9}")
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(lines) + "\n")
    assert bomb.stat().st_size < 1000
    t0 = time.perf_counter()
    rc, err, out = cli(["run", "--scenario", str(bomb)], tmp_path, capsys)
    refused(rc, err, out, "more than 100000 values")
    assert time.perf_counter() - t0 < 10.0


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["sweep", "--grid", "observer.e=[0.01"], "unbalanced"),
        (
            ["sweep", "--grid", "observer.e=0.01", "--grid", "observer.e=0.02"],
            "given twice",
        ),
        (["sweep", "--grid", "observer.e=0.01", "--jobs", "-1"], "--jobs"),
        (["sweep", "--grid", "observer.e=0.01", "--ball", "-1"], "--ball"),
        (["sweep", "--grid", "observer.e=0.01", "--ball", "nan"], "--ball"),
        (
            ["sweep", "--grid", "controller.delta=1e-2,abc"],
            "--grid controller.delta = 'abc'",
        ),
        (["montecarlo", "--x0-spread", "1e308"], "montecarlo.x0_spread = 1e+308"),
        (["run", "--timeout", "0"], "--timeout"),
        (["montecarlo", "--seed", "-1"], "--seed"),
    ],
)
def test_study_options_refused(tmp_path, capsys, argv, needle):
    rc, err, out = cli(argv, tmp_path, capsys)
    refused(rc, err, out, needle)


def test_grid_values_with_commas_and_exponents():
    g = parse_grid(["observer.alpha=[15,6],[10,6]", "controller.delta=1e-2,2e-2"])
    assert g == {"observer.alpha": [[15, 6], [10, 6]], "controller.delta": [0.01, 0.02]}


def test_out_folder_rules(tmp_path, capsys):
    """--out "" is refused; a non-empty folder that is not a result of the
    same command is refused unless --force, which writes beside the user's
    files and never removes them; a previous result of the same command is
    replaced without stale files."""
    assert main(["run", "--set", "duration=0.02", "--out", ""]) == 2
    assert "--out: must be a folder path" in capsys.readouterr().err
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "precious.txt").write_text("keep me")
    assert main(["run", "--set", "duration=0.02", "--out", str(foreign)]) == 2
    assert "not empty and not a result" in capsys.readouterr().err
    assert (foreign / "precious.txt").exists()
    assert (
        main(["run", "--set", "duration=0.02", "--out", str(foreign), "--force"]) == 0
    )
    assert (foreign / "precious.txt").read_text() == "keep me"
    # a previous `run` result: replaced whole (the OF figures do not linger
    # beside a state-feedback result)
    assert (foreign / "error_link_angle.png").exists()
    rc = main(
        [
            "run",
            "--scenario",
            "state_feedback",
            "--set",
            "duration=0.02",
            "--out",
            str(foreign),
        ]
    )
    assert rc == 0 and not (foreign / "error_link_angle.png").exists()
    # a sweep folder is not a run folder
    capsys.readouterr()
    assert main(["sweep", "--grid", "observer.e=0.01", "--out", str(foreign)]) == 2
    assert "a result of `ofnmpc run`" in capsys.readouterr().err


def test_stdout_json_is_strict(tmp_path, capsys):
    assert main(["run", "--set", "duration=0.02", "--out", str(tmp_path / "r")]) == 0
    text = capsys.readouterr().out
    json.loads(text, parse_constant=lambda c: pytest.fail(f"bare {c} in JSON"))


# ------------------------------------------------------------------ API


@pytest.mark.parametrize(
    "call, needle",
    [
        (
            lambda: simulate(load_scenario("state_feedback"), duration=-1),
            "simulate.duration = -1",
        ),
        (
            lambda: simulate(load_scenario("state_feedback"), duration=math.nan),
            "simulate.duration = nan",
        ),
        (
            lambda: simulate(load_scenario("state_feedback"), wall_limit=-1),
            "simulate.wall_limit = -1",
        ),
        (lambda: simulate("state_feedback"), "simulate: scenario must be a Scenario"),
        (
            lambda: make_ocp(MODEL, np.eye(4), [[1.0]], 0.2, 20, math.nan),
            "OcpDescription.u_lower = array([nan])",
        ),
        (
            lambda: make_ocp(MODEL, np.eye(4), [[1.0]], -1, 20, 20.0),
            "OcpDescription.horizon = -1",
        ),
        (
            lambda: make_ocp(MODEL, -np.eye(4), [[1.0]], 0.2, 20, 20.0),
            "OcpDescription.Q = ",
        ),
        (
            lambda: make_ocp(MODEL, np.eye(4), [[1.0]], 0.2, 10**6, 20.0),
            "OcpDescription.nodes = 1000000",
        ),
        (
            lambda: _description(
                soft_states=(4,),
                x_lower=[-1] * 4,
                x_upper=[1] * 4,
            ),
            "OcpDescription.soft_states = [4]: must be a list of distinct indices in 0 … 3",
        ),
        (
            lambda: _description(
                x_lower=[-1, -1, 0.5, -1],
                x_upper=[1] * 4,
            ),
            "OcpDescription.x_lower = [-1, -1, 0.5, -1]: must be < 0",
        ),
        (
            lambda: _description(
                x_lower=[-1] * 4,
                x_upper=[1, 1, math.nan, 1],
            ),
            "OcpDescription.x_upper = [1, 1, nan, 1]: entries must not be NaN",
        ),
        (
            lambda: _description(x_lower=[-1] * 4),
            "give both x_lower and x_upper",
        ),
        (
            lambda: _description(
                x_lower=[-1] * 4,
                x_upper=[1] * 4,
                soft_states=(0, 1),
                state_l1=[1, 2, 1, 1],
                penalty="group",
            ),
            "OcpDescription.state_l1 = [1.0, 2.0]: penalty 'group'",
        ),
        (
            lambda: _description(state_l2=-1.0),
            "OcpDescription.state_l2 = -1.0: entries must be ≥ 0",
        ),
        (lambda: TerminalSet("circle"), "TerminalSet.kind = 'circle'"),
        (lambda: TerminalSet("box"), "TerminalSet.box = None"),
        (
            lambda: compute_terminal_ingredients(MODEL, np.eye(4), [[1.0]], -1),
            "compute_terminal_ingredients.u_max = -1",
        ),
        (lambda: load_scenario("output_feedback", "observer.e=0.02"), "not one string"),
        (lambda: load_scenario("output_feedback", [5]), "override 5"),
        (lambda: load_scenario(None), "scenario = None"),
    ],
)
def test_api_errors_name_the_parameter(call, needle):
    with pytest.raises(ValueError) as err:
        call()
    assert needle in str(err.value)


@pytest.mark.parametrize(
    "field, bad",
    [
        ("terminal_penalty", "no"),
        ("soft_constraints", None),
        ("solver_options", 5),
        ("sqp_max_iterations", True),
        ("delay_compensation", 1),
        ("Q", [[1e300] * 4] * 4),
    ],
)
def test_controller_config_types(field, bad):
    cfg = ControllerConfig()
    setattr(cfg, field, bad)
    with pytest.raises(ValueError, match=f"ControllerConfig.{field} ="):
        cfg.validate(n=4, m=1)


def test_model_without_equilibrium_at_the_origin_refused():
    shifted = PredictionModel(
        n=1, m=1, dynamics=lambda X, u: np.array([-X[0] + u[0] + 1.0])
    )
    with pytest.raises(
        ValueError, match=r"f\(0, 0\) = \[1\.0\]: the origin must be an equilibrium"
    ):
        compute_terminal_ingredients(shifted, [[1.0]], [[1.0]], 1.0)


def test_sqp_with_non_finite_state_fails_cleanly():
    ocp = make_ocp(MODEL, np.eye(4), [[1.0]], 0.2, 20, 20.0)
    for x0 in ([math.nan] * 4, [1e308] * 4, [math.inf, 0, 0, 0]):
        res = SqpSolver(ocp).solve(x0)
        assert not res.success and not res.usable
        assert res.status is SolveStatus.INVALID_INITIAL_STATE
        assert np.isfinite(res.z).all()


# ------------------------------------------- run-time containment, exit 3


def _ofnmpc(*argv, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "drake_ofnmpc", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize(
    "override",
    ["X0=[1e300,0,1e300,0]", "uncertainty.noise_std=1e300", "simulator.start_time=5"],
)
def test_former_crashes_exit_2(tmp_path, override):
    """These used to end the process with a segmentation fault or Drake's
    uncatchable 'Failure at ...': now refused before anything runs."""
    p = _ofnmpc("run", "--set", override, "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_diverging_run_stops_cleanly_with_exit_3(tmp_path):
    """X(0) = (1e4, 0, 1e4, 0) is within the limits, but the integrator's step
    size collapses: the run stops, says why in summary.json, exits 3."""
    out = tmp_path / "o"
    p = _ofnmpc(
        "run", "--set", "X0=[1e4,0,1e4,0]", "--set", "duration=0.5", "--out", str(out)
    )
    assert p.returncode == 3, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert (
        s["status"].startswith("integration_failed") or s["status"] == "state_diverged"
    )
    assert not any(x.name.startswith(".partial") for x in out.iterdir())


def test_timeout_stops_the_run_with_exit_3(tmp_path):
    out = tmp_path / "o"
    t0 = time.perf_counter()
    p = _ofnmpc("run", "--set", "duration=60", "--timeout", "1", "--out", str(out))
    assert p.returncode == 3, p.stderr
    assert time.perf_counter() - t0 < 60  # import and build included
    assert json.loads((out / "summary.json").read_text())["status"] == "timeout"


def test_ctrl_c_exits_130_and_leaves_nothing_behind(tmp_path):
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "drake_ofnmpc",
            "run",
            "--set",
            "duration=100",
            "--out",
            str(out),
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # the child starts with SIGINT's default disposition, as from a
        # shell, whatever the test process inherited or set
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 60
    while time.time() < deadline and not (out.exists() and any(out.glob(".partial-*"))):
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == [
        "ofnmpc run: interrupted; partial output removed"
    ]
    assert not any(out.glob(".partial-*"))
    assert not (out / "summary.json").exists()


def test_sweep_with_failed_cases_exits_3_and_retries_them(tmp_path, capsys):
    out = tmp_path / "sw"
    argv = [
        "sweep",
        "--scenario",
        "state_feedback",
        "--grid",
        "observer.e=0.01,0.02",
        "--set",
        "observer=null",
        "--set",
        "duration=0.05",
        "--out",
        str(out),
    ]
    assert main([*argv, "--case-timeout", "1e-9", "--jobs", "1"]) == 3
    rows = list(open(out / "sweep.csv"))
    assert len(rows) == 3 and all("failed: timeout" in r for r in rows[1:])
    # resume without the timeout: the failed cases are run again
    assert main([*argv, "--jobs", "1"]) == 0
    assert all(",ok," in r for r in list(open(out / "sweep.csv"))[1:])


# ------------------------------------------------------- studies you can trust


def test_cases_keyed_by_content_not_path(tmp_path):
    """Editing the scenario file, or another ball radius, gives new keys:
    nothing stale is reused; a corrupt case file is recomputed."""
    f = tmp_path / "mine.yaml"
    f.write_text("name: state_feedback\nduration: 0.03\n")
    cases = lambda: [{"values": {"v": 1}, "overrides": []}]  # noqa: E731
    a = run_cases(str(f), cases(), tmp_path / "s", Engine(jobs=1))
    f.write_text("name: state_feedback\nduration: 0.05\n")
    b = run_cases(str(f), cases(), tmp_path / "s", Engine(jobs=1))
    assert a[0]["duration_s"] == pytest.approx(0.03) and b[0][
        "duration_s"
    ] == pytest.approx(0.05)
    c = run_cases(str(f), cases(), tmp_path / "s", Engine(jobs=1), ball_radius=0.5)
    assert c[0]["ball_radius"] == 0.5
    files = sorted((tmp_path / "s" / "cases").glob("*.json"))
    assert len(files) == 3
    newest = max(files, key=os.path.getmtime)
    newest.write_text('{"key": "trunc')  # a kill mid-write of an old version
    d = run_cases(str(f), cases(), tmp_path / "s", Engine(jobs=1), ball_radius=0.5)
    assert d[0]["status"] == "ok" and json.loads(newest.read_text())["status"] == "ok"


def test_sweep_case_equals_run(tmp_path):
    """A sweep case and `ofnmpc run` of the same scenario give the same
    numbers: logging never changes the integration."""
    from drake_ofnmpc.studies.experiments import run_experiment

    ov = ["duration=0.5"]
    m = run_case("output_feedback", ov)
    s = run_experiment(load_scenario("output_feedback", ov), tmp_path / "r")
    for k in ("cost", "settling_time_s", "final_state_norm", "max_abs_u"):
        assert m[k] == s[k] or (math.isnan(m[k]) and math.isnan(s[k])), k


def test_montecarlo_honours_or_refuses_user_values():
    fixed = [
        "model.k=110",
        "uncertainty.disturbance_offset=0.5",
        "X0=[0.4,0,0.4,0]",
        "uncertainty.noise_seed=7",
    ]
    for case in make_cases("output_feedback", fixed, 3, seed=1, x0_spread=0.01):
        s = load_scenario("output_feedback", case["overrides"])
        assert s.nominal.k == 110 and s.uncertainty.disturbance_offset == 0.5
        assert s.X0[1] == s.X0[3] == 0.0 and s.uncertainty.noise_seed == 7
        assert abs(s.X0[0] - 0.4) <= 0.01 and abs(s.X0[2] - 0.4) <= 0.01
    with pytest.raises(ValueError, match="montecarlo: nothing varies"):
        make_cases("output_feedback", fixed, 3, seed=1)
    for fixed, kw, option in (
        (["uncertainty.noise_std=1e-4"], {"noise_std": 1e-3}, "--noise-std"),
        (["uncertainty.noise_seed=3"], {"noise_std": 1e-3}, "--noise-std"),
        (["model.k=110"], {"mismatch": 0.1}, "--mismatch"),
        (["uncertainty.disturbance_offset=1"], {"disturbance": 1.0}, "--disturbance"),
    ):
        with pytest.raises(ValueError, match=option):
            make_cases("output_feedback", fixed, 2, **kw)


def test_seeds_beyond_32_bits_refused():
    """Drake's RandomGenerator takes 32-bit seeds: 2**32 would give the noise
    of seed 0, so it is refused."""
    with pytest.raises(ValueError, match="noise_seed = 4294967296"):
        load_scenario("output_feedback", ["uncertainty.noise_seed=4294967296"])


# ------------------------------------------------------------ property test

KEYS = {
    "duration": st.one_of(st.floats(-1, 0.05), st.just(math.nan), st.just(0.02)),
    "X0": st.lists(
        st.one_of(st.floats(-1e7, 1e7), st.just(math.inf)), min_size=3, max_size=5
    ),
    "plant.k": st.one_of(st.floats(-1e7, 1e7), st.just(math.nan), st.text(max_size=3)),
    "controller.N": st.one_of(st.integers(-5, 3000), st.booleans(), st.floats(0, 30)),
    "controller.delta": st.sampled_from([0.01, 0.02, 0.0, -0.01, 0.015, 1e300]),
    "controller.u_max": st.one_of(st.floats(-1, 1e8), st.just(math.inf)),
    "controller.mode": st.sampled_from(["rti", "sqp", "converged", "x", 3]),
    "observer.e": st.one_of(st.floats(-1, 2), st.just(1e-300)),
    "observer.beta": st.lists(st.floats(-20, 20), min_size=2, max_size=4),
    "uncertainty.noise_std": st.one_of(st.floats(0, 1e-3), st.floats(-1, 1e300)),
    "uncertainty.noise_seed": st.one_of(st.integers(-1, 2**70), st.just("s")),
    "simulator.accuracy": st.one_of(st.floats(-1, 2), st.just(math.nan)),
    "simulator.max_step_size": st.floats(-1, 1e4),
    "simulator.integration_scheme": st.sampled_from(["radau3", "runge_kutta3", "nope"]),
}


def _yaml(v):
    if isinstance(v, float):
        return ".nan" if math.isnan(v) else (".inf" if v == math.inf else repr(v))
    if isinstance(v, list):
        return "[" + ",".join(_yaml(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    return json.dumps(v) if isinstance(v, str) else str(v)


PROPERTY_RUNS = int(os.environ.get("PROPERTY_RUNS", "60"))


@settings(
    max_examples=PROPERTY_RUNS, deadline=None, suppress_health_check=list(HealthCheck)
)
@given(
    st.dictionaries(st.sampled_from(sorted(KEYS)), st.none(), max_size=4).flatmap(
        lambda d: st.fixed_dictionaries({k: KEYS[k] for k in d})
    )
)
def test_property_random_overrides(tmp_path_factory, overrides):
    """Any overrides: exit code 0, 2 or 3, in bounded time (the duration is
    capped at 0.05 s and the wall clock at 5 s per simulation), and finite outputs when 0."""
    out = tmp_path_factory.mktemp("p") / "o"
    argv = [
        "run",
        "--scenario",
        "state_feedback",
        "--set",
        "duration=0.02",
        "--timeout",
        "5",
    ]
    for k, v in overrides.items():
        argv += ["--set", f"{k}={_yaml(v)}"]
    t0 = time.perf_counter()
    rc = main([*argv, "--out", str(out)])
    assert rc in (0, 2, 3)
    assert time.perf_counter() - t0 < 120
    if rc == 0:
        s = json.loads((out / "summary.json").read_text())
        assert s["status"] == "ok" and math.isfinite(s["cost"])
        data = np.load(out / "trajectory.npz")
        assert np.isfinite(data["X"]).all() and np.isfinite(data["u_samples"]).all()
    if rc == 2:
        assert not out.exists()
