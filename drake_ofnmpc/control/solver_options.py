"""Solver options checked against the solvers' own option lists, at load
time, so that a misspelt name or a value out of range is one error naming
the option instead of a run in which every sample fails.

- Ipopt: its option documentation (names, kinds, ranges and the values of
  string options), which Ipopt writes when asked
  (`print_options_documentation`), read once per process from a private
  temporary folder that is removed.
- Clarabel (the QPs of the SQP modes) and NLopt: a trial solve of a
  one-variable program with the options, which Drake refuses with the
  solver's own message when a name or a value is wrong.
"""

import functools
import html
import math
import re
import tempfile
from pathlib import Path

from .. import validation as V

_HIDDEN_IPOPT = {"sb": ("string", None, None, ("yes", "no"))}
"""Options Ipopt accepts but does not document."""


@functools.lru_cache(maxsize=1)
def ipopt_option_table() -> dict:
    """{name: (kind, lo, hi, values)}: kind 'real', 'integer' or 'string';
    lo/hi as (bound, strict) or None; values the allowed strings or None
    (any string)."""
    from pydrake.solvers import IpoptSolver, MathematicalProgram, SolverOptions

    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(1)
    prog.AddCost(x[0] * x[0])
    with tempfile.TemporaryDirectory(prefix="ofnmpc-ipopt-") as tmp:
        path = Path(tmp) / "options.txt"
        opts = SolverOptions()
        sid = IpoptSolver.id()
        for k, v in {
            "print_options_documentation": "yes",
            "print_options_mode": "doxygen",
            "print_advanced_options": "yes",
            "output_file": str(path),
            "file_print_level": 5,
            "print_level": 0,
            "sb": "yes",
        }.items():
            opts.SetOption(sid, k, v)
        IpoptSolver().Solve(prog, None, opts)
        text = path.read_text() if path.exists() else ""
    table = dict(_HIDDEN_IPOPT)
    for block in re.split(r"\\anchor OPT_", text)[1:]:
        m = re.search(r"<strong>([A-Za-z0-9_]+)</strong>", block)
        if not m:
            continue
        name, body = m.group(1), html.unescape(block).replace("\n", " ")
        kind = re.search(r"this (real|integer|string) option", body)
        kind = kind.group(1) if kind else "string"
        lo = hi = None
        r = re.search(r"valid range for this \w+ option is (.*?) and its default", body)
        if r:
            rng = r.group(1).replace("≤", "<=")
            a = re.match(rf"\s*(\S+)\s*(<=|<)\s*{name}\b", rng)
            b = re.search(rf"\b{name}\s*(<=|<)\s*(\S+)\s*$", rng)
            if a:
                lo = (_number(a.group(1)), a.group(2) == "<")
            if b:
                hi = (_number(b.group(2)), b.group(1) == "<")
        values = None
        if kind == "string" and "Possible values:" in body:
            listed = re.findall(r" - ([^:\s]+):", body.split("Possible values:")[1])
            values = tuple(v for v in listed if v != "*") if "*" not in listed else None
        table[name] = (kind, lo, hi, values)
    return table


def _number(text: str) -> float:
    text = text.replace("<sup>", "e").replace("</sup>", "").replace("10e", "1e")
    try:
        return float(text)
    except ValueError:
        return math.nan


def check_ipopt_options(owner: str, options: dict) -> None:
    """ValueError naming the first option Ipopt would not accept."""
    table = ipopt_option_table()
    if len(table) <= len(_HIDDEN_IPOPT):  # pragma: no cover - no documentation
        return
    for name, value in options.items():
        where = f"{owner}.solver_options.{name} = {V.show(value)}"
        if name not in table:
            close = [t for t in table if t.split("_")[0] == name.split("_")[0]][:5]
            hint = f" (close: {', '.join(close)})" if close else ""
            raise ValueError(f"{where}: Ipopt has no option {name!r}{hint}")
        kind, lo, hi, values = table[name]
        if kind == "string":
            if not isinstance(value, str):
                raise ValueError(f"{where}: must be a string")
            if values is not None and value not in values:
                raise ValueError(f"{where}: must be one of {', '.join(values)}")
            continue
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        if kind == "integer" and not (number and float(value).is_integer()):
            raise ValueError(f"{where}: must be an integer")
        if not number or not math.isfinite(value):
            raise ValueError(f"{where}: must be a finite number")
        if (lo and (value <= lo[0] if lo[1] else value < lo[0])) or (
            hi and (value >= hi[0] if hi[1] else value > hi[0])
        ):
            rng = f"{'(' if lo and lo[1] else '['}{f'{lo[0]:g}' if lo else '-inf'}, "
            rng += f"{f'{hi[0]:g}' if hi else 'inf'}{')' if hi and hi[1] else ']'}"
            raise ValueError(f"{where}: must be in {rng}")


def check_trial_solve(owner: str, solver: str, options: dict) -> None:
    """ValueError with the solver's message when Drake refuses the options
    in a solve of min x² s.t. x ≥ 1 (Clarabel, NLopt)."""
    from pydrake.solvers import (
        ClarabelSolver,
        MathematicalProgram,
        NloptSolver,
        SolverOptions,
    )

    cls = {"clarabel": ClarabelSolver, "nlopt": NloptSolver}[solver]
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(1)
    prog.AddQuadraticCost([[2.0]], [0.0], x)
    prog.AddLinearConstraint(x[0] >= 1.0)
    opts = SolverOptions()
    for k, v in options.items():
        opts.SetOption(cls.id(), k, v)
    try:
        cls().Solve(prog, [1.0], opts)
    except Exception as err:  # Drake's refusal, with the solver's words
        msg = str(err).splitlines()[0][:200]
        raise ValueError(
            f"{owner}.solver_options = {V.show(options)}: {solver} refuses them ({msg})"
        ) from None


def check_solver_options(owner: str, solver: str, options: dict) -> None:
    """The options of the solver a controller uses: Ipopt's against its
    documentation, the SQP's (Clarabel's) and NLopt's by a trial solve."""
    if not options:
        return
    if solver == "ipopt":
        check_ipopt_options(owner, options)
    else:
        check_trial_solve(owner, "clarabel" if solver == "sqp" else "nlopt", options)
