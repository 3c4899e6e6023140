"""Scenarios in and out of YAML: `load_scenario` takes a built-in name or a
YAML file and applies inline ``key=value`` overrides (dotted keys) on top,
`save_scenario` / `scenario_to_yaml` write one back, `ScenarioResolver`
resolves a study's cases from one base. The schema (`Scenario`) is in
`schema.py` and the built-in systems and scenarios in `registry.py`; both
are re-exported here, the one place to import the scenario API from.
Scenarios load through Drake's typed YAML (`pydrake.common.yaml`).
"""

import copy
import dataclasses
import functools
import types
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from .. import validation as V
from ..control.config import (  # noqa: F401 - part of the scenario schema
    MODES,
    SOLVERS,
    TERMINAL_SETS,
    ControllerConfig,
    SolverOption,
)
from ..estimation.config import ObserverConfig  # noqa: F401
from .config import FaultConfig, GeometryConfig, UncertaintyConfig  # noqa: F401
from .plants import (  # noqa: F401 - the scenario API in one place
    PLANT_TYPES,
    TAGS,
    FlexibleJoint,
    Multibody,
    PlantConfig,
    TwoLink,
    UserSystem,
    plant_shorthand,
)
from .registry import (  # noqa: F401
    BUILTIN_NAMES,
    BUILTIN_SCENARIOS,
    builtin_scenario_text,
    builtin_text,
    resolve_system,
    user_system_scenario,
)
from .schema import (  # noqa: F401
    DYNAMICS,
    INTEGRATION_SCHEMES,
    Scenario,
    validate_simulator_config,
)

_UNION = (typing.Union, types.UnionType)


def scenario_to_yaml(scenario: Scenario) -> str:
    """The scenario as YAML that loads back to the same scenario: the text
    of Drake's typed dump (`yaml_dump_typed`: every field in declaration
    order, a None field omitted), with every field that is None where its
    default is not written as null (omitted, it would load back as the
    default, e.g. a user system's `controller.x_max`). Written here from the
    fields directly, ~10× faster than the typed dump (a 10 000-case study
    computes it for every case); tests/test_scenario.py checks the text
    equals the one built on Drake's dump."""
    data = _plain(scenario)
    for path in _null_fields(scenario, Scenario()):
        d = data
        for name in path[:-1]:
            d = d.setdefault(name, {})
        d[path[-1]] = None
    return yaml.dump(data, Dumper=_TagDumper, sort_keys=False)


class _Tagged(dict):
    """A plant config's mapping, written with its tag (``!FlexibleJoint``)."""

    def __init__(self, tag, items):
        super().__init__(items)
        self.tag = tag


class _TagDumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):
    """The safe dumper, writing a `_Tagged` mapping with its tag."""


_TagDumper.add_representer(
    _Tagged, lambda dumper, data: dumper.represent_mapping(data.tag, dict(data))
)


def _plain(value):
    """A dataclass or pydrake struct as plain YAML data, as Drake's typed
    dump writes it: fields in declaration order, None fields omitted."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        names = [f.name for f in dataclasses.fields(value)]
    elif hasattr(type(value), "__fields__"):  # a pydrake struct
        names = [f.name for f in type(value).__fields__]
    else:
        names = None
    if names is not None:
        out = {}
        for name in names:
            v = getattr(value, name)
            if v is not None:
                out[name] = _plain(v)
        if type(value) in PLANT_TYPES:
            return _Tagged(f"!{type(value).__name__}", out)
        return out
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def _null_fields(obj, default, path=()):
    """Paths of the fields that are None where the default is not (the
    YAML dump omits None, which would load back as the default)."""
    out = []
    for f in dataclasses.fields(obj):
        v, d = getattr(obj, f.name), getattr(default, f.name)
        if v is None and d is not None:
            out.append([*path, f.name])
        elif dataclasses.is_dataclass(v) and type(v) is type(d):
            out += _null_fields(v, d, (*path, f.name))
        elif dataclasses.is_dataclass(v):
            out += _null_fields(v, type(v)(), (*path, f.name))
    return out


def scenario_from_yaml(text: str) -> Scenario:
    """The scenario `scenario_to_yaml` wrote, validated: how a study hands a
    case to a worker that has none of the client's files."""
    scenario = yaml_load_typed(schema=Scenario, data=text)
    scenario.validate()
    return scenario


def save_scenario(scenario: Scenario, path) -> None:
    """Writes a scenario as YAML, every field resolved.

    Parameters
    ----------
    scenario : Scenario
        The scenario to write.
    path : str or pathlib.Path
        The file to write; `load_scenario` reads it back to an equal scenario.
    """
    Path(path).write_text(scenario_to_yaml(scenario))


def _construct_tagged(loader, suffix, node):
    """A tagged mapping (``!FlexibleJoint {...}``) as the mapping with its
    tag under ``_tag``, as Drake's typed loader reads it."""
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(
            None, None, f"tag !{suffix} must tag a mapping", node.start_mark
        )
    if isinstance(loader, _StrictLoader):
        items = _construct_mapping(loader, node, deep=True)
    else:
        items = loader.construct_mapping(node, deep=True)
    return {"_tag": f"!{suffix}", **items}


class _FastLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """libyaml's safe loader where present, reading tagged mappings."""


_FastLoader.add_multi_constructor("!", _construct_tagged)


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing duplicate keys (which it would
    silently resolve to the last), reading tagged mappings."""


def _construct_mapping(loader, node, deep=False):
    keys = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            dup = key in keys
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable key {V.show(key)}", key_node.start_mark
            ) from None
        if dup:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {V.show(key)}", key_node.start_mark
            )
        keys.add(key)
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping
)
_StrictLoader.add_multi_constructor("!", _construct_tagged)


def _yaml_error_line(err) -> str:
    """One line from a PyYAML error: the problem and where."""
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    mark = getattr(err, "problem_mark", None)
    where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
    return f"{problem}{where}"


def _numeric_strings(value):
    """YAML 1.1 reads 1e-4 (no dot) as a string; Drake's loader, and we,
    read it as the float it spells."""
    if isinstance(value, str):
        try:
            f = float(value)
        except ValueError:
            return value
        low = value.strip().lower()
        if low in ("nan", "inf", "+inf", "-inf", "infinity", "-infinity"):
            return value  # YAML spells these .nan / .inf
        return f
    if isinstance(value, list):
        return [_numeric_strings(v) for v in value]
    if isinstance(value, dict):
        return {k: _numeric_strings(v) for k, v in value.items()}
    return value


def parse_value(text: str, what: str):
    """A YAML scalar or flow value from the command line; ValueError if it
    does not parse (named by `what`)."""
    try:
        value = yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as err:
        raise ValueError(f"{what}: value is not valid YAML ({_yaml_error_line(err)})")
    V.count_nodes(value)
    return _numeric_strings(value)


def _override_key(item) -> list[str]:
    """The dotted key of a 'key=value' override, as its parts."""
    if not isinstance(item, str):
        raise ValueError(f"override {V.show(item)}: must be a 'key=value' string")
    if "=" not in item:
        raise ValueError(f"override {V.show(item)}: must be key=value (dotted key)")
    key = item.split("=", 1)[0].strip()
    if not key or any(not part for part in key.split(".")):
        raise ValueError(f"override {V.show(item)}: empty key")
    return key.split(".")


def _parse_override(item) -> tuple[list[str], typing.Any]:
    path = _override_key(item)
    return path, parse_value(item.split("=", 1)[1], f"override {V.show(item)}")


def _field_types(schema) -> dict[str, typing.Any] | None:
    """Field name → type of a dataclass or a pydrake struct, else None."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if fields is not None:
        return {f.name: f.type for f in fields}
    return None


def _unwrap_optional(t):
    args = [a for a in typing.get_args(t) if a is not type(None)]
    if typing.get_origin(t) in (typing.Union, types.UnionType) and len(args) == 1:
        return args[0]
    return t


def _plant_member(schema, data):
    """The member of a union of plant configs that `data` (a mapping, its
    tag under ``_tag``; untagged: the first member) is; None if `schema` is
    no such union. ValueError for a tag that is none of its members."""
    members = [a for a in typing.get_args(schema) if a in PLANT_TYPES]
    if typing.get_origin(schema) not in _UNION or not members:
        return None
    tag = data.get("_tag") if isinstance(data, dict) else None
    if tag is None:
        return members[0]
    for a in members:
        if tag == f"!{a.__name__}":
            return a
    raise ValueError(f"unknown tag {V.show(tag)} (known: {', '.join(TAGS)})")


def _check_key(path: list[str], item: str, data=None) -> None:
    """The dotted key names a field of the schema; a plant config's fields
    are those of the member `data` holds there."""
    schema = Scenario
    for i, part in enumerate(path):
        member = _plant_member(schema, data)
        if member is not None:
            schema = member
        if typing.get_origin(schema) is dict:
            return  # a mapping's keys are its own (UserSystem.parameters)
        types = _field_types(schema)
        if types is None or part not in types:
            raise ValueError(
                f"override {item!r}: unknown key {'.'.join(path[: i + 1])!r}"
                + (f" (known: {', '.join(types)})" if types else "")
            )
        schema = _unwrap_optional(types[part])
        data = data.get(part) if isinstance(data, dict) else None


_MOVED = {
    "system": "the plant is `plant: !UserSystem {module: ..., function: ...}` "
    "(or !FlexibleJoint, !TwoLink, !Multibody)",
    "plant_system": "the true plant is `plant:`, the controller's and "
    "observer's model `model:`, both of any kind (!UserSystem, ...)",
    "plant_model": "the manipulator as Drake's MultibodyPlant is "
    "`plant: !Multibody {...}`",
}
"""Keys a scenario no longer has, and what took their place."""


def _type_name(t) -> str:
    if typing.get_origin(t) in _UNION:
        return " or ".join(_type_name(a) for a in typing.get_args(t))
    return getattr(t, "__name__", None) or str(t).replace("typing.", "")


def _check_types(data, schema, path: str = "") -> None:
    """Checks YAML data against the schema's field types, so that a wrong
    type is reported with the field's dotted name (Drake's own loader names
    only the value)."""
    schema = _unwrap_optional(schema)
    if data is None:
        return
    try:
        member = _plant_member(schema, data)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    if member is not None:
        if not isinstance(data, dict):
            raise ValueError(
                f"{path} = {V.show(data)}: must be a tagged mapping "
                f"({', '.join(TAGS)}) or 'file.py:function'"
            )
        schema, data = member, {k: v for k, v in data.items() if k != "_tag"}
    types = _field_types(schema)
    if types is not None:
        if not isinstance(data, dict):
            raise ValueError(
                f"{path or 'scenario'}: must be a mapping, got {V.show(data)}"
            )
        for k, v in data.items():
            where = f"{path}.{k}" if path else k
            if k not in types:
                moved = _MOVED.get(where)
                if moved:
                    raise ValueError(f"{where}: no longer a key; {moved}")
                raise ValueError(f"{where}: unknown key (known: {', '.join(types)})")
            _check_types(v, types[k], where)
        return
    origin = typing.get_origin(schema)
    if origin is list:
        if not isinstance(data, list):
            raise ValueError(f"{path} = {V.show(data)}: must be a list")
        (item,) = typing.get_args(schema)
        for i, v in enumerate(data):
            _check_types(v, item, f"{path}[{i}]")
        return
    if origin is dict:
        if not isinstance(data, dict):
            raise ValueError(f"{path} = {V.show(data)}: must be a mapping")
        for k, v in data.items():
            if not isinstance(k, str):
                raise ValueError(f"{path}: key {V.show(k)} must be a string")
            _check_types(v, typing.get_args(schema)[1], f"{path}.{k}")
        return
    if schema is bool:
        ok = isinstance(data, bool)
    elif schema is int:
        ok = isinstance(data, int) and not isinstance(data, bool)
    elif schema is float:
        ok = isinstance(data, (int, float)) and not isinstance(data, bool)
        if isinstance(data, str):  # YAML 1.1 reads 1e-4 as a string;
            try:  # Drake's loader parses it as a float, and so do we
                float(data)
                ok = True
            except ValueError:
                ok = False
    elif schema is str:
        ok = isinstance(data, str)
    elif typing.get_origin(schema) in _UNION:
        ok = any(_type_ok(data, a) for a in typing.get_args(schema))
    else:
        ok = True
    if not ok:
        raise ValueError(
            f"{path} = {V.show(data)}: must be of type {_type_name(schema)}"
        )


def _type_ok(data, t) -> bool:
    try:
        _check_types(data, t)
    except ValueError:
        return False
    return True


def _apply_overrides(data: dict, overrides: typing.Iterable[str]) -> dict:
    data = copy.deepcopy(data)
    for item in overrides:
        path, value = _parse_override(item)
        if len(path) == 1 and path[0] in ("plant", "model"):
            value = plant_shorthand(value)
        _check_key(path, item, data)
        if path[0] == "model" and len(path) > 1 and data.get("model") is None:
            data["model"] = copy.deepcopy(data.get("plant"))  # the plant's, changed
        node = data
        for i, part in enumerate(path[:-1]):
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
            if not isinstance(node, dict):
                raise ValueError(
                    f"override {V.show(item)}: {'.'.join(path[: i + 1])} is "
                    f"{V.show(node)}, not a mapping (set it as a whole or drop "
                    "the earlier override)"
                )
        node[path[-1]] = value
    return data


def _overrides_list(overrides) -> list:
    if isinstance(overrides, (str, bytes)):
        raise ValueError(
            f"overrides = {V.show(overrides)}: must be a list of 'key=value' "
            "strings, not one string"
        )
    try:
        return list(overrides)
    except TypeError:
        raise ValueError(
            f"overrides = {V.show(overrides)}: must be a list of 'key=value' strings"
        ) from None


@functools.lru_cache(maxsize=1)
def _default_data() -> dict:
    """Scenario()'s YAML data, parsed once (read, never modified)."""
    return _fast_load(scenario_to_yaml(Scenario()))


def _changed(data: dict, default: dict) -> dict:
    """The entries of `data` that differ from `default` (nested mappings
    compared entry by entry; anything else, lists included, whole; a value
    of another type, e.g. 10 for 10.0, counts as different)."""
    out = {}
    for k, v in data.items():
        d = default.get(k, _MISSING)
        if isinstance(v, dict) and isinstance(d, dict):
            if v.get("_tag") != d.get("_tag"):
                out[k] = v  # a plant of another kind: whole
                continue
            sub = _changed(v, d)
            if sub:
                out[k] = {"_tag": v["_tag"], **sub} if "_tag" in v else sub
        elif d is _MISSING or type(v) is not type(d) or v != d:
            out[k] = v
    return out


_MISSING = object()


def _fast_load(text: str):
    """Our own YAML (a dumped scenario) with libyaml's loader when present."""
    return yaml.load(text, Loader=_FastLoader)


def sets_key(overrides, key: str) -> bool:
    """Some `key=value` of `overrides` sets `key`."""
    return any(str(o).split("=", 1)[0].strip() == key for o in overrides)


def delta_rule(name_or_file, overrides) -> tuple[list[str], str | None]:
    """The rule for a sampling period given without a horizon node count:
    when `overrides` set `controller.delta` and not `controller.N`, N =
    round(Tp/δ) is added (one input interval per sample, Tp kept, as in the
    thesis). Returns (overrides, a sentence saying what was set, or None).
    The command line's `--set` and a sweep's grid both follow it."""
    overrides = list(overrides)
    if not sets_key(overrides, "controller.delta") or sets_key(
        overrides, "controller.N"
    ):
        return overrides, None
    sc = load_scenario(name_or_file, overrides)
    c = sc.controller
    N = max(1, round(c.Tp / c.delta))
    return overrides + [f"controller.N={N}"], (
        f"controller.delta = {c.delta:g} without controller.N: N = Tp/δ = {N} "
        f"(Tp = {c.Tp:g} kept, one input interval per sample; set controller.N "
        "to choose another)"
    )


def _from_folder(plant, base_dir: str):
    """A `UserSystem` mapping with a relative 'file.py' module made absolute
    from the scenario file's folder, and only from it (anything else as
    given)."""
    if not isinstance(plant, dict) or plant.get("_tag") != "!UserSystem":
        return plant
    mod = plant.get("module")
    if isinstance(mod, str) and mod.endswith(".py") and not Path(mod).is_absolute():
        return {**plant, "module": str((Path(base_dir) / mod).resolve())}
    return plant


def _read_scenario_file(key: str) -> dict:
    """The mapping a scenario file holds, checked: it exists, ≤ 1 MB, UTF-8,
    valid YAML without duplicate keys, ≤ MAX_YAML_NODES values, a mapping
    whose fields have the schema's types."""
    path = Path(key)
    if not key or not path.is_file():
        raise ValueError(
            f"scenario {V.show(key)}: not a built-in name "
            f"({', '.join(BUILTIN_SCENARIOS)}) nor an existing YAML file"
        )
    if path.stat().st_size > 1_000_000:
        raise ValueError(f"scenario file {key}: larger than 1 MB, refused")
    try:
        file_text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"scenario file {key}: not a UTF-8 text file") from None
    except OSError as err:
        raise ValueError(f"scenario file {key}: cannot be read ({err.strerror})")
    try:
        file_data = yaml.load(file_text, Loader=_StrictLoader)
    except yaml.YAMLError as err:
        raise ValueError(
            f"scenario file {key}: invalid YAML ({_yaml_error_line(err)})"
        ) from None
    if file_data is None:
        file_data = {}
    if not isinstance(file_data, dict):
        raise ValueError(f"scenario file {key}: must hold a mapping")
    V.count_nodes(file_data)
    file_data = _numeric_strings(file_data)
    base_name = file_data.get("name", "state_feedback")
    if not isinstance(base_name, str):
        raise ValueError(
            f"scenario file {key}: name = {V.show(base_name)}: must be a string"
        )
    for field in ("plant", "model"):
        if field in file_data:
            file_data[field] = plant_shorthand(file_data[field])
    # an untagged plant or model changes the base's, checked once merged
    _check_types(
        {
            k: v
            for k, v in file_data.items()
            if not (k in ("plant", "model") and isinstance(v, dict) and "_tag" not in v)
        },
        Scenario,
    )
    return file_data


_MANIPULATORS = ("!FlexibleJoint", "!Multibody")


def _plant_tag(data: dict):
    """The tag of the plant a scenario's data holds (None: untagged or
    not given)."""
    plant = data.get("plant")
    return plant.get("_tag") if isinstance(plant, dict) else None


def _file_data(key: str):
    """(the base data merged with the file's, the file's data): the base is
    the built-in scenario the file names (`name`) if it is of the same
    plant (or gives none), a default scenario sized by the file's plant, or
    state_feedback."""
    file_data = _read_scenario_file(key)
    path = Path(key)
    base_name = file_data.get("name", "state_feedback")
    base_dir = str(path.resolve().parent)
    for field in ("plant", "model"):
        if field in file_data:
            file_data = {**file_data, field: _from_folder(file_data[field], base_dir)}
    geometry = file_data.get("geometry")
    if isinstance(geometry, dict) and isinstance(geometry.get("model_file"), str):
        f = Path(geometry["model_file"])
        if not f.is_absolute():
            f = (Path(base_dir) / f).resolve()
            file_data = {**file_data, "geometry": {**geometry, "model_file": str(f)}}
    tag = _plant_tag(file_data)
    builtin = None
    if base_name in BUILTIN_SCENARIOS:
        builtin = _fast_load(builtin_text(base_name))
    same = builtin is not None and (
        tag in (None, _plant_tag(builtin))
        or {tag, _plant_tag(builtin)} <= set(_MANIPULATORS)
    )
    if same:
        data = builtin  # e.g. a file on top of 'two_link'
    elif tag is not None and tag not in _MANIPULATORS:
        plant = _load_plant(file_data["plant"], "plant")
        data = _fast_load(scenario_to_yaml(user_system_scenario(plant)))
        obs = file_data.get("observer")
        if isinstance(obs, dict) and "initial_estimate" not in obs:
            # the stated rule: a zero initial estimate unless given
            um = plant.make_model()
            file_data = dict(file_data)
            file_data["observer"] = {
                **obs,
                "initial_estimate": [0.0] * (um.n + um.m),  # m(r + 3)
            }
    else:
        data = _fast_load(builtin_text("state_feedback"))
    merged = _merge(data, file_data)
    model = file_data.get("model")
    if isinstance(model, dict) and "_tag" not in model and data.get("model") is None:
        merged["model"] = _merge(
            merged.get("plant") or {}, model
        )  # the plant's, changed
    return merged, file_data


def _load_plant(data: dict, where: str):
    """The plant config a tagged mapping describes, validated (ValueError
    naming `where`)."""

    @dataclasses.dataclass
    class _One:
        plant: PlantConfig = dataclasses.field(default_factory=FlexibleJoint)

    try:
        plant = yaml_load_typed(
            schema=_One, data=yaml.dump({"plant": data}, Dumper=_TagDumper)
        ).plant
    except (RuntimeError, ValueError, TypeError) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{where}: {msg[:200]}") from None
    plant.validate(f"Scenario.{where}")
    return plant


def load_scenario(
    name_or_file: str | Path = "state_feedback",
    overrides: typing.Iterable[str] = (),
) -> Scenario:
    """A scenario: built-in or from a file, then inline overrides.

    Parameters
    ----------
    name_or_file : str or pathlib.Path
        A built-in scenario by name (`BUILTIN_NAMES`), or a YAML file, read
        on top of the built-in default of its ``name`` (else of
        ``state_feedback``).
    overrides : iterable of str
        ``key=value`` settings applied in order, e.g. ``controller.N=10`` or
        ``observer.e=0.005``.

    Returns
    -------
    Scenario
        The resolved and validated scenario.

    Raises
    ------
    ValueError
        Naming the offending key or value.
    """
    overrides = _overrides_list(overrides)
    if not isinstance(name_or_file, (str, Path)):
        raise ValueError(
            f"scenario = {V.show(name_or_file)}: must be a built-in name or a path"
        )
    key = str(name_or_file)
    file_data: dict = {}
    if key in BUILTIN_SCENARIOS:
        data = _fast_load(builtin_text(key))
    else:
        data, file_data = _file_data(key)
    data = _apply_overrides(data, overrides)
    _explicit_integration(data, file_data, overrides)
    _check_types(data, Scenario)
    # Drake's loader fills what the text omits with the schema's defaults,
    # so only what differs from Scenario() is written: its (pure-Python)
    # parse is most of a load, which a 10 000-case study does per case
    text = yaml.dump(
        _changed(data, _default_data()),
        Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper),
    )
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, ValueError, TypeError) as err:
        where = f" with overrides {V.show(overrides)}" if overrides else ""
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"scenario {V.show(key)}{where}: {msg[:200]}") from None
    scenario.validate()
    return scenario


_INTEGRATION_KEYS = (
    ("simulator", "integration_scheme"),
    ("simulator", "accuracy"),
    ("uncertainty", "split_noise_response"),
)


def _explicit_integration(data: dict, file_data: dict, overrides) -> None:
    """An integration the user sets wins over `noise_integration: auto`: a
    scenario file or override that sets simulator.integration_scheme,
    simulator.accuracy or uncertainty.split_noise_response (or a whole
    `simulator`) and not uncertainty.noise_integration gets 'as_set'."""
    paths = {tuple(_override_key(item)) for item in overrides}
    for group in ("simulator", "uncertainty"):
        sub = file_data.get(group)
        if isinstance(sub, dict):
            paths |= {(group, k) for k in sub}
    said = {("uncertainty", "noise_integration"), ("uncertainty",)}
    if paths & said:
        return
    if any(p in paths or p[:1] in paths for p in _INTEGRATION_KEYS):
        unc = data.get("uncertainty")
        if isinstance(unc, dict):
            unc["noise_integration"] = "as_set"
        elif unc is None:
            data["uncertainty"] = {"noise_integration": "as_set"}


def _merge(base: dict, top: dict) -> dict:
    """`top` on top of `base`, recursively for nested mappings."""
    out = dict(base)
    for k, v in top.items():
        if (
            isinstance(v, dict)
            and isinstance(out.get(k), dict)
            and v.get("_tag", out[k].get("_tag")) == out[k].get("_tag")
        ):  # a plant of another kind (tag) replaces the base's whole
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


_SLOW_KEYS = (
    ("name",),
    ("simulator",),
    ("uncertainty", "split_noise_response"),
    ("uncertainty", "noise_integration"),
)
"""Override keys `ScenarioResolver` always passes to `load_scenario`: they
choose the base a file is read on, or take part in the rule for an
explicit integration (`_explicit_integration`)."""


class ScenarioResolver:
    """``load_scenario(name_or_file, fixed + extra)`` for many `extra`.

    A study resolves every case from the same scenario and fixed overrides;
    this resolves those once and applies each case's own overrides on top.
    An override of a leaf field (a number, a string, a flag or a list of
    numbers, reached through fields that are set in the resolved scenario)
    is merged by Drake's typed loader into a copy of it, the way
    `load_scenario` merges it into the scenario's data; anything else, and
    any override that fails there, goes through `load_scenario` itself, so
    the result and every error are the same (tests/test_scenarios.py
    compares the two over every field). About six times faster per case.

    Parameters
    ----------
    name_or_file : str or pathlib.Path
        As `load_scenario`.
    fixed : iterable of str
        The overrides every case shares, applied first.
    """

    def __init__(self, name_or_file, fixed=()):
        self.name_or_file = name_or_file
        self.fixed = _overrides_list(fixed)
        self.base = load_scenario(name_or_file, self.fixed)
        self._leaf_cache: dict[tuple, bool] = {}

    def __call__(self, extra=()) -> Scenario:
        """The scenario with `extra` applied after the fixed overrides.

        Parameters
        ----------
        extra : iterable of str
            This case's ``key=value`` overrides.

        Returns
        -------
        Scenario
            Equal to ``load_scenario(name_or_file, fixed + extra)``.
        """
        extra = _overrides_list(extra)
        try:
            scenario = self._merged(extra)
        except Exception:  # noqa: BLE001 - the full load gives its own error
            scenario = None
        if scenario is None:
            return load_scenario(self.name_or_file, self.fixed + extra)
        return scenario

    def _merged(self, extra) -> Scenario | None:
        if not extra:
            return copy.deepcopy(self.base)
        nested: dict = {}
        for item in extra:
            path, value = _parse_override(item)
            if not self._is_leaf(tuple(path)):
                return None
            node = nested
            for part in path[:-1]:
                node = node.setdefault(part, {})
            node[path[-1]] = value
        _tag_plants(nested, self.base)
        _check_types(nested, Scenario)
        text = yaml.dump(nested, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper))
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=self.base)
        scenario.validate()
        return scenario

    def _is_leaf(self, path: tuple) -> bool:
        if path not in self._leaf_cache:
            self._leaf_cache[path] = self._leaf(path)
        return self._leaf_cache[path]

    def _leaf(self, path: tuple) -> bool:
        if any(path[: len(k)] == k for k in _SLOW_KEYS):
            return False
        node, schema = self.base, Scenario
        for part in path[:-1]:
            types_ = _field_types(schema)
            if types_ is None or part not in types_ or node is None:
                return False
            node = getattr(node, part, None)
            if node is None or not dataclasses.is_dataclass(node):
                return False
            schema = type(node)  # a union's member: the one the base holds
        types_ = _field_types(schema)
        if types_ is None or path[-1] not in types_:
            return False
        return _replaced_whole(types_[path[-1]])


def _tag_plants(nested: dict, base) -> None:
    """Tags each mapping of `nested` that changes a plant config of `base`
    with that config's tag: Drake's loader reads an untagged mapping as the
    union's first member."""
    for k, v in nested.items():
        node = getattr(base, k, None)
        if isinstance(v, dict) and node is not None:
            if type(node) in PLANT_TYPES:
                v["_tag"] = f"!{type(node).__name__}"
            elif dataclasses.is_dataclass(node):
                _tag_plants(v, node)


def _replaced_whole(t) -> bool:
    """A type whose value an override replaces whole: a scalar, or a
    (nested) list of scalars, or an optional or a union of those."""
    if t in (int, float, str, bool, type(None)):
        return True
    origin = typing.get_origin(t)
    if origin in _UNION:
        return all(_replaced_whole(a) for a in typing.get_args(t))
    if origin is list:
        return all(_replaced_whole(a) for a in typing.get_args(t))
    return False
