"""The package's layers (docs/architecture.md): every import inside the
package goes downward or within its own layer, and no module reads another
module's private attributes.

    base (validation, provenance, progress, browser, outdir, sources, exports)
    < models < estimation, control < systems < studies < commands, cli"""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "drake_ofnmpc"
LAYER = {
    "validation": 0,
    "provenance": 0,
    "progress": 0,
    "browser": 0,
    "outdir": 0,
    "sources": 0,
    "exports": 0,
    "models": 1,
    "estimation": 2,
    "control": 2,
    "systems": 3,
    "studies": 4,
    "cli": 5,
    "commands": 5,
    "__main__": 5,
    "__init__": 6,  # the public API gathers every layer
}


def _layer_of(parts):
    return LAYER[parts[0]]


def _imports(path):
    """(line, imported module as package-relative parts) of every import."""
    rel = path.relative_to(PKG).with_suffix("").parts
    pkg = rel[:-1]
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)]
                mod = [*base, *(node.module.split(".") if node.module else [])]
                if not node.module:  # `from .. import validation`
                    for alias in node.names:
                        yield node.lineno, [*mod, alias.name]
                    continue
                yield node.lineno, mod
            elif node.module and node.module.startswith("drake_ofnmpc"):
                yield node.lineno, node.module.split(".")[1:]


def test_imports_only_go_downward():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        parts = path.relative_to(PKG).with_suffix("").parts
        own = _layer_of(parts)
        for line, mod in _imports(path):
            if not mod or mod[0] not in LAYER:
                continue  # e.g. `from .. import __version__`
            if _layer_of(mod) > own:
                bad.append(f"{path.relative_to(PKG)}:{line} imports {'.'.join(mod)}")
    assert not bad, "imports up the layers:\n" + "\n".join(bad)


STDLIB_PUBLIC = {"_exit"}
"""Documented standard-library functions whose names start with '_'
(os._exit: end a process without running cleanup, as a forked or spawned
worker must)."""


def test_no_private_attributes_across_modules():
    """`obj._name` only on self/cls, or on objects of the module's own
    classes (checked by name: the attribute is defined in the same file)."""
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        text = path.read_text()
        tree = ast.parse(text)
        own = {
            n.attr
            for n in ast.walk(tree)
            if isinstance(n, ast.Attribute)
            and isinstance(n.value, ast.Name)
            and n.value.id in ("self", "cls")
        } | {
            n.name
            for n in ast.walk(tree)
            if isinstance(n, (ast.FunctionDef, ast.ClassDef))
        }
        for n in ast.walk(tree):
            if (
                isinstance(n, ast.Attribute)
                and n.attr.startswith("_")
                and not n.attr.startswith("__")
                and not (
                    isinstance(n.value, ast.Name) and n.value.id in ("self", "cls")
                )
                and n.attr not in own
                and n.attr not in STDLIB_PUBLIC
            ):
                bad.append(f"{path.relative_to(PKG)}:{n.lineno} .{n.attr}")
        for n in ast.walk(tree):
            if isinstance(n, ast.ImportFrom) and n.level:
                for alias in n.names:
                    if alias.name.startswith("_") and not alias.name.startswith("__"):
                        bad.append(
                            f"{path.relative_to(PKG)}:{n.lineno} imports {alias.name}"
                        )
    assert not bad, "private attributes read across modules:\n" + "\n".join(bad)


MAX_FUNCTION_LINES = 80
"""The longest a function may be, its docstring included (CONTRIBUTING.md)."""
MAX_CONSTRUCTOR_PARAMETERS = 8
"""The most parameters a constructor may take; more are grouped in config
objects (CONTRIBUTING.md)."""


def test_functions_are_short_and_constructors_take_few_parameters():
    long, wide = [], []
    for path in sorted(PKG.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            where = f"{path.relative_to(PKG)}:{node.lineno} {node.name}"
            lines = node.end_lineno - node.lineno + 1
            if lines > MAX_FUNCTION_LINES:
                long.append(f"{where}: {lines} lines")
            a = node.args
            count = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) - 1
            if node.name in ("__init__", "_construct") and count > (
                MAX_CONSTRUCTOR_PARAMETERS
            ):
                wide.append(f"{where}: {count} parameters")
    assert not long, "functions over 80 lines:\n" + "\n".join(long)
    assert not wide, "constructors over 8 parameters:\n" + "\n".join(wide)


def test_the_command_line_module_is_small():
    lines = len((PKG / "cli.py").read_text().splitlines())
    assert lines <= 400, f"cli.py has {lines} lines; the commands go in commands/"
