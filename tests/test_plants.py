"""The plant as a tagged union (`systems/plants.py`): each tag loads to its
config from YAML and builds its Drake system and its model; a user
system's `parameters` reach its function; a model of any kind beside any
plant (model mismatch), its fields overridden from the plant's; what a
plant does not take refused naming it; the keys a scenario no longer has
named with what replaced them; a model-mismatch study scales whatever
parameters the model has."""

import textwrap

import numpy as np
import pytest

from drake_ofnmpc import load_scenario
from drake_ofnmpc.studies.montecarlo import make_cases
from drake_ofnmpc.systems import FlexibleJoint, Multibody, TwoLink, UserSystem

PENDULUM = textwrap.dedent(
    """
    import numpy as np
    from drake_ofnmpc import SystemModel

    def make(k=1.0, b=0.0):
        def f(X, u):
            return np.array([X[1], -k * np.sin(X[0]) - b * X[1] + u[0]])

        return SystemModel(f, n=2, m=1, output=lambda X: [X[0]], name="pendulum")
    """
)


def _f(X, u, k, b):
    """The pendulum written again (the oracle of the module's `make`)."""
    return np.array([X[1], -k * np.sin(X[0]) - b * X[1] + u[0]])


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "pend.py").write_text(PENDULUM)
    return tmp_path


def _scenario(folder, body: str):
    path = folder / "s.yaml"
    path.write_text(textwrap.dedent(body))
    return load_scenario(str(path))


@pytest.mark.parametrize(
    "tag, cls, n, m",
    [
        ("!FlexibleJoint {k: 90.0}", FlexibleJoint, 4, 1),
        ("!Multibody {k: 90.0}", Multibody, 4, 1),
        ("!TwoLink {k1: 90.0}", TwoLink, 8, 2),
    ],
)
def test_each_tag_loads_its_config_and_builds_its_system(tag, cls, n, m):
    s = load_scenario("state_feedback" if n == 4 else "two_link", [f"plant={tag}"])
    assert type(s.plant) is cls
    model = s.system_model()
    assert (model.n, model.m) == (n, m)
    plant = s.plant.make_plant(s.dynamics)
    for port in ("u", "y", "state"):
        assert plant.HasInputPort(port) or plant.HasOutputPort(port), port
    assert plant.get_input_port_u().size() == m
    assert plant.get_output_port_state().size() == n
    assert plant.HasInputPort("disturbance") == cls.disturbance_input


def test_the_multibody_plants_model_is_the_closed_form_one():
    a = load_scenario("state_feedback", ["plant=!Multibody {k: 90.0}"])
    b = load_scenario("state_feedback", ["plant.k=90.0"])
    X, u = np.array([0.3, -0.2, 0.1, 0.4]), np.array([1.5])
    np.testing.assert_array_equal(a.system_model().f(X, u), b.system_model().f(X, u))


def test_a_user_systems_parameters_reach_its_function(folder):
    s = _scenario(
        folder,
        """
        plant: !UserSystem
          module: pend.py
          function: make
          parameters: {k: 2.5, b: 0.3}
        X0: [0.5, 0.0]
        """,
    )
    assert s.plant.module == str(folder / "pend.py")  # from the file's folder
    X, u = np.array([0.7, -0.4]), np.array([0.2])
    np.testing.assert_allclose(
        s.system_model().f(X, u), _f(X, u, 2.5, 0.3), rtol=0, atol=1e-15
    )


def test_the_short_form_is_the_tagged_one(folder):
    short = _scenario(folder, "plant: pend.py:make\nX0: [0.5, 0.0]\n")
    assert short.plant == UserSystem(module=str(folder / "pend.py"), function="make")


def test_a_model_of_its_own_beside_the_plant(folder):
    """The controller's and the observer's model is `model`, the simulated
    plant `plant`: the same function at other parameters."""
    s = _scenario(
        folder,
        """
        plant: !UserSystem {module: pend.py, function: make, parameters: {k: 1.3}}
        model: !UserSystem {module: pend.py, function: make}
        X0: [0.5, 0.0]
        """,
    )
    X, u = np.array([1.0, 0.0]), np.array([0.0])
    np.testing.assert_allclose(s.system_model().f(X, u), _f(X, u, 1.0, 0.0), atol=1e-15)
    np.testing.assert_allclose(
        s.plant_system_model().f(X, u), _f(X, u, 1.3, 0.0), atol=1e-15
    )


def test_a_field_of_an_unset_model_starts_from_the_plant():
    s = load_scenario("state_feedback", ["plant.J_l=2.0", "model.k=110"])
    assert type(s.model) is FlexibleJoint
    assert (s.model.J_l, s.model.k) == (2.0, 110.0)  # the plant's J_l kept
    assert (s.plant.J_l, s.plant.k) == (2.0, 100.0)


def test_another_kind_of_plant_replaces_the_base_whole(folder):
    """A user system on top of a built-in manipulator scenario: none of the
    manipulator's parameters leak into it, and the defaults follow its
    size."""
    s = _scenario(folder, "name: state_feedback\nplant: pend.py:make\nX0: [0.5, 0.0]\n")
    assert type(s.plant) is UserSystem and s.plant.parameters == {}
    assert np.array(s.controller.Q).shape == (2, 2)


@pytest.mark.parametrize(
    "override, needle",
    [
        ("plant=!Pendulum {}", "plant: unknown tag '!Pendulum' (known: !FlexibleJoint"),
        ("plant={J_l: 1.0, module: x}", "plant.module: unknown key"),
        ("plant=!TwoLink {}", "ControllerConfig.Q"),  # the arm's 8 states
        ("dynamics=python", "runs as its generated Drake system"),
        ("uncertainty.disturbance_offset=1", "plant TwoLink has no disturbance input"),
        ("plant.k1=-1", "Scenario.plant.k1 = -1.0: must be a finite number"),
    ],
)
def test_what_a_plant_does_not_take_is_refused_naming_it(override, needle):
    base = "state_feedback" if override.startswith("plant=") else "two_link"
    with pytest.raises(ValueError) as err:
        load_scenario(base, [override])
    assert needle in str(err.value) and "\n" not in str(err.value), err.value


@pytest.mark.parametrize(
    "key, needle",
    [
        ("system: pend.py:make", "the plant is `plant: !UserSystem"),
        (
            "plant_system: pend.py:make",
            "the controller's and observer's model `model:`",
        ),
        ("plant_model: multibody", "`plant: !Multibody {...}`"),
    ],
)
def test_the_keys_replaced_by_the_union_say_what_replaced_them(folder, key, needle):
    with pytest.raises(ValueError, match="no longer a key") as err:
        _scenario(folder, key + "\n")
    assert needle in str(err.value)


def test_mismatch_scales_a_user_systems_parameters(folder):
    """Each case's model is the nominal one with every parameter scaled by a
    factor drawn uniform in [1 − m, 1 + m] with the study's seed (drawn
    again here); the plant keeps its parameters."""
    path = folder / "s.yaml"
    path.write_text(
        "plant: !UserSystem {module: pend.py, function: make, "
        "parameters: {k: 2.0, b: 0.5}}\nX0: [0.5, 0.0]\n"
    )
    cases = list(make_cases(str(path), [], 3, seed=7, mismatch=0.2))
    nominal = load_scenario(str(path)).plant.parameters
    assert nominal == {"k": 2.0, "b": 0.5}
    rng = np.random.default_rng(7)
    for case in cases:
        f = dict(zip(nominal, rng.uniform(0.8, 1.2, size=2)))  # in its order
        rng.uniform(-0.0, 0.0)  # the disturbance draw
        rng.uniform(-0.0, 0.0, size=2)  # the X(0) draws
        s = load_scenario(str(path), case["overrides"])
        want = {name: v * f[name] for name, v in nominal.items()}
        assert s.model.parameters == pytest.approx(want, rel=1e-15)
        assert s.plant.parameters == nominal
        assert case["values"]["k"] == pytest.approx(want["k"], rel=1e-15)


def test_mismatch_of_a_model_without_parameters_is_refused(folder):
    path = folder / "s.yaml"
    path.write_text("plant: pend.py:make\nX0: [0.5, 0.0]\n")
    with pytest.raises(ValueError, match="has none .*`parameters:`"):
        make_cases(str(path), [], 3, seed=7, mismatch=0.2)


def test_scaling_multiplies_the_named_parameters_only():
    fj = FlexibleJoint(k=100.0, J_l=2.0).scaled({"k": 1.1})
    assert type(fj) is FlexibleJoint and (fj.k, fj.J_l, fj.Mgl) == (
        110.00000000000001,
        2.0,
        9.8,
    )
    mb = Multibody().scaled({"Mgl": 0.5})
    assert type(mb) is Multibody and (mb.Mgl, mb.k) == (4.9, 100.0)
    arm = TwoLink().scaled({"k2": 2.0})
    assert (arm.k2, arm.k1, arm.m1) == (200.0, 100.0, 1.0)
    user = UserSystem("pend.py", "make", {"k": 2.0, "b": 0.5}).scaled({"k": 3.0})
    assert user.parameters == {"k": 6.0, "b": 0.5}


def test_the_plant_builds_the_system_its_dynamics_name():
    from drake_ofnmpc import FlexibleJointManipulator, SymbolicFlexibleJointManipulator
    from drake_ofnmpc.models.multibody import MultibodyFlexibleJointManipulator

    fj = FlexibleJoint()
    assert type(fj.make_plant("python")) is FlexibleJointManipulator
    # as read from a file: an equal string, not the same object
    read = load_scenario("state_feedback", ["dynamics=python"]).dynamics
    assert type(fj.make_plant("".join(["py", read[2:]]))) is FlexibleJointManipulator
    for dynamics in ("symbolic", "symbolic_raw"):
        assert type(fj.make_plant(dynamics)) is SymbolicFlexibleJointManipulator
    assert type(Multibody().make_plant("python")) is MultibodyFlexibleJointManipulator


def test_only_a_user_system_is_user_code(folder):
    assert load_scenario("output_feedback").user_systems() == []
    assert load_scenario("two_link", ["model=!TwoLink {k1: 90}"]).user_systems() == []
    s = _scenario(
        folder,
        "plant: pend.py:make\nmodel: !UserSystem {module: pend.py, function: make, "
        "parameters: {k: 2.0}}\nX0: [0.5, 0.0]\n",
    )
    assert s.user_systems() == [f"{folder / 'pend.py'}:make"]  # once


@pytest.mark.parametrize(
    "plant, needle",
    [
        ("!FlexibleJoint {k: -1}", "Scenario.plant.k = -1.0: must be a finite number"),
        ("!Multibody {J_r: .nan}", "Scenario.plant.J_r = nan"),
        (
            "{module: 'a:b', function: make}",
            "Scenario.plant = {module: 'a:b', function: 'make'}: module must be",
        ),
        (
            "{module: pend.py, function: not-a-name}",
            "function: 'not-a-name'}: module must be",
        ),
        (
            "{module: pend.py, function: make, parameters: {1k: 2}}",
            "Scenario.plant.parameters: key '1k' must be a Python name",
        ),
        (
            "{module: pend.py, function: make, parameters: {k: .nan}}",
            "Scenario.plant.parameters.k = nan",
        ),
        ("{module: pend.py, function: ''}", "Scenario.plant.function"),
        ("{module: '', function: make}", "Scenario.plant.module"),
    ],
)
def test_a_plant_out_of_its_ranges_is_refused_naming_the_field(folder, plant, needle):
    if plant.startswith("{"):
        plant = "!UserSystem " + plant
    with pytest.raises(ValueError) as err:
        _scenario(folder, f"plant: {plant}\nX0: [0.5, 0.0]\n")
    assert needle in str(err.value), err.value


@pytest.mark.parametrize("field, limit", [("module", 500), ("function", 200)])
def test_a_user_systems_names_have_their_length_limits(folder, field, limit):
    """At the limit the name passes validation (and then fails to load, as
    no such module exists); one past it is refused as too long."""
    for n, needle in ((limit, "cannot import" if field == "module" else "no function"),
                      (limit + 1, f"Scenario.plant.{field}")):  # fmt: skip
        names = {"module": str(folder / "pend.py"), "function": "make"}
        names[field] = "m" * n if field == "module" else "f" * n
        with pytest.raises(ValueError) as err:
            load_scenario("state_feedback", [
                f"plant=!UserSystem {{module: {names['module']}, function: {names['function']}}}"
            ])  # fmt: skip
        assert needle in str(err.value), (n, err.value)


def test_a_model_of_a_user_system_that_does_not_fit_is_named(folder):
    with pytest.raises(ValueError) as err:
        _scenario(folder, "plant: pend.py:make\nmodel: !TwoLink {}\nX0: [0.5, 0.0]\n")
    assert f"has 8 states, the plant {folder / 'pend.py'}:make has 2" in str(err.value)


def test_the_configs_checked_in_python_name_the_tags():
    import dataclasses

    s = load_scenario("state_feedback")
    with pytest.raises(ValueError) as err:
        dataclasses.replace(s, plant=None).validate()
    msg = str(err.value)
    assert "Scenario.plant = None: must be one of !FlexibleJoint, !TwoLink" in msg
    assert "or null" not in msg
    with pytest.raises(
        ValueError, match=r"Scenario.model = 5: must be one of .* or null"
    ):
        dataclasses.replace(s, model=5).validate()
    dataclasses.replace(s, model=None).validate()  # None is no model


@pytest.mark.parametrize(
    "override, sets",
    [
        ("plant=pend.py:make", True),
        ("model.k=1", True),
        ("plant.parameters.k=2", True),
        (" model = null", True),
        ("plantx=1", False),
        ("controller.N=plant", False),
        ("observer.e=0.01", False),
    ],
)
def test_which_overrides_may_load_user_code(override, sets):
    from drake_ofnmpc.systems.plants import sets_plant

    assert sets_plant(override) is sets
