"""One closed-loop experiment and all the files it writes.

`run_experiment` simulates a scenario — for output feedback also the
state-feedback twin with the same Q, R, δ and true X(0) — and writes figures
(PNG), `trajectory.csv`, `trajectory.npz`, `summary.json` and the exact
`scenario.yaml` used, so that the run can be repeated — and
`animation.html`, a self-contained Meshcat recording of the manipulator
(the true configuration, and in output feedback the estimated one
translucent), replayed from the log after the run.
"""

import time
from pathlib import Path

import numpy as np

from ..systems.diagrams import ClosedLoopResult, simulate, simulate_state_feedback_twin
from ..systems.scenario import Scenario, save_scenario
from .analysis import error_vs_reference, summary, write_json, write_trajectory_csv
from .plots import (
    output_feedback_figures,
    state_feedback_figures,
    system_figures,
    two_link_figures,
)

_MESHCAT = None


def shared_meshcat():
    """One pydrake Meshcat (a server on loopback) for the process: each
    Meshcat starts its own server thread and port."""
    global _MESHCAT
    if _MESHCAT is None:
        import logging

        from pydrake.geometry import Meshcat

        # its "Meshcat listening ..." line: the server serves only the
        # animation's recording unless the user asked for it (--meshcat
        # prints the URL itself)
        log = logging.getLogger("drake")
        level = log.level
        log.setLevel(logging.WARNING)
        try:
            _MESHCAT = Meshcat()
        finally:
            log.setLevel(level)
    return _MESHCAT


def write_animation(result: ClosedLoopResult, path, meshcat=None) -> float:
    """Writes the run as a self-contained Meshcat page (animation.html);
    returns the wall time it took [s]."""
    from ..systems.visualization import AnimationScene

    t0 = time.perf_counter()
    meshcat = meshcat or shared_meshcat()
    meshcat.Delete()
    meshcat.DeleteRecording()
    sc = result.scenario
    scene = AnimationScene(
        meshcat,
        estimate=result.Xhat is not None,
        period=sc.controller.delta,
        drawing=sc.drawing(),
    )
    scene.record(result.t, result.X, result.Xhat)
    scene.write_html(path)
    return time.perf_counter() - t0


def _thesis_figures(result, ref, out) -> None:
    """Chapter 3's figures (state feedback, or a run or twin that stopped
    early), else chapter 4's."""
    if ref is None:
        state_feedback_figures(result, out)
    else:
        output_feedback_figures(result, ref, out)


def _figures(scenario):
    """``figures(result, ref, out)`` for the scenario's plant: the thesis's
    for the manipulator, the arm's for the arm, else those of any system."""
    from ..systems.plants import FlexibleJoint, Multibody, TwoLink

    own = {FlexibleJoint: _thesis_figures, Multibody: _thesis_figures}
    own[TwoLink] = two_link_figures
    return own.get(type(scenario.plant), system_figures)


def run_experiment_result(
    scenario: Scenario,
    out,
    wall_limit: float = float("inf"),
    animation: bool = True,
    meshcat=None,
    loop=None,
):
    """Simulates `scenario`, writes its files to `out`; returns
    (result, summary dict); for output feedback the summary holds its
    state-feedback twin's under `state_feedback_twin`. summary.json is
    written last. animation: also
    write animation.html; meshcat: draw the run live in it as well; loop:
    its closed loop, already built (`simulate`'s)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    result = simulate(scenario, wall_limit=wall_limit, meshcat=meshcat, loop=loop)
    s = summary(result)
    ref = None
    if scenario.observer is not None and result.ok:
        ref = simulate_state_feedback_twin(scenario, wall_limit)
        if ref.ok:
            s.update(error_vs_reference(result, ref))
            s["state_feedback_twin"] = summary(ref)
        else:
            s["status"] = f"state-feedback twin: {ref.status}"
            ref = None
    _figures(scenario)(result, ref, out)
    animation = animation and scenario.drawing() is not None
    write_trajectory_csv(out / "trajectory.csv", result, ref)
    write_npz(out / "trajectory.npz", result, ref)
    save_scenario(scenario, out / "scenario.yaml")
    if animation:
        s["animation_wall_s"] = write_animation(result, out / "animation.html", meshcat)
    s["run_wall_s"] = time.perf_counter() - t_start
    write_json(out / "summary.json", s)
    return result, s


def run_experiment(
    scenario: Scenario,
    out,
    wall_limit: float = float("inf"),
    animation: bool = True,
    meshcat=None,
    loop=None,
) -> dict:
    """Simulates a scenario and writes every file of a run.

    The folder receives trajectory.csv and .npz, the figures, summary.json,
    scenario.yaml, animation.html (unless `animation` is False) and, in output
    feedback, the state-feedback twin's summary.

    Parameters
    ----------
    scenario : Scenario
        What to run.
    out : str or pathlib.Path
        The folder to write into.
    wall_limit : float
        Wall seconds before the run stops with status 'timeout'.
    animation : bool
        Whether to write animation.html.
    meshcat : pydrake.geometry.Meshcat or None
        Draw the run in this Meshcat live.
    loop : tuple or None
        Its closed loop, already built (``check_buildable(scenario)``); None:
        built here.

    Returns
    -------
    dict
        The summary (what summary.json holds).
    """
    return run_experiment_result(scenario, out, wall_limit, animation, meshcat, loop)[1]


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
