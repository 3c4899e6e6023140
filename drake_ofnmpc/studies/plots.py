"""Figures like the thesis's (figs 3.3, 3.4, 4.1-4.4), written as PNG."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..systems.diagrams import ClosedLoopResult  # noqa: E402

LABELS = {
    "observer.e": "high-gain parameter e",
    "controller.delta": "sampling period δ [s]",
    "uncertainty.noise_std": "noise std σ [rad]",
    "uncertainty.noise_period": "noise hold h [s]",
    "max_state_err_vs_sf": "max ‖X − X_s‖ (OF vs SF)",
    "max_state_err_vs_sf_after_0.5s": "max ‖X − X_s‖ after 0.5 s",
    "max_err_vs_sf_after_0.5s": "max angle error vs SF after 0.5 s [rad]",
    "ball_entry_time_s": "ball entry time [s]",
    "closed_loop_cost": "closed-loop cost ∫X'QX + u'Ru",
    "converged": "converged",
    "hard_feasible_at_0": "hard problem feasible at t = 0",
    "final_state_norm": "‖X(T)‖",
    "settling_time_s": "settling time [s]",
}
"""Human labels (with units) of the sweep and study keys used as axes,
colour bars and titles; an unknown key is shown as it is."""


def label(key: str) -> str:
    """`LABELS[key]`, else the key itself."""
    return LABELS.get(key, key)


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _line(path, t, ys, labels, ylabel, title, step=False):
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for y, lab in zip(ys, labels):
        if step:
            ax.step(t, y, where="post", label=lab)
        else:
            ax.plot(t, y, label=lab)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if len(ys) > 1:
        ax.legend()
    _save(fig, path)


def _input_bounds(ax, result: ClosedLoopResult):
    """The controller's input bounds as dashed lines (u_lo, u_hi of every
    channel; one line where the channels share a value)."""
    m = result.u_samples.shape[1]
    lo, hi = result.scenario.controller.input_bounds(m)
    for v in sorted({*np.asarray(lo, float).tolist(), *np.asarray(hi, float).tolist()}):
        ax.axhline(v, color="0.4", ls="--", lw=0.8)
    ax.plot([], [], color="0.4", ls="--", lw=0.8, label="input bounds")
    ax.legend(fontsize=8)


def _torque(path, result: ClosedLoopResult, title: str):
    """The held input u(t_i) as a staircase, with its bounds."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.step(result.t_samples, result.u_samples[:, 0], where="post", label="u")
    _input_bounds(ax, result)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("u [N·m]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    _save(fig, path)


def state_feedback_figures(result: ClosedLoopResult, out: Path) -> list[Path]:
    out = Path(out)
    files = [
        out / "rotor_angle.png",
        out / "torque.png",
        out / "link_angle.png",
        out / "feasibility.png",
    ]
    _line(
        files[0],
        result.t,
        [result.X[:, 2]],
        ["x1"],
        "rotor angle x1 [rad]",
        "Rotor angle, state-feedback NMPC (cf. fig 3.3)",
    )
    _torque(files[1], result, "Torque, state-feedback NMPC (cf. fig 3.4)")
    _line(
        files[2],
        result.t,
        [result.X[:, 0]],
        ["z1"],
        "link angle z1 [rad]",
        "Link angle",
    )
    _feasibility(files[3], result)
    return files


def _feasibility(path, result: ClosedLoopResult):
    fig, ax = plt.subplots(2, 1, figsize=(6.4, 4.4), sharex=True)
    ax[0].semilogy(result.t_samples, np.maximum(result.diag("max_slack"), 1e-12))
    ax[0].set_ylabel("max slack")
    ax[0].grid(True, alpha=0.3)
    ax[1].step(result.t_samples, result.diag("hard_feasible"), where="post")
    ax[1].set_ylabel("hard feasible")
    ax[1].set_xlabel("t [s]")
    ax[1].set_ylim(-0.1, 1.1)
    ax[0].set_title("Soft-constraint slack and hard-problem feasibility")
    _save(fig, path)


def output_feedback_figures(
    result: ClosedLoopResult, ref: ClosedLoopResult, out: Path
) -> list[Path]:
    out = Path(out)
    n = min(len(result.t), len(ref.t))
    t = result.t[:n]
    files = [
        out / "rotor_angle.png",
        out / "torque.png",
        out / "error_link_angle.png",
        out / "error_rotor_angle.png",
        out / "estimation_error.png",
        out / "feasibility.png",
    ]
    _line(
        files[0],
        result.t,
        [result.X[:, 2], ref.X[:, 2]],
        ["output feedback", "state feedback"],
        "rotor angle x1 [rad]",
        "Rotor angle, output-feedback NMPC (cf. fig 4.1)",
    )
    _torque(files[1], result, "Torque, output-feedback NMPC (cf. fig 4.2)")
    _line(
        files[2],
        t,
        [result.X[:n, 0] - ref.X[:n, 0]],
        ["z1 − z1_sf"],
        "error [rad]",
        "Link angle: output − state feedback (cf. fig 4.3)",
    )
    _line(
        files[3],
        t,
        [result.X[:n, 2] - ref.X[:n, 2]],
        ["x1 − x1_sf"],
        "error [rad]",
        "Rotor angle: output − state feedback (cf. fig 4.4)",
    )
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    err = np.abs(result.X - result.Xhat)
    for j, name in enumerate(("z1", "z2", "x1", "x2")):
        ax.semilogy(result.t, np.maximum(err[:, j], 1e-16), label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|X − X̂_sat|")
    ax.set_title("Estimation error (saturated estimate)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    _save(fig, files[4])
    _feasibility(files[5], result)
    return files


def heatmap(
    path,
    rows: list[dict],
    xkey: str,
    ykey: str,
    metric: str,
    title: str | None = None,
    log: bool = False,
):
    """A 2-D grid of a sweep's metric (rows from sweep.run_sweep)."""
    xs = sorted({float(r[xkey]) for r in rows})
    ys = sorted({float(r[ykey]) for r in rows})
    Z = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        v = r.get(metric)
        try:
            v = float(v)
        except (TypeError, ValueError):
            continue
        Z[ys.index(float(r[ykey])), xs.index(float(r[xkey]))] = v
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    data = np.log10(np.where(Z > 0, Z, np.nan)) if log else Z
    im = ax.imshow(data, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
    ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
    ax.set_xlabel(label(xkey))
    ax.set_ylabel(label(ykey))
    for i in range(len(ys)):
        for j in range(len(xs)):
            if np.isfinite(Z[i, j]):
                ax.text(
                    j,
                    i,
                    f"{Z[i, j]:.2g}",
                    ha="center",
                    va="center",
                    color="w",
                    fontsize=8,
                )
    fig.colorbar(im, ax=ax, label=("log10 " if log else "") + label(metric))
    ax.set_title(title or label(metric))
    _save(fig, path)


def value_function_figure(path, t, V, margin, feasible, tol=None, terminal=""):
    """Lemma 3.1's check: V along the loop, and the margin ΔV + ∫S per
    sample (≤ tol where the lemma holds: the dashed line), titled with the
    terminal set used."""
    fig, ax = plt.subplots(2, 1, figsize=(6.4, 4.6), sharex=True)
    ax[0].semilogy(t, np.maximum(V, 1e-12))
    ax[0].set_ylabel("V(X(t_i))")
    ax[0].grid(True, alpha=0.3)
    ax[0].set_title(
        "Lemma 3.1: value function along the state-feedback loop"
        + (f"\n(terminal set: {terminal})" if terminal else "")
    )
    f = np.asarray(feasible[: len(margin)], bool)
    ax[1].plot(t[: len(margin)][f], margin[f], ".", ms=3, label="hard feasible")
    ax[1].plot(t[: len(margin)][~f], margin[~f], ".", ms=3, label="soft only")
    ax[1].axhline(0.0, color="k", lw=0.8)
    if tol is not None:
        ax[1].axhline(
            tol, color="tab:red", ls="--", lw=0.8, label=f"tolerance {tol:.2g}"
        )
    ax[1].set_ylabel("ΔV + ∫S")
    ax[1].set_xlabel("t [s]")
    ax[1].set_yscale("symlog", linthresh=1e-6)
    ax[1].legend()
    ax[1].grid(True, alpha=0.3)
    _save(fig, path)


def histograms(path, rows: list[dict], metrics) -> None:
    """One histogram per metric over the cases of a Monte Carlo study."""
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.2 * len(metrics), 3.0))
    for ax, m in zip(np.atleast_1d(axes), metrics):
        v = np.array([float(r[m]) if r.get(m) is not None else np.nan for r in rows])
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=min(20, max(3, v.size // 2)))
        ax.set_title(label(m), fontsize=9)
        ax.grid(True, alpha=0.3)
    _save(fig, path)


def system_figures(result: ClosedLoopResult, ref: ClosedLoopResult | None, out: Path):
    """Figures for any system: every state (states.png; with the
    state-feedback twin dashed in output feedback), the held input
    (input.png), feasibility, and in output feedback the estimation error
    of every state (estimation_error.png)."""
    from .analysis import state_columns

    out = Path(out)
    names = state_columns(result.scenario)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for j, name in enumerate(names):
        (line,) = ax.plot(result.t, result.X[:, j], label=name)
        if ref is not None:
            n = min(len(ref.t), len(result.t))
            ax.plot(ref.t[:n], ref.X[:n, j], "--", color=line.get_color(), lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("state")
    title = result.scenario.name + (
        " (dashed: state feedback)" if ref is not None else ""
    )
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, out / "states.png")
    _line(
        out / "input.png",
        result.t_samples,
        [result.u_samples[:, i] for i in range(result.u_samples.shape[1])],
        [f"u{i + 1}" for i in range(result.u_samples.shape[1])],
        "u",
        f"Input, {result.scenario.name}",
        step=True,
    )
    _feasibility(out / "feasibility.png", result)
    files = [out / "states.png", out / "input.png", out / "feasibility.png"]
    if result.Xhat is not None:
        _line(
            out / "estimation_error.png",
            result.t,
            [result.X[:, j] - result.Xhat[:, j] for j in range(len(names))],
            [f"{name} − estimate" for name in names],
            "error",
            "Estimation error (saturated estimate)",
        )
        files.append(out / "estimation_error.png")
    return files


def _pairs(path, result, ref, cols, labels, ylabel, title):
    """Selected states over t, with the state-feedback twin dashed."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for j, lab in zip(cols, labels):
        (line,) = ax.plot(result.t, result.X[:, j], label=lab)
        if ref is not None:
            n = min(len(ref.t), len(result.t))
            ax.plot(ref.t[:n], ref.X[:n, j], "--", color=line.get_color(), lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title + (" (dashed: state feedback)" if ref is not None else ""))
    ax.grid(True, alpha=0.3)
    ax.legend()
    _save(fig, path)


def two_link_figures(
    result: ClosedLoopResult, ref: ClosedLoopResult | None, out: Path
) -> list[Path]:
    """The two-link arm (docs/theory.md §9): link angles q (link_angles.png),
    rotor angles θ (rotor_angles.png), both torques (torques.png),
    feasibility, and in output feedback the estimation error of each
    channel (estimation_error.png: channel i's q_i, q̇_i, θ_i, θ̇_i)."""
    out = Path(out)
    name = result.scenario.name
    files = [out / "link_angles.png", out / "rotor_angles.png", out / "torques.png"]
    _pairs(
        files[0], result, ref, [0, 1], ["q1", "q2"], "q [rad]", f"Link angles, {name}"
    )
    _pairs(
        files[1], result, ref, [4, 5], ["θ1", "θ2"], "θ [rad]", f"Rotor angles, {name}"
    )
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for i in range(result.u_samples.shape[1]):
        ax.step(
            result.t_samples, result.u_samples[:, i], where="post", label=f"u{i + 1}"
        )
    _input_bounds(ax, result)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("u [N·m]")
    ax.set_title(f"Torques, {name}")
    ax.grid(True, alpha=0.3)
    _save(fig, files[2])
    _feasibility(out / "feasibility.png", result)
    files.append(out / "feasibility.png")
    if result.Xhat is not None:
        # one unit per axis: angles [rad] left, velocities [rad/s] right,
        # a row per channel
        fig, axes = plt.subplots(2, 2, figsize=(8.4, 5.4), sharex=True)
        kinds = ((("q", 0), ("θ", 2)), (("q̇", 1), ("θ̇", 3)))
        for i in range(2):
            for col, (pair, unit) in enumerate(zip(kinds, ("rad", "rad/s"))):
                ax = axes[i, col]
                for lab, b in pair:
                    j = 2 * b + i
                    ax.plot(
                        result.t,
                        result.X[:, j] - result.Xhat[:, j],
                        label=f"{lab}{i + 1}",
                    )
                ax.set_ylabel(f"channel {i + 1} error [{unit}]")
                ax.set_yscale("symlog", linthresh=1e-4)
                ax.grid(True, alpha=0.3)
                ax.legend(fontsize=8, ncol=2)
        fig.suptitle(f"Estimation error X − X̂ (saturated estimate), {name}")
        axes[-1, 0].set_xlabel("t [s]")
        axes[-1, 1].set_xlabel("t [s]")
        _save(fig, out / "estimation_error.png")
        files.append(out / "estimation_error.png")
    return files


def roa_map(path, rows: list[dict], xkey: str, ykey: str, metric: str, title=None):
    """A region-of-attraction map: `metric` over the grid of initial states
    (xkey, ykey); a two-colour map for a yes/no metric, else a colour scale
    (missing: blank)."""
    xs = sorted({float(r[xkey]) for r in rows})
    ys = sorted({float(r[ykey]) for r in rows})
    Z = np.full((len(ys), len(xs)), np.nan)
    binary = True
    for r in rows:
        v = r.get(metric)
        if isinstance(v, str):
            v = {"true": 1.0, "false": 0.0}.get(v.lower(), v)
        try:
            v = float(v)
        except (TypeError, ValueError):
            continue
        binary = binary and v in (0.0, 1.0)
        Z[ys.index(float(r[ykey])), xs.index(float(r[xkey]))] = v
    dx = (xs[1] - xs[0]) / 2 if len(xs) > 1 else 0.5
    dy = (ys[1] - ys[0]) / 2 if len(ys) > 1 else 0.5
    fig, ax = plt.subplots(figsize=(5.4, 4.4))
    extent = (xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy)
    if binary:
        from matplotlib.colors import ListedColormap

        im = ax.imshow(
            Z,
            origin="lower",
            extent=extent,
            aspect="auto",
            cmap=ListedColormap(["#d62728", "#2ca02c"]),
            vmin=0,
            vmax=1,
        )
        cb = fig.colorbar(im, ax=ax, ticks=[0.25, 0.75])
        cb.ax.set_yticklabels(["no", "yes"])
    else:
        im = ax.imshow(Z, origin="lower", extent=extent, aspect="auto", cmap="viridis")
        fig.colorbar(im, ax=ax, label=label(metric))
    ax.set_xlabel(f"{xkey}(0)")
    ax.set_ylabel(f"{ykey}(0)")
    ax.set_title(title or label(metric))
    _save(fig, path)
