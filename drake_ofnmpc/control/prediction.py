"""The OCP's discretisation: RK4 steps of the prediction model, one row at
a time or batched over all intervals, with their exact Jacobians
(docs/theory.md §2)."""

import functools

import numpy as np

from ..models.interface import PredictionModel


def rk4_step(f, X, u, h: float, substeps: int = 1):
    """M = substeps classical RK4 steps of length h/M (any scalar type)."""
    dt = h / substeps
    for _ in range(substeps):
        k1 = f(X, u)
        k2 = f(X + (0.5 * dt) * k1, u)
        k3 = f(X + (0.5 * dt) * k2, u)
        k4 = f(X + dt * k3, u)
        X = X + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return X


def rk4_batch(model: PredictionModel, X, U, h: float, substeps=1, jac=False):
    """RK4 steps of S intervals at once: X (S, n), U (S, m) -> X+ (S, n) and,
    with jac=True, the exact step Jacobians Fx (S, n, n), Fu (S, n, m)."""
    if not jac:
        return rk4_step(
            model.f_batch, np.array(X, dtype=float), np.asarray(U, float), h, substeps
        )
    Xp, F = rk4_linearise(model, X, U, h, substeps)
    n = Xp.shape[1]
    return Xp, F[:, :, :n], F[:, :, n:]


@functools.lru_cache(maxsize=8)
def _eye_block(n: int, m: int) -> np.ndarray:
    """[I 0] (n × (n + m)), read-only."""
    e = np.zeros((n, n + m))
    e[:, :n] = np.eye(n)
    e.flags.writeable = False
    return e


def rk4_linearise(model: PredictionModel, X, U, h: float, substeps: int):
    """RK4 steps of S intervals and their exact Jacobians in one block:
    X (S, n), U (S, m) -> (X+ (S, n), F = [∂X+/∂X ∂X+/∂u] (S, n, n + m)).

    F is the forward sensitivity of the RK4 recursion, with the state and
    input directions carried together (three batched products per step);
    the four stage Jacobians come from one `jac_batch_xu` call. The stage
    points are kept as stacked rows [X_i U] (the model's batch layout)."""
    X = np.array(X, dtype=float)
    U = np.asarray(U, dtype=float)
    S, n = X.shape
    m = U.shape[1]
    dt = h / substeps
    eye = _eye_block(n, m)
    F = None
    P = np.empty((4, S, n + m))  # the four stage points [X_i U]
    P[:, :, n:] = U
    for _ in range(substeps):
        P[0, :, :n] = X
        k1 = model.f_batch_xu(P[0])
        np.multiply(k1, 0.5 * dt, out=P[1, :, :n])
        P[1, :, :n] += X
        k2 = model.f_batch_xu(P[1])
        np.multiply(k2, 0.5 * dt, out=P[2, :, :n])
        P[2, :, :n] += X
        k3 = model.f_batch_xu(P[2])
        np.multiply(k3, dt, out=P[3, :, :n])
        P[3, :, :n] += X
        k4 = model.f_batch_xu(P[3])
        D = model.jac_batch_xu(P.reshape(4 * S, n + m)).reshape(4, S, n, n + m)
        A = D[:, :, :, :n]
        # d_i = ∂k_i/∂(X, u) of this step, (S, n, n + m)
        d1 = D[0]
        d2 = A[1] @ d1
        d2 *= 0.5 * dt
        d2 += D[1]
        d3 = A[2] @ d2
        d3 *= 0.5 * dt
        d3 += D[2]
        d4 = A[3] @ d3
        d4 *= dt
        d4 += D[3]
        d2 += d3
        d2 *= 2.0
        d2 += d1
        d2 += d4
        d2 *= dt / 6.0
        d2 += eye
        Fs = d2
        if F is None:
            F = Fs
        else:
            # chain over substeps: ∂X+/∂(X0, u) = Fs_x ∂X/∂(X0,u) + [0 Fs_u]
            Fn = Fs[:, :, :n] @ F
            Fn[:, :, n:] += Fs[:, :, n:]
            F = Fn
        X = X + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    return X, F
