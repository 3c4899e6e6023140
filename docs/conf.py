"""Sphinx configuration of the drake_ofnmpc documentation site.

    pip install -e ".[docs]"
    sphinx-build -W -b html docs docs/_build

Warnings are errors with -W: a broken cross-reference, a Markdown link to a
missing page, a public name of the API without a docstring or with an
incomplete Parameters or Returns section (numpydoc's validation, and
`_undocumented` below) or a tutorial that fails to run stops the build.
The tutorials (docs/gallery/*.py) are executed by sphinx-gallery at every
build; their pages and figures are written to docs/tutorials/.
"""

import inspect
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
os.environ.setdefault("MPLBACKEND", "Agg")

import drake_ofnmpc  # noqa: E402

project = "drake_ofnmpc"
author = "the drake_ofnmpc developers"
copyright = "the drake_ofnmpc developers, BSD-3-Clause"
release = drake_ofnmpc.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = [
    "_build",
    "gallery",
    "sg_execution_times.rst",
    "benchmarks/*.md",
    "reproduce_time.md",
    "reproduce_full_time.md",
    "**/*.json",
]
templates_path = ["_templates"]

myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]  # theory.md and the generated report
# start their numbered sections below the page title as written

autosummary_generate = True
autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_typehints = "none"
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
numpydoc_validation_checks = {"PR01", "PR02", "RT01"}
"""numpydoc's own checks, warnings (so errors under -W) for every rendered
docstring: a parameter not in its Parameters section (PR01) or one there
that the signature does not have (PR02), no Returns section in a function
that returns (RT01). A missing docstring is `_undocumented`'s check:
numpydoc's GL08 cannot see the string under a dataclass field, which
Sphinx renders."""


def _generated_constructors() -> set:
    """Public classes whose constructor is generated, not written: their
    parameters are documented where the generator reads them. A dataclass
    documents each field by the string under it (Sphinx renders those as
    attributes; tests/test_api_docs.py requires one for every field); an
    enum, a typing.Protocol, a namedview and a Drake template system (whose signature is
    pydrake's ``*args``; its Parameters section is written) have no
    signature of their own to check against. A namedview's members are
    pydrake's own, and excluded with it."""
    import dataclasses
    import enum
    import importlib
    import typing

    from pydrake.common.containers import NamedViewBase

    names = set()
    mods = [drake_ofnmpc] + [
        importlib.import_module(f"drake_ofnmpc.{sp}")
        for sp in ("control", "estimation", "models", "systems", "studies")
    ]
    for mod in mods:
        for name in mod.__all__:
            obj = getattr(mod, name)
            if not inspect.isclass(obj):
                continue
            templated = "𝓣" in type(obj).__name__ or "𝓣" in obj.__name__
            if issubclass(obj, NamedViewBase):
                # its members too: pydrake's generated properties, whose
                # source numpydoc's validation cannot locate
                names.add(rf"\.{name}(\.|$)")
            elif (
                dataclasses.is_dataclass(obj)
                or issubclass(obj, enum.Enum)
                or typing.Protocol in obj.__mro__  # typing's generated __init__
            ):
                names.add(rf"\.{name}$")
            elif templated:
                names.add(rf"\.{name}$")
    return names


numpydoc_validation_exclude = {
    # Drake's accessor conventions, one line each as in Drake's own API
    r"\.get_(input|output)_port_\w+$",
    r"\.Clone$",
} | _generated_constructors()

html_theme = "furo"
html_title = f"drake_ofnmpc {release}"

sphinx_gallery_conf = {
    "examples_dirs": "gallery",
    "gallery_dirs": "tutorials",
    "filename_pattern": r"/tutorial_",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
}


def _undocumented(app, what, name, obj, options, lines):
    """Warn (an error under -W) for a public name rendered without a
    docstring, a dataclass's generated signature included (numpydoc's GL08
    takes that for a docstring)."""
    from sphinx.util import logging

    short = name.rsplit(".", 1)[-1]
    if short.startswith("_") or what in ("module", "attribute", "data", "property"):
        return
    generated = what == "class" and lines and lines[0].startswith(f"{short}(")
    if generated or not any(line.strip() for line in lines):
        logging.getLogger("drake_ofnmpc.docs").warning(
            f"{name}: public {what} without a docstring"
        )


def _plain_text(app, what, name, obj, options, lines):
    """The docstrings are plain text with mathematical notation: |x| is a
    norm, not an reST substitution."""
    for i, line in enumerate(lines):
        lines[i] = line.replace("|", "\\|")


def _framework(app, what, name, obj, skip, options):
    """Drake's own API on a system (LeafSystem's DoCalc… overrides, the
    scalar conversions of TemplateSystem) is documented by Drake."""
    import re

    if re.match(r"Do[A-Z]|ToScalarType|ToAutoDiffXd|ToSymbolic", name):
        return True
    return None


def setup(app):
    app.connect("autodoc-skip-member", _framework)
    app.connect("autodoc-process-docstring", _plain_text, priority=100)
    app.connect("autodoc-process-docstring", _undocumented, priority=200)
