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
from ..models.flexible_joint import ManipulatorParams  # noqa: F401
from .config import FaultConfig, GeometryConfig, UncertaintyConfig  # noqa: F401
from .registry import (  # noqa: F401 - the scenario API in one place
    BUILTIN_NAMES,
    BUILTIN_SCENARIOS,
    BUILTIN_SYSTEMS,
    builtin_scenario_text,
    builtin_text,
    resolve_system,
    user_system_scenario,
)
from .schema import (  # noqa: F401
    DYNAMICS,
    INTEGRATION_SCHEMES,
    PLANT_MODELS,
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
    import yaml

    data = _plain(scenario)
    for path in _null_fields(scenario, Scenario()):
        d = data
        for name in path[:-1]:
            d = d.setdefault(name, {})
        d[path[-1]] = None
    return yaml.dump(
        data, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper), sort_keys=False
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
        elif dataclasses.is_dataclass(v) and dataclasses.is_dataclass(d):
            out += _null_fields(v, d, (*path, f.name))
        elif dataclasses.is_dataclass(v) and d is None:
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


class _StrictLoader(__import__("yaml").SafeLoader):
    """PyYAML's safe loader, refusing duplicate keys (which it would
    silently resolve to the last)."""


def _construct_mapping(loader, node, deep=False):
    import yaml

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
    __import__("yaml").resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping
)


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
    import yaml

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


def _check_key(path: list[str], item: str) -> None:
    schema = Scenario
    for i, part in enumerate(path):
        types = _field_types(schema)
        if types is None or part not in types:
            raise ValueError(
                f"override {item!r}: unknown key {'.'.join(path[: i + 1])!r}"
                + (f" (known: {', '.join(types)})" if types else "")
            )
        schema = _unwrap_optional(types[part])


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
    types = _field_types(schema)
    if types is not None:
        if not isinstance(data, dict):
            raise ValueError(
                f"{path or 'scenario'}: must be a mapping, got {V.show(data)}"
            )
        for k, v in data.items():
            where = f"{path}.{k}" if path else k
            if k not in types:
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
        _check_key(path, item)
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
            sub = _changed(v, d)
            if sub:
                out[k] = sub
        elif d is _MISSING or type(v) is not type(d) or v != d:
            out[k] = v
    return out


_MISSING = object()


def _fast_load(text: str):
    """Our own YAML (a dumped scenario) with libyaml's loader when present."""
    import yaml

    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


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


def _from_folder(spec, base_dir: str):
    """A 'file.py:function' spec with a relative path made absolute from
    the scenario file's folder, and only from it (other specs as given)."""
    if isinstance(spec, str) and spec.count(":") == 1:
        mod, fn = spec.split(":")
        if mod.endswith(".py") and not Path(mod).is_absolute():
            return f"{(Path(base_dir) / mod).resolve()}:{fn}"
    return spec


def _read_scenario_file(key: str) -> dict:
    """The mapping a scenario file holds, checked: it exists, ≤ 1 MB, UTF-8,
    valid YAML without duplicate keys, ≤ MAX_YAML_NODES values, a mapping
    whose fields have the schema's types."""
    import yaml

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
    _check_types(file_data, Scenario)
    return file_data


def _file_data(key: str):
    """(the base data merged with the file's, the file's data): the base is
    the built-in scenario the file names (`name`) if it is of the same
    system, a user system's default scenario, or state_feedback."""
    file_data = _read_scenario_file(key)
    path = Path(key)
    base_name = file_data.get("name", "state_feedback")
    base_dir = str(path.resolve().parent)
    for field in ("system", "plant_system"):
        spec = file_data.get(field)
        if _from_folder(spec, base_dir) != spec:
            file_data = {**file_data, field: _from_folder(spec, base_dir)}
    geometry = file_data.get("geometry")
    if isinstance(geometry, dict) and isinstance(geometry.get("model_file"), str):
        f = Path(geometry["model_file"])
        if not f.is_absolute():
            f = (Path(base_dir) / f).resolve()
            file_data = {**file_data, "geometry": {**geometry, "model_file": str(f)}}
    system = file_data.get("system", "flexible_joint")
    builtin = None
    if base_name in BUILTIN_SCENARIOS:
        builtin = _fast_load(builtin_text(base_name))
    if builtin is not None and builtin.get("system", "flexible_joint") == system:
        data = builtin  # e.g. a file on top of 'two_link'
    elif system != "flexible_joint":
        data = _fast_load(scenario_to_yaml(user_system_scenario(system, base_dir)))
        obs = file_data.get("observer")
        if isinstance(obs, dict) and "initial_estimate" not in obs:
            # the stated rule: a zero initial estimate unless given
            um = resolve_system(system, base_dir)
            file_data = dict(file_data)
            file_data["observer"] = {
                **obs,
                "initial_estimate": [0.0] * (um.n + um.m),  # m(r + 3)
            }
    else:
        data = _fast_load(builtin_text("state_feedback"))
    return _merge(data, file_data), file_data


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
    import yaml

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
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


_SLOW_KEYS = (
    ("name",),
    ("system",),
    ("plant_system",),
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
        import yaml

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
            schema = _unwrap_optional(types_[part])
            node = getattr(node, part, None)
            if node is None or not dataclasses.is_dataclass(node):
                return False
        types_ = _field_types(schema)
        if types_ is None or path[-1] not in types_:
            return False
        return _replaced_whole(types_[path[-1]])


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
