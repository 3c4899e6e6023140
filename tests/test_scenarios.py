import math
from pathlib import Path

import numpy as np
import pytest
import yaml_tags

from drake_ofnmpc.systems.scenario import (
    BUILTIN_SCENARIOS,
    ControllerConfig,
    ObserverConfig,
    Scenario,
    load_scenario,
    save_scenario,
    scenario_to_yaml,
)


def test_builtin_defaults_equal_thesis_tables():
    sf = load_scenario("state_feedback")
    c = sf.controller
    assert (c.Tp, c.N, c.delta, c.u_max) == (0.2, 20, 0.01, 20.0)
    np.testing.assert_array_equal(np.array(c.Q), np.eye(4))
    assert c.R == [[1.0]]
    assert sf.X0 == [0.9, 0.0, 0.9, 0.0]
    assert c.x_max == [1.5] * 4 and c.terminal_box == [0.5, 1.0, 0.5, 1.0]
    assert sf.observer is None
    of = load_scenario("output_feedback")
    np.testing.assert_array_equal(np.array(of.controller.Q), 8 * np.eye(4))
    assert of.controller.R == [[0.35]]
    o = of.observer
    assert (o.e, o.alpha, o.beta) == (0.01, [15.0, 6.0], [12.0, 14.0, 1.0])
    assert (o.sat_z1, o.sat_z2, o.sat_sigma) == (5.0, 5.0, 70.0)
    assert o.initial_estimate == [0.9, 0.0, 0.9, 0.0, 0.0]
    assert of.X0 == [0.5, 0.0, 0.5, 0.0]
    assert of.simulator.integration_scheme == "radau3"


@pytest.mark.parametrize("name", list(BUILTIN_SCENARIOS))
def test_yaml_round_trip(tmp_path, name):
    s = load_scenario(name)
    path = tmp_path / "s.yaml"
    save_scenario(s, path)
    s2 = load_scenario(str(path))
    assert scenario_to_yaml(s2) == scenario_to_yaml(s)


def _text_on_drakes_dump(scenario):
    """The YAML built on Drake's typed dump, as scenario_to_yaml promises to
    write it (None fields whose default is not None marked null)."""
    from pydrake.common.yaml import yaml_dump_typed

    from drake_ofnmpc.systems.scenario import _null_fields

    def omit_none(d):  # Drake writes an optional union's None as null
        return {
            k: omit_none(v) if isinstance(v, dict) else v
            for k, v in d.items()
            if v is not None
        }

    data = omit_none(yaml_tags.load(yaml_dump_typed(scenario)))
    for path in _null_fields(scenario, Scenario()):
        d = data
        for name in path[:-1]:
            d = d.setdefault(name, {})
        d[path[-1]] = None
    # Drake writes no tag for a union's first member; the package always
    # writes it (the plant's kind stays readable in every file it writes)
    for field in ("plant", "model"):
        if isinstance(data.get(field), dict) and "_tag" not in data[field]:
            data[field] = {"_tag": "!FlexibleJoint", **data[field]}
    return yaml_tags.dump(data)


USER_MODULE = """
import sys
sys.path.insert(0, {examples!r})
from custom_system import chain3
from drake_ofnmpc import SystemModel

def make():
    return SystemModel(chain3, n=5, m=1, output=lambda X: [X[2]], name="chain3")
"""


@pytest.mark.parametrize(
    "name, overrides",
    [(n, []) for n in BUILTIN_SCENARIOS]
    + [
        (
            "output_feedback",
            [
                'controller.solver_options={"max_iter": 100, "tol_gap_abs": 1e-8, "equilibrate_enable": 1}'
            ],
        ),
        ("output_feedback", ["controller.x_max=null", "duration=3"]),
        ("state_feedback", ["observer=null", "model.k=80", "X0=[1, 0, 0.5, 0]"]),
        ("user", []),
        ("user", ["observer.e=0.02"]),
    ],
)
def test_yaml_text_is_the_one_built_on_drakes_typed_dump(tmp_path, name, overrides):
    if name == "user":
        examples = str(Path(__file__).resolve().parents[1] / "examples")
        (tmp_path / "mysys.py").write_text(USER_MODULE.format(examples=examples))
        extra = "observer: {e: 0.05, beta: [4.0, 6.0, 4.0, 1.0]}\n" if overrides else ""
        (tmp_path / "s.yaml").write_text(
            f"plant: !UserSystem {{module: mysys.py, function: make}}\n{extra}"
        )
        name, overrides = str(tmp_path / "s.yaml"), overrides
    sc = load_scenario(name, overrides)
    assert scenario_to_yaml(sc) == _text_on_drakes_dump(sc)


@pytest.mark.parametrize("name", list(BUILTIN_SCENARIOS))
def test_a_loaded_scenario_is_the_one_its_file_holds(name):
    """load_scenario writes Drake's loader only what differs from
    Scenario(); what it loads must still be, field for field, the scenario
    Drake's typed loader reads from the built-in's packaged YAML file (and,
    with overrides, that one with the named fields replaced)."""
    import dataclasses

    from pydrake.common.yaml import yaml_load_typed

    from drake_ofnmpc.systems.scenario import Scenario, builtin_scenario_text

    made = yaml_load_typed(schema=Scenario, data=builtin_scenario_text(name))
    assert scenario_to_yaml(load_scenario(name)) == scenario_to_yaml(made)
    got = load_scenario(name, ["duration=0.5", "controller.u_max=15"])
    want = dataclasses.replace(
        made,
        duration=0.5,
        controller=dataclasses.replace(made.controller, u_max=15.0),
    )
    assert scenario_to_yaml(got) == scenario_to_yaml(want)


def test_inline_override_changes_only_what_it_names():
    base = load_scenario("output_feedback")
    s = load_scenario(
        "output_feedback",
        ["observer.e=0.005", "controller.N=10", "controller.delta=0.02"],
    )
    assert s.observer.e == 0.005 and s.controller.N == 10
    a = scenario_to_yaml(base).splitlines()
    b = scenario_to_yaml(s).splitlines()
    changed = [(x, y) for x, y in zip(a, b) if x != y]
    assert len(a) == len(b) and len(changed) == 3
    assert all(any(k in y for k in ("e:", "N:", "delta:")) for _, y in changed)


def test_model_separate_from_plant():
    s = load_scenario("state_feedback", ["model.k=110"])
    assert s.plant.k == 100.0 and s.nominal.k == 110.0


def test_file_plus_overrides(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("name: output_feedback\nduration: 1.5\nobserver:\n  e: 0.02\n")
    s = load_scenario(str(path), ["controller.R=[[0.5]]"])
    assert s.duration == 1.5 and s.observer.e == 0.02
    assert s.controller.R == [[0.5]] and s.observer.alpha == [15.0, 6.0]


@pytest.mark.parametrize(
    "override, needle",
    [
        ("foo=1", "unknown key 'foo'"),
        ("controller.foo=2", "unknown key 'controller.foo'"),
        ("controller.N=0", r"ControllerConfig\.N = 0: must be an integer"),
        ("controller.N=abc", r"controller\.N = 'abc': must be of type int"),
        ("controller.Tp=-1", r"ControllerConfig\.Tp = -1"),
        (
            "controller.delta=0.015",
            r"ControllerConfig\.delta = 0\.015: must be an integer multiple",
        ),
        ("controller.delta=0.5", r"ControllerConfig\.delta = 0\.5: must not exceed"),
        ("controller.Q=[[1,0],[0,1]]", r"ControllerConfig\.Q = .*must be \(4, 4\)"),
        (
            "controller.Q=[[1,0,0,0],[0,-1,0,0],[0,0,1,0],[0,0,0,1]]",
            r"ControllerConfig\.Q = .*semidefinite",
        ),
        ("controller.R=[[0]]", r"ControllerConfig\.R = .*positive definite"),
        ("controller.u_max=0", r"ControllerConfig\.u_max = 0"),
        ("controller.x_max=[1,1,1]", r"ControllerConfig\.x_max = .*4 entries"),
        ("controller.terminal_set=cube", r"ControllerConfig\.terminal_set = 'cube'"),
        ("controller.kappa_fraction=1.5", r"ControllerConfig\.kappa_fraction = 1\.5"),
        ("controller.solver=snopt", r"ControllerConfig\.solver = 'snopt'.*never used"),
        ("controller.mode=fast", r"ControllerConfig\.mode = 'fast'"),
        ("plant.k=nan", r"Scenario\.plant\.k = nan"),
        ("observer.e=0", r"ObserverConfig\.e = 0"),
        ("X0=[1,2]", r"Scenario\.X0 = .*4 entries"),
        ("duration=inf", r"Scenario\.duration = inf"),
        ("noequals", "must be key=value"),
    ],
)
def test_validation_errors_name_the_parameter(override, needle):
    with pytest.raises(ValueError, match=needle):
        load_scenario("output_feedback", [override])


def test_unknown_scenario_and_bad_yaml(tmp_path):
    with pytest.raises(ValueError, match="nosuch"):
        load_scenario("nosuch")
    p = tmp_path / "bad.yaml"
    p.write_text("controller:\n  nokey: 1\n")
    with pytest.raises(ValueError, match="nokey"):
        load_scenario(str(p))


def test_dataclass_validate_direct():
    with pytest.raises(ValueError, match="beta"):
        ObserverConfig(beta=[1.0, 2.0]).validate(2, 1)
    with pytest.raises(ValueError, match="sat_sigma"):
        ObserverConfig(sat_sigma=float("nan")).validate(2, 1)
    ControllerConfig().validate(n=4, m=1)
    ControllerConfig().validate(n=3, m=1)  # its defaults are sized by the model
    with pytest.raises(ValueError, match=r"must be \(3, 3\)"):
        ControllerConfig(Q=np.eye(4).tolist()).validate(n=3, m=1)
    with pytest.raises(ValueError, match="terminal_box = null: terminal_set 'box'"):
        ControllerConfig(terminal_set="box").validate(n=3, m=1)
    Scenario().validate()
    assert math.isclose(ControllerConfig().interval, 0.01)


def test_python_defaults_follow_the_model_not_the_thesis():
    """ControllerConfig() and ObserverConfig() carry nothing sized for the
    manipulator: Q = I_n, R = I_m, no state bounds, the QIH ellipsoid, a
    zero initial estimate — for any n, m, r."""
    c = ControllerConfig()
    for n, m in ((3, 1), (8, 2)):
        Q, R = c.weights(n, m)
        np.testing.assert_array_equal(Q, np.eye(n))
        np.testing.assert_array_equal(R, np.eye(m))
        assert c.state_bounds(n) == (None, None)
    assert c.terminal_set == "ellipsoid" and c.terminal_box is None
    o = ObserverConfig()
    assert o.initial_state(2, 1) == [0.0] * 5
    assert o.initial_state(3, 2) == [0.0] * 12


def test_exponent_without_dot_is_a_float():
    # YAML 1.1 (PyYAML) reads "1e-4" as a string; it must still work.
    s = load_scenario("output_feedback", ["uncertainty.noise_std=1e-4"])
    assert s.uncertainty.noise_std == 1e-4


# ScenarioResolver: a study's fast way to load_scenario(base, fixed + case).
def _resolver_cases(base):
    """(override) per valid change of every leaf field of `base` (as the
    key test draws them), and refused ones: a wrong type, out of range."""
    import json

    from test_case_keys import _changed, _leaves

    data = yaml_tags.load(scenario_to_yaml(load_scenario(base)))
    out = [f"{f}=!Multibody {{}}" for f in ("plant", "model")]  # another kind
    for field, value in _leaves(data):
        if field.endswith("_tag"):
            continue
        for new in _changed(field, value):
            out.append(f"{field}={json.dumps(new)}")
        out.append(f"{field}=abc")
    out += ["observer.e=-1", "controller.N=0", "X0=[1, 2]", "nosuch.key=1"]
    return out


@pytest.mark.parametrize(
    "base, fixed",
    [
        ("output_feedback", ["duration=1.5"]),
        ("two_link_output_feedback", ["observer.e=0.02"]),
        ("examples/mismatch/scenario.yaml", []),
    ],
)
def test_the_resolver_gives_load_scenarios_scenario_or_its_error(base, fixed):
    from drake_ofnmpc.systems.scenario import ScenarioResolver

    root = Path(__file__).resolve().parents[1]
    base = str(root / base) if base.endswith(".yaml") else base
    resolve = ScenarioResolver(base, fixed)
    before = scenario_to_yaml(resolve.base)
    fast = 0
    for item in _resolver_cases(base):
        try:
            want = scenario_to_yaml(load_scenario(base, fixed + [item]))
        except ValueError as err:
            with pytest.raises(ValueError) as got:
                resolve([item])
            assert str(got.value) == str(err), item
            continue
        assert scenario_to_yaml(resolve([item])) == want, item
        fast += resolve._is_leaf(tuple(item.split("=")[0].split(".")))
    # two overrides in one case, a later one winning
    x0 = [0.1 * (i + 1) for i in range(len(resolve.base.X0))]
    two = ["observer.e=0.03", f"X0={x0}", "observer.e=0.04"]
    assert scenario_to_yaml(resolve(two)) == scenario_to_yaml(
        load_scenario(base, fixed + two)
    )
    assert scenario_to_yaml(resolve.base) == before  # the base is never changed
    assert fast >= 40  # most fields take the fast merge (measured: 50+ each)
