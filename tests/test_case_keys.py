"""The case key (`studies/cases.case_key`): every field of the resolved
scenario, the ball radius, the twin and the user's source are in it; how
the scenario was reached (a built-in name or its saved file, the order of
overrides, an override to the value already there) is not."""

import json
import math

import pytest
import yaml_tags

from drake_ofnmpc.studies.cases import case_key
from drake_ofnmpc.systems.scenario import load_scenario, save_scenario, scenario_to_yaml

CHOICES = {
    "controller.mode": ["converged", "rti", "sqp"],
    "controller.solver": ["sqp", "ipopt", "nlopt"],
    "controller.terminal_set": ["ellipsoid", "box", "none"],
    "simulator.integration_scheme": ["radau3", "runge_kutta3", "implicit_euler"],
    "dynamics": ["symbolic", "symbolic_raw", "python"],
    "name": ["another_name"],
}


def _leaves(d, path=()):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, (*path, k))
    else:
        yield ".".join(path), d


def _changed(key, v):
    """Other values of one field (some may be refused: they are skipped)."""
    if key in CHOICES:
        return [c for c in CHOICES[key] if c != v]
    if isinstance(v, bool):
        return [not v]
    if isinstance(v, int):
        return [v + 1, v + 2]
    if isinstance(v, float):
        return [5.0] if math.isinf(v) else [v * 1.25 + 0.01, v * 0.5]
    if isinstance(v, list) and v and isinstance(v[0], list):
        return [
            [[x * 1.5 + (i == j) for j, x in enumerate(r)] for i, r in enumerate(v)]
        ]
    if isinstance(v, list) and v:
        return [[v[0] * 1.5 + 0.1, *v[1:]], [*v[:-1], v[-1] * 0.5 + 0.05]]
    return []


@pytest.mark.parametrize("base", ["output_feedback", "two_link_output_feedback"])
def test_every_field_of_the_scenario_is_in_the_key(base):
    """Each valid change of any one field gives a new key (and a new,
    different one for each change)."""
    sc = load_scenario(base)
    k0 = case_key(sc, 0.05)
    data = yaml_tags.load(scenario_to_yaml(sc))
    keys, fields = {k0}, set()
    leaves = [(f, v) for f, v in _leaves(data) if not f.endswith("_tag")]
    if data["plant"]["_tag"] == "!FlexibleJoint":  # the plant's kind, and a model
        leaves += [("plant", "!Multibody {}"), ("model", "!Multibody {}")]
    for field, value in leaves:
        if field in ("plant", "model"):
            other = load_scenario(base, [f"{field}={value}"])
            k = case_key(other, 0.05)
            assert k not in keys, field
            keys.add(k)
            continue
        for new in [c for c in _changed(field, value) if c != value]:
            try:
                other = load_scenario(base, [f"{field}={json.dumps(new)}"])
            except ValueError:
                continue  # refused (e.g. N that δ is not a multiple of)
            k = case_key(other, 0.05)
            assert k not in keys, (field, new)
            keys.add(k)
            fields.add(field)
    assert len(fields) >= 50  # measured: 62 and 55 of the fields took a change


def test_the_ball_the_twin_the_versions_and_the_format_are_in_the_key(monkeypatch):
    import drake_ofnmpc.studies.cases as sweep

    sc = load_scenario("output_feedback")
    keys = [
        case_key(sc, 0.05),
        case_key(sc, 0.05 * (1 + 1e-12)),
        case_key(sc, 0.05, twin=False),
    ]
    monkeypatch.setattr(sweep, "__version__", sweep.__version__ + ".post1")
    keys.append(case_key(sc, 0.05))
    monkeypatch.setattr(sweep, "_drake_version", lambda: "0.0.0")
    keys.append(case_key(sc, 0.05))
    monkeypatch.setattr(sweep, "CASE_FORMAT", sweep.CASE_FORMAT + 1)
    keys.append(case_key(sc, 0.05))
    assert len(set(keys)) == len(keys)


def test_how_the_scenario_was_reached_is_not_in_the_key(tmp_path):
    """The built-in name, its saved scenario file, overrides in any order
    and overrides to the value already there: one key."""
    sc = load_scenario("output_feedback", ["observer.e=0.02", "controller.N=40"])
    k = case_key(sc, 0.05)
    f = tmp_path / "s.yaml"
    save_scenario(sc, f)
    assert case_key(load_scenario(str(f)), 0.05) == k
    again = load_scenario("output_feedback", ["controller.N=40", "observer.e=0.02"])
    assert case_key(again, 0.05) == k
    same = load_scenario(
        "output_feedback",
        ["observer.e=0.02", "controller.N=40", "controller.u_max=20.0", "duration=5"],
    )
    assert same.duration == sc.duration and case_key(same, 0.05) == k
    assert case_key(scenario_to_yaml(sc), 0.05, system=sc.user_systems()) == k
