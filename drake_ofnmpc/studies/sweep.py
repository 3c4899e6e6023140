"""Parameter sweeps: grids of scenario overrides, run on an engine
(`engine.py`: serial, a process pool, or a Dask cluster).

A sweep's cases are a grid's product (`expand`, a lazy `CasePlan`); how
they are keyed, stored, run and resumed is `cases.py`'s. When the grid
varies `controller.delta` and not `controller.N`, N = round(Tp/δ) is set
with it (one input interval per sample, as in the thesis).
"""

import contextlib
import csv
import dataclasses
import itertools
import json
import math
import os
import typing
from pathlib import Path

from .. import validation as V
from ..systems.plants import plant_shorthand, sets_plant
from ..systems.scenario import (
    ScenarioResolver,
    parse_value,
    sets_key,
)
from .cases import case_entry
from .engine import Engine
from .study import run_study


def _split_top_level(text: str) -> list[str]:
    """Splits on commas outside brackets/braces/quotes: 'a,[1,2],b' ->
    ['a', '[1,2]', 'b']."""
    parts, depth, quote, cur = [], 0, None, []
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    if depth != 0 or quote:
        raise ValueError(f"--grid value {V.show(text)}: unbalanced brackets or quotes")
    return parts


def parse_grid(items) -> dict[str, list]:
    """['observer.e=0.005,0.01', 'observer.alpha=[15,6],[10,6]', ...] ->
    {'observer.e': [0.005, 0.01], 'observer.alpha': [[15, 6], [10, 6]]}.
    Values are YAML (1e-2 is read as the number it spells); commas inside
    brackets belong to the value. A repeated key is an error."""
    grid = {}
    for item in items:
        if not isinstance(item, str) or "=" not in item:
            raise ValueError(f"--grid {V.show(item)}: must be key=v1,v2,...")
        key, vals = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ValueError(f"--grid {V.show(item)}: empty key")
        if key in grid:
            raise ValueError(
                f"--grid {key}: given twice (give all values in one --grid)"
            )
        values = [
            parse_value(v.strip(), f"--grid {V.show(item)}")
            for v in _split_top_level(vals)
            if v.strip()
        ]
        if not values:
            raise ValueError(f"--grid {V.show(item)}: no values")
        grid[key] = values
    return grid


def _override_text(value) -> str:
    """A grid value as override text that parses back to the same value."""
    return json.dumps(value) if isinstance(value, (list, dict, str)) else repr(value)


class CasePlan:
    """A study's cases, made one at a time as they are iterated.

    Nothing per case is kept: a case (a `case_entry`) is resolved when it is
    reached, by a `ScenarioResolver` of the base and the fixed overrides, so
    the memory of a plan does not grow with its size (docs/limits.md).
    Supports ``len``, iteration in order and indexing. `expand` makes the
    plan of a grid; Monte Carlo draws and ROA grids are plans too.

    Parameters
    ----------
    base : str or pathlib.Path
        The scenario: a built-in name or a YAML file.
    fixed : list of str
        The ``key=value`` overrides of every case.
    points : callable
        ``points()`` -> an iterator of (values, overrides): each case's
        values (its table columns) and its own overrides, applied after
        `fixed`; the same sequence at every call.
    size : int
        The number of points.
    """

    def __init__(self, base, fixed, points, size: int):
        self.base, self.fixed = base, list(fixed)
        self._points = points
        self._size = int(size)
        self._resolve = ScenarioResolver(base, self.fixed)
        self._checked = False  # every case checked already

    @property
    def scenario(self):
        """The base with the fixed overrides: what every case starts from."""
        return self._resolve.base

    def __len__(self) -> int:
        return self._size

    def __iter__(self):
        for values, extra in self._points():
            yield self._entry(values, extra)

    def __getitem__(self, i: int) -> dict:
        """The i-th case."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"case {i} of {n}")
        values, extra = next(itertools.islice(self._points(), i % n, None))
        return self._entry(values, extra)

    def _entry(self, values: dict, extra: list) -> dict:
        scenario = self._resolve(extra)  # raises ValueError naming the problem
        return case_entry(values, self.fixed + list(extra), scenario)

    def systems(self) -> set:
        """The user systems the cases load.

        Returns
        -------
        set of str
            The 'module:function' specs of the base's, and of every case
            that sets its `plant` or `model`.
        """
        out = set(self.scenario.user_systems())
        for _, extra in self._points():
            for item in extra:
                if not sets_plant(item):
                    continue
                key, _, text = str(item).partition("=")
                if "." in key:  # a field of one: the case's own scenario says
                    out |= set(self._resolve(extra).user_systems())
                    continue
                value = plant_shorthand(parse_value(text, f"override {item!r}"))
                if isinstance(value, dict) and value.get("_tag") == "!UserSystem":
                    out.add(f"{value.get('module')}:{value.get('function')}")
        return out

    def check(self, progress=None) -> None:
        """Resolves and validates every case, keeping none of them.

        Parameters
        ----------
        progress : callable or None
            ``progress(done, total, None)``, called as cases are checked.

        Raises
        ------
        ValueError
            The first case refused.
        """
        total = len(self)
        if not self._checked:
            for done, (_, extra) in enumerate(self._points(), 1):
                self._resolve(extra)
                if progress:
                    progress(done, total, None)
            self._checked = True
        elif progress:
            progress(total, total, None)


def expand(
    base: str, fixed: list[str], grid: dict[str, list], progress=None
) -> CasePlan:
    """The cases of a grid, as a `CasePlan` made lazily.

    Every value of each key is checked here (with the other keys at their
    first values); the full product is checked as it is run (`run_cases`
    resolves every case before the first one runs) or by `CasePlan.check`.
    When the grid varies `controller.delta` and not `controller.N` (nor do
    the fixed overrides), each case gets N = round(Tp/δ) (Tp kept, one
    input interval per sample: `scenario.delta_rule`).

    Parameters
    ----------
    base : str or pathlib.Path
        The scenario: a built-in name or a YAML file.
    fixed : list of str
        The ``key=value`` overrides of every case.
    grid : dict
        {key: [values]}; the cases are their product, the last key varying
        fastest.
    progress : callable or None
        ``progress(done, total, None)``, called as the values are checked.

    Returns
    -------
    CasePlan
        The cases, in grid order.

    Raises
    ------
    ValueError
        A value refused, named.
    """
    keys = list(grid)
    grid = {k: list(grid[k]) for k in keys}
    set_n = (
        "controller.delta" in keys
        and "controller.N" not in keys
        and not sets_key(fixed, "controller.N")
    )

    def overrides(values: dict) -> list:
        out = [f"{k}={_override_text(v)}" for k, v in values.items()]
        if set_n:  # Tp of the base with the fixed overrides, resolved once
            delta = V.positive(
                "", "--grid controller.delta", values["controller.delta"]
            )
            tp = plan.scenario.controller.Tp
            out.append(f"controller.N={max(1, round(tp / delta))}")
        return out

    def points():
        for combo in itertools.product(*(grid[k] for k in keys)):
            values = dict(zip(keys, combo))
            yield values, overrides(values)

    plan = CasePlan(base, fixed, points, math.prod(len(grid[k]) for k in keys))
    if len(plan) == 0:
        return plan
    first = {k: grid[k][0] for k in keys}
    checks = [first] + [{**first, k: v} for k in keys for v in grid[k][1:]]
    for done, values in enumerate(checks, 1):
        plan._resolve(overrides(values))
        if progress:
            progress(done, len(checks), None)
    plan._checked = len(checks) == len(plan)  # one key varies: all checked
    return plan


@dataclasses.dataclass(frozen=True)
class SweepStudy:
    """A grid of overrides (the `study.Study` of `ofnmpc sweep`): every
    combination of the grid's values on top of the fixed overrides."""

    base: typing.Any
    """The scenario: a built-in name or a YAML file."""
    fixed: tuple = ()
    """The ``key=value`` overrides of every case."""
    grid: dict = dataclasses.field(default_factory=dict)
    """{key: [values]}; the cases are their product."""
    ball_radius: float = 0.05
    """The radius of the ball ‖X‖₂ ≤ r whose entry the metrics time."""
    twin: bool = True
    """Also run each output-feedback case's state-feedback twin."""
    maps: bool = False
    """Draw a heat map per metric when the grid has two numeric keys."""

    MAP_METRICS = (
        "cost",
        "settling_time_s",
        "ball_entry_time_s",
        "max_state_err_vs_sf",
        "max_abs_u",
    )
    """The metrics `figures` maps."""

    def plan(self) -> "CasePlan":
        """The grid's cases (`expand`).

        Returns
        -------
        CasePlan
            The cases, made one at a time.
        """
        return expand(self.base, list(self.fixed), self.grid)

    def tabulate(self, rows, folder) -> list[dict]:
        """Writes sweep.csv.

        Parameters
        ----------
        rows : list of dict
            One per case: its grid values, status and metrics.
        folder : pathlib.Path
            Where it goes.

        Returns
        -------
        list of dict
            The rows.
        """
        write_table(Path(folder) / "sweep.csv", rows)
        return rows

    def figures(self, rows, folder) -> None:
        """A heat map per metric over the two keys, if `maps` and the grid
        has two numeric keys (else none).

        Parameters
        ----------
        rows : list of dict
            The table's rows.
        folder : pathlib.Path
            Where they go (<metric>.png).
        """
        keys = list(self.grid)
        numeric = all(
            isinstance(v, (int, float)) and not isinstance(v, bool)
            for k in keys
            for v in self.grid[k]
        )
        if not (self.maps and len(keys) == 2 and numeric):
            return
        from .plots import heatmap

        for metric in self.MAP_METRICS:
            if any(metric in r for r in rows):
                heatmap(Path(folder) / f"{metric}.png", rows, keys[0], keys[1], metric)


def run_sweep(
    base,
    fixed,
    grid,
    out,
    engine: Engine | None = None,
    ball_radius: float = 0.05,
    progress=None,
    cases=None,
    table_dir=None,
    maps: bool = False,
) -> list[dict]:
    """Runs every case of a grid not yet in out/cases.

    The table (grid values, then metrics) is also written to
    ``table_dir/sweep.csv``.

    Parameters
    ----------
    base : str or pathlib.Path
        The scenario: a built-in name or a YAML file.
    fixed : list of str
        The ``key=value`` overrides of every case.
    grid : dict
        {key: [values]}; the cases are their product.
    out : str or pathlib.Path
        The study's folder.
    engine : Engine or None
        Where the cases run and their time limit; None: ``Engine()``.
    ball_radius : float
        The radius r of the ball ‖X‖₂ ≤ r whose entry the metrics time.
    progress : callable or None
        ``progress(done, total, case)``, called as cases finish.
    cases : list or None
        ``expand(base, fixed, grid)``, when the caller has it.
    table_dir : str or pathlib.Path or None
        Where sweep.csv (and the maps) go; None: `out`.
    maps : bool
        Also draw a heat map per metric when the grid has two numeric keys
        (`SweepStudy.figures`).

    Returns
    -------
    list of dict
        The rows of the table.
    """
    study = SweepStudy(base, tuple(fixed), grid, ball_radius, maps=maps)
    return run_study(study, out, engine, progress, table_dir, cases)


def write_table(path, rows: list[dict]) -> None:
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    tmp = Path(str(path) + f".tmp-{os.getpid()}")
    try:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols)
            w.writeheader()
            for r in rows:
                w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def read_table(path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))
