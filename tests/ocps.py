"""Building OCP descriptions in tests from the classic arguments (a
symmetric box on every state, one softening for every bound)."""

import numpy as np

from drake_ofnmpc.control.nlp import NlpOcpSolver
from drake_ofnmpc.control.ocp import OcpDescription, TerminalSet
from drake_ofnmpc.control.transcription import MultipleShootingOCP


def make_ocp(
    model,
    Q,
    R,
    Tp,
    N,
    u_max,
    x_max=None,
    terminal=None,
    terminal_penalty=None,
    substeps=1,
    soft=True,
    slack_weight=1e4,
    feasibility_tol=1e-5,
    penalty="component",
    **extra,
):
    """MultipleShootingOCP of the description with |u| ≤ u_max (or
    (lower, upper)), |X_j| ≤ x_max_j, softening `soft` (one flag, or a pair
    (state bounds, terminal set)) with L1 weight `slack_weight` (one, or a
    pair); `extra` goes to OcpDescription as is."""
    m = model.m
    if isinstance(u_max, (tuple, list)) and len(u_max) == 2:
        lo, hi = (np.asarray(v, float) for v in u_max)
    else:
        lo, hi = np.full(m, -float(u_max)), np.full(m, float(u_max))
    soft_x, soft_t = soft if isinstance(soft, (tuple, list)) else (soft, soft)
    w_x, w_t = (
        slack_weight if isinstance(slack_weight, (tuple, list)) else (slack_weight,) * 2
    )
    terminal = terminal or TerminalSet()
    xl = xu = None
    if x_max is not None:
        xu = np.asarray(x_max, float)
        xl = -xu
    d = OcpDescription(
        model=model,
        Q=Q,
        R=R,
        horizon=Tp,
        nodes=N,
        u_lower=lo,
        u_upper=hi,
        x_lower=extra.pop("x_lower", xl),
        x_upper=extra.pop("x_upper", xu),
        terminal=terminal,
        terminal_penalty=terminal_penalty,
        substeps=substeps,
        soft_states=extra.pop(
            "soft_states", tuple(range(model.n)) if soft_x and x_max is not None else ()
        ),
        state_l1=w_x,
        soft_terminal=bool(soft_t and terminal.kind != "none"),
        terminal_l1=w_t,
        penalty=penalty,
        feasibility_tol=feasibility_tol,
        **extra,
    )
    return MultipleShootingOCP(d)


def ipopt(ocp, options=None):
    """The NLP of `ocp` solved by Ipopt (the independent reference)."""
    return NlpOcpSolver(ocp, "ipopt", options or {})
