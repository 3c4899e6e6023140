"""Sphinx configuration of the drake_ofnmpc documentation site.

    pip install -e ".[docs]"
    sphinx-build -W -b html docs docs/_build

Warnings are errors with -W: a broken cross-reference, a Markdown link to a
missing page, a public name of the API without a docstring (the check in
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
numpydoc_validation_checks = set()
numpydoc_xref_param_type = False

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
    docstring, or a function whose docstring never names a parameter."""
    from sphinx.util import logging

    log = logging.getLogger("drake_ofnmpc.docs")
    short = name.rsplit(".", 1)[-1]
    if short.startswith("_") or what in ("module", "attribute", "data", "property"):
        return
    if not any(line.strip() for line in lines):
        log.warning(f"{name}: public {what} without a docstring")
        return
    if what in ("function", "method") and callable(obj):
        try:
            params = inspect.signature(obj).parameters
        except (TypeError, ValueError):
            return
        text = "\n".join(lines)
        for p, v in params.items():
            if p in ("self", "cls") or p.startswith("_"):
                continue
            if v.kind in (v.VAR_POSITIONAL, v.VAR_KEYWORD):
                continue
            if p not in text:
                log.warning(f"{name}: parameter {p!r} is not described")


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
