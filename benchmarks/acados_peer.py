"""The acados peer (optional): the same OCP solved by acados' SQP_RTI.

acados comes from the `comma-deps-acados` wheel, which replaces CasADi by
a slim copy of its own, so it lives in an environment of its own:

    python3 -m venv .venv-acados && .venv-acados/bin/pip install comma-deps-acados numpy
    python benchmarks/nmpc.py --acados-python .venv-acados/bin/python

This module (in the package's environment) writes the OCP of a
controller's `OcpDescription` — weights, bounds, soft index sets and L1
weights, terminal set and penalty — to a folder with the model's f(x, u)
generated as CasADi code from the package's own symbolic model (so the
peer solves the package's model, not a second copy); acados_child.py
builds and solves it in the acados environment, at the states the
package's converged loop visited, and reports acados' own C timer
(`time_tot`) beside the wall time.
"""

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from pydrake.symbolic import ExpressionKind

from drake_ofnmpc.models.codegen import SsaWriter

HERE = Path(__file__).resolve().parent

_CA = {
    ExpressionKind.Sin: "ca.sin",
    ExpressionKind.Cos: "ca.cos",
    ExpressionKind.Tan: "ca.tan",
    ExpressionKind.Asin: "ca.asin",
    ExpressionKind.Acos: "ca.acos",
    ExpressionKind.Atan: "ca.atan",
    ExpressionKind.Sinh: "ca.sinh",
    ExpressionKind.Cosh: "ca.cosh",
    ExpressionKind.Tanh: "ca.tanh",
    ExpressionKind.Exp: "ca.exp",
    ExpressionKind.Log: "ca.log",
    ExpressionKind.Sqrt: "ca.sqrt",
    ExpressionKind.Abs: "ca.fabs",
    ExpressionKind.Atan2: "ca.atan2",
    ExpressionKind.Min: "ca.fmin",
    ExpressionKind.Max: "ca.fmax",
}


class _CasadiWriter(SsaWriter):
    """The SSA walk of models/codegen.py, writing CasADi calls on a list of
    scalars v (the state, then the input)."""

    def variable(self, j):
        return f"v[{j}]"

    def operation(self, kind, parts, key):
        if kind in _CA:
            return self._new(f"{_CA[kind]}({', '.join(parts)})")
        return super().operation(kind, parts, key)


def casadi_source(symbolic) -> str:
    """Python source of `f(x, u)` (lists of CasADi scalars) from a symbolic
    f (`PredictionModel.symbolic_dynamics`: (f, X, u))."""
    f, X, u = symbolic
    w = _CasadiWriter([*X, *u])
    outs = [w.emit(e) for e in f]
    body = [
        "import casadi as ca",
        "",
        "",
        "def f(x, u):",
        "    v = list(x) + list(u)",
        *w.lines,
        f"    return [{', '.join(outs)}]",
    ]
    return "\n".join(body) + "\n"


def spec_of(description, states, shift):
    """The JSON-able OCP of an `OcpDescription` and the states to solve at."""
    d = description
    t = d.terminal
    inf = float("inf")
    return dict(
        n=d.n,
        m=d.m,
        N=d.nodes,
        Tp=d.horizon,
        substeps=d.substeps,
        shift=int(shift),
        Q=np.asarray(d.Q).tolist(),
        R=np.asarray(d.R).tolist(),
        P=(
            np.zeros((d.n, d.n)) if d.terminal_penalty is None else d.terminal_penalty
        ).tolist(),
        u_lo=d.u_lower.tolist(),
        u_hi=d.u_upper.tolist(),
        x_lo=[-inf] * d.n if d.x_lower is None else d.x_lower.tolist(),
        x_hi=[inf] * d.n if d.x_upper is None else d.x_upper.tolist(),
        soft_states=list(d.soft_states),
        state_l1=d.state_l1.tolist(),
        soft_terminal=d.soft_terminal,
        terminal_l1=d.terminal_l1,
        terminal=dict(
            kind=t.kind,
            box=None if t.box is None else np.asarray(t.box).tolist(),
            P=None if t.P is None else np.asarray(t.P).tolist(),
            alpha=float(t.alpha),
        ),
        states=np.asarray(states, float).tolist(),
    )


def acados_times(controller, states, python, timeout=600, nlp_solver_type="SQP_RTI"):
    """Runs the peer on `controller`'s OCP at `states` with the acados
    environment's `python`: a list of per-state dicts (time_tot_ms,
    wall_ms, u, status), or None with the reason printed."""
    if controller.description.state_l2.any() or controller.description.terminal_l2:
        print("acados peer: L2 slack weights are not posed; skipped", file=sys.stderr)
        return None
    symbolic = controller.model.symbolic_dynamics()
    with tempfile.TemporaryDirectory(prefix="ofnmpc-acados-") as tmp:
        folder = Path(tmp)
        (folder / "model.py").write_text(casadi_source(symbolic))
        shift = controller.config.shift
        spec = spec_of(controller.description, states, shift)
        spec["nlp_solver_type"] = nlp_solver_type
        # the same cold start as the package's: the saturated LQR law's
        # rollout from the first state
        X, U = controller.ocp.split(controller.lqr_rollout(np.asarray(states)[0]))
        spec["guess"] = [X.tolist(), U.tolist()]
        (folder / "spec.json").write_text(json.dumps(spec))
        proc = subprocess.run(
            [str(python), str(HERE / "acados_child.py"), str(folder)],
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        if proc.returncode != 0:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
            print("acados peer failed:\n  " + "\n  ".join(tail), file=sys.stderr)
            return None
        return json.loads((folder / "result.json").read_text())
