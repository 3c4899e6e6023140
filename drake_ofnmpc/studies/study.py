"""One shape for every study: what its cases are, how its results are
tabulated and drawn (the `Study` protocol), and `run_study`, which runs any
study's cases on an `Engine` (resumable: `cases.run_cases`) and then writes
its table and figures.

The studies of the package are `sweep.SweepStudy` (a grid of overrides),
`montecarlo.MonteCarloStudy` (seeded random draws) and `roa.RoaStudy` (a
grid of initial states, one loop); `run_sweep`, `run_montecarlo` and
`run_roa` are `run_study` of them. A study of your own is any object with
the same attributes and methods.
"""

import typing
from pathlib import Path

from .cases import run_cases
from .engine import Engine


class Study(typing.Protocol):
    """What `run_study` needs of a study."""

    base: typing.Any
    """The scenario every case starts from: a built-in name or a YAML file."""
    ball_radius: float
    """The radius of the ball ‖X‖₂ ≤ r whose entry the metrics time."""
    twin: bool
    """Also run each output-feedback case's state-feedback twin."""

    def plan(self):
        """The study's cases (a `sweep.CasePlan`, or an iterable of them)."""

    def tabulate(self, rows: list[dict], folder: Path):
        """Writes the study's table.

        Parameters
        ----------
        rows : list of dict
            One per case, in the plan's order: its values, status, metrics.
        folder : pathlib.Path
            Where the table goes.

        Returns
        -------
        object
            The study's result (what `run_study` returns).
        """

    def figures(self, rows: list[dict], folder: Path) -> None:
        """Writes the study's figures.

        Parameters
        ----------
        rows : list of dict
            As `tabulate` takes them.
        folder : pathlib.Path
            Where the figures go.
        """


def run_study(
    study: Study,
    out,
    engine: Engine | None = None,
    progress=None,
    stage=None,
    cases=None,
):
    """Runs a study's cases not yet finished, then its table and figures.

    Parameters
    ----------
    study : Study
        What to run.
    out : str or pathlib.Path
        The study's folder; its case records go to out/cases (resumable).
    engine : Engine or None
        Where the cases run and their time limit; None: ``Engine()``.
    progress : callable or None
        ``progress(done, total, case)``, called as cases finish.
    stage : str or pathlib.Path or None
        Where the table and figures go; None: `out`.
    cases : iterable or None
        ``study.plan()``, when the caller has it already (checked).

    Returns
    -------
    object
        What ``study.tabulate`` returns.
    """
    out = Path(out)
    dest = Path(stage) if stage is not None else out
    plan = study.plan() if cases is None else cases
    rows = run_cases(
        study.base, plan, out, engine, study.ball_radius, progress, study.twin
    )
    dest.mkdir(parents=True, exist_ok=True)
    result = study.tabulate(rows, dest)
    study.figures(rows, dest)
    return result
