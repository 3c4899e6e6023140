"""One closed-loop experiment and all the files it writes.

`run_experiment` simulates a scenario — for output feedback also the
state-feedback twin with the same Q, R, δ and true X(0) — and writes figures
(PNG), `trajectory.csv`, `trajectory.npz`, `summary.json` and the exact
`scenario.yaml` used, so that the run can be repeated.
"""

import dataclasses
from pathlib import Path

import numpy as np

from .analysis import error_vs_reference, summary, write_json, write_trajectory_csv
from .diagrams import ClosedLoopResult, simulate
from .plots import output_feedback_figures, state_feedback_figures
from .scenarios import Scenario, save_scenario


def run_experiment_result(scenario: Scenario, out, wall_limit: float = float("inf")):
    """Simulates `scenario`, writes its files to `out`; returns
    (result, summary dict). summary.json is written last."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = simulate(scenario, wall_limit=wall_limit)
    s = summary(result)
    ref = None
    if scenario.observer is None or not result.ok:
        # (a run that stopped early gets its own figures, without a twin)
        state_feedback_figures(result, out)
    else:
        twin = dataclasses.replace(
            scenario, name="state_feedback_reference", observer=None
        )
        ref = simulate(twin, wall_limit=wall_limit)
        if ref.ok:
            s.update(error_vs_reference(result, ref))
            output_feedback_figures(result, ref, out)
        else:
            s["status"] = f"state-feedback twin: {ref.status}"
            state_feedback_figures(result, out)
            ref = None
    write_trajectory_csv(out / "trajectory.csv", result, ref)
    write_npz(out / "trajectory.npz", result, ref)
    save_scenario(scenario, out / "scenario.yaml")
    write_json(out / "summary.json", s)
    return result, s


def run_experiment(scenario: Scenario, out, wall_limit: float = float("inf")) -> dict:
    return run_experiment_result(scenario, out, wall_limit)[1]


def write_npz(path, result: ClosedLoopResult, ref: ClosedLoopResult | None) -> None:
    data = dict(
        t=result.t,
        X=result.X,
        t_samples=result.t_samples,
        u_samples=result.u_samples,
        x_samples=result.x_samples,
        diagnostics=result.diagnostics,
        solve_wall_s=result.solve_wall_s,
    )
    if result.observer_state is not None:
        data.update(Xhat=result.Xhat, observer_state=result.observer_state)
    if ref is not None:
        data.update(X_sf=ref.X, u_samples_sf=ref.u_samples, t_sf=ref.t)
    np.savez_compressed(path, **data)
