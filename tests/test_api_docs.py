"""The API reference is complete: every public name — the top-level
package's `__all__` and each subpackage's — has a docstring that names
each of its parameters, and so has every public method of its classes
(a dataclass field may be described by the string under it, as Sphinx
reads it). The docstrings are numpydoc's: numpydoc's own validator, with
the checks and exclusions of docs/conf.py, finds every parameter in a
Parameters section and a Returns section wherever something is returned.
docs/api/ lists exactly these names, so the site documents what this test
counts."""

import ast
import dataclasses
import importlib
import inspect
import re
import textwrap
from pathlib import Path

import pytest

import drake_ofnmpc

ROOT = Path(__file__).resolve().parents[1]
SUBPACKAGES = ("control", "estimation", "models", "systems", "studies")


def _public():
    """(qualified name, object) of every public name of the API."""
    out = []
    for name in drake_ofnmpc.__all__:
        out.append((f"drake_ofnmpc.{name}", getattr(drake_ofnmpc, name)))
    for sp in SUBPACKAGES:
        mod = importlib.import_module(f"drake_ofnmpc.{sp}")
        for name in mod.__all__:
            out.append((f"drake_ofnmpc.{sp}.{name}", getattr(mod, name)))
    return out


def _field_docs(cls) -> set:
    """Fields of a class followed by a string literal (attribute docstrings)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0]
    except (OSError, TypeError):
        return set()
    out = set()
    for a, b in zip(tree.body, tree.body[1:]):
        if (
            isinstance(a, ast.AnnAssign)
            and isinstance(a.target, ast.Name)
            and isinstance(b, ast.Expr)
            and isinstance(b.value, ast.Constant)
            and isinstance(b.value.value, str)
            and b.value.value.strip()
        ):
            out.add(a.target.id)
    return out


def _undescribed(fn, doc, skip=()) -> list:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return []
    return [
        p
        for p, v in params.items()
        if p not in ("self", "cls")
        and v.kind not in (v.VAR_POSITIONAL, v.VAR_KEYWORD)
        and not p.startswith("_")
        and p not in skip
        and not re.search(rf"\b{re.escape(p)}\b", doc)
    ]


def framework(name: str) -> bool:
    """Drake's own API on a system: the overrides of LeafSystem (DoCalc…)
    and the scalar conversions TemplateSystem adds, documented by Drake."""
    return bool(re.match(r"Do[A-Z]|ToScalarType|ToAutoDiffXd|ToSymbolic", name))


def _problems(qual, obj) -> list:
    """What is missing from the documentation of one public name."""
    if not (inspect.isclass(obj) or inspect.isfunction(obj)):
        return []  # constants: tuples and dicts, described in docs/api/index.md
    doc = obj.__doc__ or ""
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj):
        if doc.startswith(f"{obj.__name__}("):  # the signature dataclass writes
            doc = ""
    doc = inspect.cleandoc(doc)
    if not doc.strip():
        return [f"{qual}: no docstring"]
    if inspect.isfunction(obj):
        return [f"{qual}: parameter {p}" for p in _undescribed(obj, doc)]
    out = []
    # a field is described where it is declared (a base class's fields in
    # the base's source)
    fields = set().union(*(_field_docs(c) for c in obj.__mro__ if c is not object))
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            if f.name not in fields and not re.search(rf"\b{f.name}\b", doc):
                out.append(f"{qual}: field {f.name}")
    for name, member in vars(obj).items():
        if isinstance(member, (staticmethod, classmethod)):
            member = member.__func__
        if not inspect.isfunction(member):
            continue
        if name == "__init__":
            if not dataclasses.is_dataclass(obj):
                text = doc + "\n" + (member.__doc__ or "")
                out += [f"{qual}: parameter {p}" for p in _undescribed(member, text)]
            continue
        if name.startswith("_") or framework(name):
            continue
        mdoc = inspect.getdoc(member) or ""
        if not mdoc.strip():
            out.append(f"{qual}.{name}: no docstring")
        else:
            out += [f"{qual}.{name}: parameter {p}" for p in _undescribed(member, mdoc)]
    return out


def test_every_public_name_is_documented_with_its_parameters():
    names = _public()
    assert len(names) >= 50, len(names)  # the count the site documents
    problems = [p for q, o in names for p in _problems(q, o)]
    assert not problems, f"{len(problems)} of {len(names)} names:\n" + "\n".join(
        problems
    )


def _conf():
    """docs/conf.py's namespace: the build's numpydoc checks and exclusions."""
    import runpy

    return runpy.run_path(str(ROOT / "docs" / "conf.py"))


def _members(qual, obj):
    """The public name and, for a class, its own public methods (Drake's
    framework overrides aside), as numpydoc names them."""
    yield qual, obj
    if inspect.isclass(obj):
        for name, member in vars(obj).items():
            if isinstance(member, (staticmethod, classmethod)):
                member = member.__func__
            if inspect.isfunction(member) and not (
                name.startswith("_") or framework(name)
            ):
                yield f"{qual}.{name}", member


def test_every_docstring_passes_numpydocs_validation():
    from numpydoc.validate import validate

    conf = _conf()
    checks = conf["numpydoc_validation_checks"]
    exclude = re.compile("|".join(conf["numpydoc_validation_exclude"]))
    assert {"PR01", "PR02", "RT01"} <= checks
    problems, validated = [], 0
    for qual, obj in _public():
        if not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        for name, _ in _members(qual, obj):
            if exclude.search(name):
                continue
            validated += 1
            errors = [f"{c}: {m}" for c, m in validate(name)["errors"] if c in checks]
            problems += [f"{name}: {e}" for e in errors]
    assert validated >= 110, validated  # 119 names and methods when written
    assert not problems, "\n".join(problems)


def test_the_exclusions_are_generated_constructors_and_drake_accessors():
    """Only classes whose signature is not theirs to document are excluded
    (every dataclass among them: their fields are checked above), plus
    Drake's port accessors and Clone."""
    import dataclasses

    exclude = re.compile("|".join(_conf()["numpydoc_validation_exclude"]))
    for qual, obj in _public():
        for name, member in _members(qual, obj):
            if not exclude.search(name):
                continue
            short = name.rsplit(".", 1)[-1]
            assert (
                re.match(r"get_(input|output)_port_\w+$|Clone$", short)
                or (inspect.isclass(member) and not _own_init(member))
                or "ManipulatorState" in name
            ), name
        if dataclasses.is_dataclass(obj):
            assert exclude.search(qual), qual


def _own_init(cls) -> bool:
    """The class's constructor is written in its own source (not generated
    by dataclasses, enum, typing.Protocol or a Drake template)."""
    import dataclasses
    import enum
    import typing

    if dataclasses.is_dataclass(cls) or issubclass(cls, enum.Enum):
        return False
    if typing.Protocol in cls.__mro__:
        return False
    if "𝓣" in cls.__name__:
        return False
    init = cls.__dict__.get("__init__")
    return inspect.isfunction(init)


@pytest.mark.parametrize("sp", SUBPACKAGES)
def test_the_api_pages_list_each_subpackage_exactly(sp):
    mod = importlib.import_module(f"drake_ofnmpc.{sp}")
    page = (ROOT / "docs" / "api" / f"{sp}.md").read_text()
    listed = re.findall(r"^   (\w+)$", page, re.M)
    assert sorted(listed) == sorted(mod.__all__)


def test_the_api_index_lists_the_top_level_names():
    page = (ROOT / "docs" / "api" / "index.md").read_text()
    listed = set(re.findall(r"^   (\w+)$", page, re.M))
    classes_and_functions = {
        n
        for n in drake_ofnmpc.__all__
        if inspect.isclass(getattr(drake_ofnmpc, n))
        or inspect.isfunction(getattr(drake_ofnmpc, n))
    }
    # FlexibleJointManipulator_ is Drake's template of the scalar types,
    # documented with FlexibleJointManipulator (its float instantiation)
    missing = classes_and_functions - listed - {"FlexibleJointManipulator_"}
    assert not missing, missing
