"""Warm starts of the OCP: the previous plan shifted by the intervals of
one sample, the tail extended by the clipped terminal law u = −K X."""

import numpy as np

from .prediction import rk4_step


def shifted_plan(ocp, z, shift: int, tail_gain=None, tail_states=True):
    """`MultipleShootingOCP.shifted` (its docstring)."""
    if shift == 1 and not tail_states:
        return _shifted_by_one(ocp, z, tail_gain)
    Xold, U = ocp.split(z)
    Unew = np.empty_like(U)
    keep = ocp.N - shift
    Unew[:keep] = U[shift:]
    X = np.empty_like(Xold)
    X[: keep + 1] = Xold[shift:]
    for k in range(keep, ocp.N):
        if tail_gain is None:
            uk = np.zeros(ocp.m)
        else:
            uk = np.minimum(np.maximum(-tail_gain @ X[k], ocp.u_lo), ocp.u_hi)
        Unew[k] = uk
        if tail_states or k + 1 < ocp.N:
            X[k + 1] = rk4_step(ocp.model.f, X[k], uk, ocp.h, ocp.substeps)
        else:
            X[k + 1] = X[k]
    out = np.zeros(ocp.nz)
    out[ocp.layout.states] = X.reshape(-1)
    out[ocp.layout.inputs] = Unew.reshape(-1)
    if ocp.Sv is not None:
        per = ocp.layout.state_slacks_per_node
        s_old = np.asarray(z, float)[ocp.layout.state_slacks]
        a = ocp.layout.slacks.start
        out[a : a + keep * per] = s_old[shift * per :]
    return out


def _shifted_by_one(ocp, z, tail_gain):
    """`shifted(z, 1, tail_gain, tail_states=False)` on the flat
    vector: states, inputs and state slacks moved by one node, X_N held,
    the new last input from the clipped tail law at X_N."""
    n, m, N = ocp.n, ocp.m, ocp.N
    z = np.asarray(z, float)
    out = np.zeros(ocp.nz)
    nx = (N + 1) * n
    out[: nx - n] = z[n:nx]
    xN = z[nx - n : nx]
    out[nx - n : nx] = xN
    su = ocp.layout.inputs.start
    out[su : su + (N - 1) * m] = z[su + m : su + N * m]
    if tail_gain is not None:
        out[su + (N - 1) * m : su + N * m] = np.minimum(
            np.maximum(-tail_gain @ xN, ocp.u_lo), ocp.u_hi
        )
    if ocp.Sv is not None:
        ss, per = ocp.layout.slacks.start, ocp.layout.state_slacks_per_node
        out[ss : ss + (N - 1) * per] = z[ss + per : ss + N * per]
    return out
