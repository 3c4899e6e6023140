"""Monte Carlo over noise, disturbance, model mismatch and initial states.

Case i draws, from a generator seeded with `seed` (so the whole study is
reproducible and resumable):
- the parameters of the controller's and observer's model (the manipulator's
  J_l, J_r, Mgl, k; the arm's; a user system's `parameters`) each scaled by
  a factor uniform in [1 − mismatch, 1 + mismatch] (the plant keeps the
  scenario's values);
- a constant disturbance torque uniform in [−disturbance, disturbance];
- X(0) with z1(0), x1(0) (the first entries of the blocks z1 and x1)
  shifted by uniform [−x0_spread, x0_spread];
- measurement noise of std noise_std with noise seed seed + i.
"""

import dataclasses
import math
import typing
from pathlib import Path

import numpy as np

from .. import validation as V
from ..systems.plants import flow_yaml
from ..systems.scenario import load_scenario
from .analysis import write_json
from .study import run_study
from .sweep import CasePlan, write_table

METRICS = (
    "settling_time_s",
    "cost",
    "max_abs_u",
    "max_state_violation",
    "final_state_norm",
)


def _check_study(fixed, n, seed, noise_std, disturbance, mismatch, x0_spread):
    """The study's arguments checked, and no fixed override of a varied field
    (ValueError naming the problem)."""
    V.integer("montecarlo", "n", n, 1, 1_000_000)
    # each case's noise seed is seed + i, i < n ≤ 10⁶
    V.integer("montecarlo", "seed", seed, 0, V.MAX_SEED - 1_000_000)
    V.number("montecarlo", "noise_std", noise_std, 0.0, V.MAX_NOISE_STD)
    V.number("montecarlo", "disturbance", disturbance, 0.0, V.MAX_MAGNITUDE)
    V.number("montecarlo", "mismatch", mismatch, 0.0, 1.0, hi_open=True)
    V.number("montecarlo", "x0_spread", x0_spread, 0.0, 10.0)
    if not (mismatch > 0 or disturbance > 0 or noise_std > 0 or x0_spread > 0):
        raise ValueError(
            "montecarlo: nothing varies (every case would be the same run); give "
            "--mismatch, --disturbance, --noise-std or --x0-spread"
        )
    # The study varies only what it is asked to; a fixed --set of a varied
    # field is refused (never silently replaced).
    varied = []
    if mismatch > 0:
        varied.append(("model", "--mismatch"))
    if disturbance > 0:
        varied.append(("uncertainty.disturbance_offset", "--disturbance"))
    if noise_std > 0:
        varied += [
            ("uncertainty.noise_std", "--noise-std"),
            ("uncertainty.noise_seed", "--noise-std"),
        ]
    for item in fixed:
        key = str(item).split("=", 1)[0].strip()
        for field, option in varied:
            if key == field or key.startswith(field + "."):
                raise ValueError(
                    f"--set {key}: montecarlo {option} varies {field}; drop one of them"
                )


def make_cases(
    base, fixed, n, seed=0, noise_std=0.0, disturbance=0.0, mismatch=0.0, x0_spread=0.0
) -> CasePlan:
    """The study's cases, drawn with `seed`, as a lazy `CasePlan` (the same
    draws at every iteration); the arguments as `run_montecarlo`'s, checked
    here (ValueError naming the problem)."""
    _check_study(fixed, n, seed, noise_std, disturbance, mismatch, x0_spread)
    sc = load_scenario(base, fixed)
    nominal = sc.nominal  # the user's model (model.k=... honoured), scaled
    params = nominal.parameters_to_scale()
    if mismatch > 0 and not params:
        raise ValueError(
            f"montecarlo --mismatch: scales the model's parameters; "
            f"{nominal.label} has none (give its function keyword arguments "
            "as `parameters:` of its !UserSystem)"
        )
    names = list(params)
    x0_base = [float(v) for v in sc.X0]
    # z1(0) and x1(0): the first entries of the blocks z1 and x1 (X[2m] is
    # x1's first where the states are ordered (z1, z2, x1, ...))
    shifted = [i for i in (0, 2 * sc.system_model().m) if i < len(x0_base)]

    def points():
        rng = np.random.default_rng(seed)  # the same draws at every call
        for i in range(n):
            yield _draw(i, rng)

    def _draw(i, rng):
        f = [float(v) for v in rng.uniform(1 - mismatch, 1 + mismatch, size=len(names))]
        d = float(rng.uniform(-disturbance, disturbance))
        dx = [float(v) for v in rng.uniform(-x0_spread, x0_spread, size=2)]
        X0 = list(x0_base)
        for j, shift in zip(shifted, dx):
            X0[j] += shift
        values = {
            "case": i,
            **{name: params[name] * fi for name, fi in zip(names, f)},
            # the drawn torque, or the scenario's own when none is drawn
            "disturbance": d if disturbance > 0 else sc.uncertainty.disturbance_offset,
            "z1_0": X0[shifted[0]],
            "x1_0": X0[shifted[-1]],
        }
        overrides = []
        if mismatch > 0:
            model = nominal.scaled(dict(zip(names, f)))
            overrides.append(f"model={flow_yaml(model)}")
        if disturbance > 0:
            overrides.append(f"uncertainty.disturbance_offset={d!r}")
        if x0_spread > 0:
            overrides.append("X0=[" + ", ".join(repr(v) for v in X0) + "]")
        if noise_std > 0:
            overrides += [
                f"uncertainty.noise_std={noise_std!r}",
                f"uncertainty.noise_seed={seed + i}",
            ]
        return values, overrides

    return CasePlan(base, fixed, points, n)


def _statistics(rows):
    """(each metric's median, p5, p95, max and finite count; the counts of
    cases in error, not converged, with solver failures and constraint
    violations)."""
    stats = {}
    for m in METRICS:
        v = np.array([float(r[m]) if r.get(m) is not None else np.nan for r in rows])
        fin = v[np.isfinite(v)]
        stats[m] = dict(
            median=float(np.median(fin)) if fin.size else math.nan,
            p5=float(np.percentile(fin, 5)) if fin.size else math.nan,
            p95=float(np.percentile(fin, 95)) if fin.size else math.nan,
            max=float(fin.max()) if fin.size else math.nan,
            finite=int(fin.size),
        )
    counts = dict(
        cases=len(rows),
        errors=sum(r["status"] != "ok" for r in rows),
        not_converged=sum(not r.get("converged") for r in rows),
        with_solver_failures=sum((r.get("solve_failures") or 0) > 0 for r in rows),
        solver_failures=int(sum(r.get("solve_failures") or 0 for r in rows)),
        constraint_violations=sum(
            (r.get("max_state_violation") or 0) > 1e-6 for r in rows
        ),
    )
    return stats, counts


@dataclasses.dataclass(frozen=True)
class MonteCarloDraws:
    """What a Monte Carlo study draws, and how many times (`make_cases`)."""

    n: int
    """The number of cases."""
    seed: int = 0
    """The seed the cases are drawn with."""
    noise_std: float = 0.0
    """The measurement noise's σ (every case, its own noise seed)."""
    disturbance: float = 0.0
    """A constant torque drawn in ±disturbance."""
    mismatch: float = 0.0
    """The model's parameters drawn in ±mismatch (relative)."""
    x0_spread: float = 0.0
    """X(0) shifted by up to ±x0_spread per drawn entry."""


@dataclasses.dataclass(frozen=True)
class MonteCarloStudy:
    """Seeded random cases (the `study.Study` of `ofnmpc montecarlo`)."""

    base: typing.Any
    """The scenario: a built-in name or a YAML file."""
    fixed: tuple
    """The ``key=value`` overrides of every case."""
    draws: MonteCarloDraws
    """What is drawn."""
    ball_radius: float = 0.05
    """The radius of the ball ‖X‖₂ ≤ r whose entry the metrics time."""
    twin: bool = True
    """Also run each output-feedback case's state-feedback twin."""

    def plan(self) -> CasePlan:
        """The drawn cases (`make_cases`).

        Returns
        -------
        CasePlan
            The cases, the same draws at every iteration.
        """
        return make_cases(self.base, list(self.fixed), **dataclasses.asdict(self.draws))

    def tabulate(self, rows, folder) -> dict:
        """montecarlo.csv and montecarlo.json.

        Parameters
        ----------
        rows : list of dict
            One per case.
        folder : pathlib.Path
            Where they go.

        Returns
        -------
        dict
            What montecarlo.json holds (settings, stats, counts).
        """
        write_table(folder / "montecarlo.csv", rows)
        stats, counts = _statistics(rows)
        settings = dict(
            base=str(self.base),
            fixed=list(self.fixed),
            **dataclasses.asdict(self.draws),
        )
        summary = dict(settings=settings, stats=stats, counts=counts)
        write_json(folder / "montecarlo.json", summary)
        return summary

    def figures(self, rows, folder) -> None:
        """distributions.png: a histogram per metric.

        Parameters
        ----------
        rows : list of dict
            The table's rows.
        folder : pathlib.Path
            Where it goes.
        """
        from .plots import histograms

        histograms(folder / "distributions.png", rows, METRICS)


def run_montecarlo(
    base,
    fixed,
    out,
    n,
    seed=0,
    noise_std=0.0,
    disturbance=0.0,
    mismatch=0.0,
    x0_spread=0.0,
    engine=None,
    progress=None,
    stage=None,
    cases=None,
) -> dict:
    """Runs a Monte Carlo study of random uncertainties.

    The cases are kept under out/cases (resumable); the tables and figures
    are written to `stage`.

    Parameters
    ----------
    base : str or pathlib.Path
        The scenario: a built-in name or a YAML file.
    fixed : list of str
        The ``key=value`` overrides of every case.
    out : str or pathlib.Path
        The study's folder.
    n, seed : int
        The number of cases, and the seed they are drawn with.
    noise_std, disturbance, mismatch, x0_spread : float
        The measurement noise's σ; a constant torque drawn in ±disturbance;
        the plant's parameters drawn in ±mismatch (relative); X(0) shifted by
        up to ±x0_spread per entry.
    engine : Engine or None
        Where the cases run and their time limit; None: ``Engine()``.
    progress : callable or None
        ``progress(done, total, case)``, called as cases finish.
    stage : str or pathlib.Path or None
        Where the tables and figures go; None: `out`.
    cases : CasePlan or None
        ``make_cases(...)`` of these arguments, when the caller has it.

    Returns
    -------
    dict
        What montecarlo.json holds: 'settings' (these arguments), 'stats'
        (each metric's statistics over the cases) and 'counts' (the cases;
        those in error, not converged, with solver failures, with
        constraint violations; the solver failures in all).
    """
    out = Path(out)
    draws = MonteCarloDraws(n, seed, noise_std, disturbance, mismatch, x0_spread)
    study = MonteCarloStudy(base, tuple(fixed), draws)
    return run_study(study, out, engine, progress, stage, cases)
