"""Region-of-attraction maps: closed loops from a grid of initial states on
a 2-D slice of the state space (`ofnmpc roa`; `reproduce` uses a
symmetric map).

The slice: two states (default: the first state of the blocks z1 and x1,
for the manipulator (z1, x1) = (link angle, rotor angle)), each over
[lo, hi] (default: its state bound ±x_max, the whole box) at n points, the
other states zero. Each point is one case of the study engine
(`sweep.run_cases`: resumable, serial, processes or a Dask cluster), run
without the state-feedback twin. Per point: converged (the run completed
and ‖X(T)‖₂ < the ball radius), the time to enter the ball, the
closed-loop cost, and whether the hard problem is feasible at t = 0.

Output feedback needs a rule for the initial estimate; `estimate`:
- "offset" (default): X̂(0) = X(0) + the base scenario's initial
  estimation error, (ẑ, x̂)(0) − X(0) of the scenario (Table 4.1:
  (0.4, 0, 0.4, 0)), and its σ̂(0): every point starts with the same error
  as the scenario's own run;
- "measured": x̂1(0) = y(0) (the measured output), every other estimate 0.
"""

import dataclasses
import math
import time
import typing
from pathlib import Path

import numpy as np

from .. import validation as V
from ..control.ocp import symmetric_state_bound
from ..systems.scenario import load_scenario
from .analysis import channels, state_columns
from .study import run_study
from .sweep import CasePlan, write_table

ESTIMATE_RULES = ("offset", "measured")
METRICS = ("converged", "ball_entry_time_s", "cost", "hard_feasible_at_0")


def default_axes(scenario) -> tuple[str, str]:
    names = state_columns(scenario)
    m = channels(scenario)
    return names[0], names[2 * m]


def roa_cases(
    base,
    fixed,
    axes=None,
    n: int = 21,
    lo=None,
    hi=None,
    loop: str = "state",
    estimate: str = "offset",
):
    """(cases, (name1, name2), (grid1, grid2)) of the map, the cases a lazy
    `CasePlan`; every case is validated here, none kept (ValueError naming
    the problem)."""
    o = "roa"
    V.choice(o, "loop", loop, ("state", "output"))
    V.choice(o, "estimate", estimate, ESTIMATE_RULES)
    n = V.integer(o, "n", n, 2, 201)
    sc = load_scenario(base, fixed)
    names = state_columns(sc)
    axes = tuple(axes) if axes else default_axes(sc)
    if len(axes) != 2 or axes[0] == axes[1] or not all(a in names for a in axes):
        raise ValueError(
            f"roa.axes = {V.show(list(axes))}: must be two different states of "
            f"{sc.plant.label} ({', '.join(names)})"
        )
    idx = [names.index(a) for a in axes]
    if loop == "output" and sc.observer is None:
        raise ValueError(
            f"roa.loop = 'output': scenario {sc.name!r} has no observer (use a "
            "scenario with one, e.g. output_feedback)"
        )
    x_lo, x_hi = sc.controller.state_bounds(len(names))
    x_max = symmetric_state_bound(x_lo, x_hi)
    grids = []
    for i in idx:
        bound = float(x_max[i]) if x_max is not None and x_max[i] < 1e6 else 1.0
        a = -bound if lo is None else float(V.number(o, "lo", lo, -1e6, 1e6))
        b = bound if hi is None else float(V.number(o, "hi", hi, -1e6, 1e6))
        if not a < b:
            raise ValueError(f"roa.range = {a:g}:{b:g}: must have lo < hi")
        grids.append(np.round(np.linspace(a, b, n), 12))
    extra = ["observer=null"] if loop == "state" else []
    m = channels(sc)
    nx = len(names)

    def points():
        for v1 in grids[0]:
            for v2 in grids[1]:
                X0 = np.zeros(nx)
                X0[idx[0]], X0[idx[1]] = v1, v2
                ov = [f"X0={_list(X0)}"]
                if loop == "output":
                    guess = _estimate(sc, X0, m, estimate)
                    ov.append(f"observer.initial_estimate={_list(guess)}")
                yield {axes[0]: float(v1), axes[1]: float(v2)}, ov

    cases = CasePlan(base, [*fixed, *extra], points, n * n)
    cases.check()
    return cases, axes, grids


def _list(v) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def _estimate(sc, X0, m, rule):
    nx = len(X0)
    w0 = np.asarray(sc.observer.initial_state(nx // m - 2, m), float)
    if rule == "offset":
        w = w0.copy()
        w[:nx] = X0 + (w0[:nx] - np.asarray(sc.X0, float))
        return w
    w = np.zeros_like(w0)
    w[2 * m : 3 * m] = X0[2 * m : 3 * m]  # x̂1(0) = y(0)
    return w


@dataclasses.dataclass
class RoaStudy:
    """One loop's region-of-attraction map (the `study.Study` of `ofnmpc
    roa`, once per loop): closed loops from a grid of initial states over
    a 2-D slice of the state (`roa_cases`)."""

    base: typing.Any
    """The scenario: a built-in name or a YAML file."""
    fixed: tuple = ()
    """The ``key=value`` overrides of every case."""
    loop: str = "state"
    """'state' or 'output' feedback."""
    axes: typing.Any = None
    """The two states of the slice, by name; None: the scenario's default."""
    n: int = 21
    """Points per axis."""
    lo: typing.Any = None
    """The lower end of both axes; None: each state's bound."""
    hi: typing.Any = None
    """The upper end; None: each state's bound."""
    estimate: str = "offset"
    """The output-feedback loop's initial estimate (`ESTIMATE_RULES`)."""
    ball_radius: float = 0.05
    """Convergence: ‖X(T)‖₂ below this radius."""
    twin: bool = False
    """A map runs no state-feedback twins."""
    planned: typing.Any = None
    """``roa_cases(...)`` of these settings, when made already (plan reuses
    it)."""

    def plan(self) -> CasePlan:
        """The grid's cases (`roa_cases`, made once).

        Returns
        -------
        CasePlan
            The cases.
        """
        if self.planned is None:
            self.planned = roa_cases(
                self.base,
                list(self.fixed),
                self.axes,
                self.n,
                self.lo,
                self.hi,
                self.loop,
                self.estimate,
            )
        return self.planned[0]

    def tabulate(self, rows, folder) -> dict:
        """roa.csv.

        Parameters
        ----------
        rows : list of dict
            One per initial state.
        folder : pathlib.Path
            Where it goes.

        Returns
        -------
        dict
            {'rows', 'axes' (the slice's states), 'verdict' (`describe`)}.
        """
        ax = self.planned[1]
        write_table(folder / "roa.csv", rows)
        return {"rows": rows, "axes": ax, "verdict": describe(rows, ax)}

    def figures(self, rows, folder) -> None:
        """A map per metric over the slice.

        Parameters
        ----------
        rows : list of dict
            The table's rows.
        folder : pathlib.Path
            Where they go (<metric>.png).
        """
        from .plots import label, roa_map

        ax = self.planned[1]
        for metric in METRICS:
            roa_map(
                folder / f"{metric}.png",
                rows,
                ax[0],
                ax[1],
                metric,
                f"{label(metric)} ({self.loop} feedback)",
            )


def run_roa(
    base,
    fixed,
    out,
    axes=None,
    n: int = 21,
    lo=None,
    hi=None,
    loops=("state", "output"),
    estimate: str = "offset",
    engine=None,
    ball_radius: float = 0.05,
    progress=None,
    stage=None,
    planned=None,
) -> dict:
    """Region-of-attraction maps on a grid of initial states.

    Writes roa.csv and a heat map per metric in <stage>/<loop>/, and keeps
    the cases under out/runs/<loop>/cases/ (resumable).

    Parameters
    ----------
    base : str or pathlib.Path
        The scenario: a built-in name or a YAML file.
    fixed : list of str
        The ``key=value`` overrides of every case.
    out : str or pathlib.Path
        The study's folder.
    axes, n, lo, hi, loops, estimate
        The grid: the two states of the slice, by name (None: the first
        entry of each of the first two blocks); n points per axis over
        [lo, hi] (None: each state's bound); the loops mapped, one map each
        ('state' and/or 'output'); the output-feedback loop's initial
        estimate ('offset': the scenario's offset from X(0), or 'measured').
    engine : Engine or None
        Where the cases run and their time limit; None: ``Engine()``.
    progress : callable or None
        ``progress(loop)``: the loop's ``progress(done, total, case)``
        callback, called as its cases finish.
    ball_radius : float
        The radius r of the ball ‖X‖₂ ≤ r whose entry the metrics time.
    stage : str or pathlib.Path or None
        Where the tables and figures go; None: `out`.
    planned : dict or None
        {loop: ``roa_cases(...)``}, already made (and so validated) by the
        caller.

    Returns
    -------
    dict
        {loop: {'rows', 'axes', 'verdict', 'wall_s'}}.
    """
    out = Path(out)
    dest = Path(stage) if stage is not None else out
    result = {}
    for loop in loops:
        t0 = time.perf_counter()
        study = RoaStudy(
            base,
            tuple(fixed),
            loop,
            axes,
            n,
            lo,
            hi,
            estimate,
            ball_radius=ball_radius,
            planned=(planned or {}).get(loop),
        )
        bar = progress(loop) if progress else None
        result[loop] = run_study(study, out / "runs" / loop, engine, bar, dest / loop)
        result[loop]["wall_s"] = time.perf_counter() - t0
    return result


def _num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _true(v) -> bool:
    return v is True or str(v).lower() in ("true", "1", "1.0")


def describe(rows, axes) -> dict:
    """Where the loop converges, fails or slows on the map: counts, the
    failing points nearest the origin, how many mirrored pairs (X, −X)
    agree (the models are odd: a state-feedback map must be symmetric, an
    output-feedback one with the offset rule need not be), and where the
    entry time is longest."""
    a, b = axes
    pts = [(float(r[a]), float(r[b])) for r in rows]
    conv = [_true(r.get("converged")) for r in rows]
    feas = [_true(r.get("hard_feasible_at_0")) for r in rows]
    entry = np.array([_num(r.get("ball_entry_time_s")) for r in rows])
    fails = [p for p, c in zip(pts, conv) if not c]
    index = {p: c for p, c in zip(pts, conv)}
    mirrored = [(p, (-p[0], -p[1])) for p in pts if (-p[0], -p[1]) in index]
    sym = sum(index[p] == index[q] for p, q in mirrored)
    out = {
        "points": len(rows),
        "converged": int(sum(conv)),
        "hard_feasible_at_0": int(sum(feas)),
        "symmetric_pairs": f"{sym}/{len(mirrored)}",
        "nearest_failure": None,
        "failure_box": None,
        "slowest": None,
        "median_entry_s": float(np.nanmedian(entry))
        if np.isfinite(entry).any()
        else None,
    }
    out["failures"] = fails
    if fails:
        d = [math.hypot(*p) for p in fails]
        out["nearest_failure"] = {"point": fails[int(np.argmin(d))], "radius": min(d)}
        fa = np.array(fails)
        out["failure_box"] = {
            a: [float(fa[:, 0].min()), float(fa[:, 0].max())],
            b: [float(fa[:, 1].min()), float(fa[:, 1].max())],
        }
    if np.isfinite(entry).any():
        k = int(np.nanargmax(entry))
        out["slowest"] = {"point": pts[k], "entry_s": float(entry[k])}
    return out


def sentence(verdict, axes, loop) -> str:
    """The verdict in words, its numbers from `describe`."""
    a, b = axes
    v = verdict
    text = (
        f"{loop} feedback: {v['converged']}/{v['points']} initial states converge "
        f"(run completed and ‖X(T)‖ < the ball); the hard problem is feasible at "
        f"t = 0 for {v['hard_feasible_at_0']}/{v['points']}; "
        f"{v['symmetric_pairs']} mirrored pairs (X, −X) agree (both converge, "
        "or both do not)"
    )
    if v["nearest_failure"] is None:
        text += "; the loop fails nowhere on the map"
    else:
        p, r = v["nearest_failure"]["point"], v["nearest_failure"]["radius"]
        box = v["failure_box"]
        text += (
            f"; it does not converge within the run at {v['points'] - v['converged']}"
            " points, the nearest to "
            f"the origin at ({a}, {b}) = ({p[0]:.3g}, {p[1]:.3g}) (radius {r:.3g}), "
            f"all within {a} ∈ [{box[a][0]:.3g}, {box[a][1]:.3g}], "
            f"{b} ∈ [{box[b][0]:.3g}, {box[b][1]:.3g}]"
        )
        if len(v.get("failures", ())) <= 8:
            pts = ", ".join(f"({x:.3g}, {y:.3g})" for x, y in v["failures"])
            text += f" (at {pts})"
    if v["slowest"] is not None:
        p = v["slowest"]["point"]
        text += (
            f"; the ball is entered after {v['median_entry_s']:.3g} s at the median "
            f"and {v['slowest']['entry_s']:.3g} s at the slowest point "
            f"({p[0]:.3g}, {p[1]:.3g})"
        )
    return text + "."
