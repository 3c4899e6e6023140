"""Held white measurement noise, and the observer's response to it in closed
form (docs/theory.md §6, "Noise at sensor rates").

The noise is n(t) = σ·N_k on [k h, (k+1) h): every sample N_k ∈ R^m is
standard Gaussian and a pure function of (seed, k), so a run is
reproducible whatever the integrator does and any other code can rebuild
the same sequence (`HeldNoiseSamples`).

The observer's high gains turn every jump of n into a transient at
~10⁵ rad/s (e = 0.01). An error-controlled integrator resolves each one
with tens of steps, thousands of times per simulated second. The split
used here removes them from what is integrated, exactly: write the
observer state as w = v + ξ(t), where ξ is the closed-form solution of

    ξ' = A ξ + B n(t),  ξ(0) = 0,

A = ∂w'/∂w and B = ∂w'/∂y of the observer at the origin. Between the
samples n is constant, so ξ(t) = ξ∞ + Σ_j (modal transients e^{λ_j(t − t_k)}),
ξ∞ = −A⁻¹B n_k, the transients fixed at t_k by continuity (`NoiseModes`).
The integrator then solves

    v' = F(v + ξ(t), u, y + n(t)) − ξ'(t)

with F the observer's own right-hand side. This is an identity for any
differentiable ξ: (v + ξ)' = F(v + ξ, …), so w is the observer's exact
solution whatever A and B are. They only decide how smooth v is; with
this choice the noise's fast response cancels to first order and v is as
smooth as the noise-free estimate, except while a saturation is active.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from .. import validation as V

BLOCK = 1024
"""Samples drawn at a time (one generator per block of 1024)."""


class HeldNoiseSamples:
    """n_k = std·N_k ∈ R^m, N_k standard Gaussian, a pure function of
    (seed, k): block b = k // 1024 is drawn by numpy's default generator
    seeded with [seed, b]."""

    def __init__(self, std: float, seed: int, m: int = 1):
        self.std = V.number("HeldNoiseSamples", "std", std, 0.0, V.MAX_NOISE_STD)
        self.seed = V.integer("HeldNoiseSamples", "seed", seed, 0, V.MAX_SEED)
        self.m = V.integer("HeldNoiseSamples", "m", m, 1, 1000)
        self._block = -1
        self._values = None

    def __call__(self, k: int) -> np.ndarray:
        if k < 0:
            raise ValueError(f"HeldNoiseSamples: sample index k = {k}: must be >= 0")
        b, i = divmod(int(k), BLOCK)
        if b != self._block:
            rng = np.random.default_rng([self.seed, b])
            self._values = rng.standard_normal((BLOCK, self.m))
            self._block = b
        return self.std * self._values[i]


class NoiseModes:
    """The linear response ξ' = A ξ + B n in real modal form: ξ = T q, with
    q = q∞ + M(τ) d on each hold interval, τ = t − t_k, q∞ = T⁻¹ G n_k,
    G = −A⁻¹ B (so ξ∞ = G n_k), d the transient's coordinates at t_k and
    M(τ) block-diagonal: e^{λτ} for a real eigenvalue λ, and for a pair
    α ± iβ (β > 0; columns Re v, Im v of T) e^{ατ}[[cos βτ, sin βτ],
    [−sin βτ, cos βτ]]."""

    def __init__(self, A, B):
        A = np.asarray(A, float)
        B = np.asarray(B, float)
        n = A.shape[0]
        if (
            A.shape != (n, n)
            or B.ndim != 2
            or B.shape[0] != n
            or not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)))
        ):
            raise ValueError(
                f"NoiseModes: A {A.shape} and B {B.shape}: A must be square, A and "
                "B finite, with as many rows as A"
            )
        lam, Vc = np.linalg.eig(A)
        cond = np.linalg.cond(Vc)
        if np.any(lam.real >= 0) or not cond < 1e12:
            raise ValueError(
                "NoiseModes: A must be Hurwitz and diagonalisable (eigenvalues "
                f"{np.round(lam, 3).tolist()}, eigenvector condition {cond:.3g})"
            )
        self.n, self.m = n, B.shape[1]
        cols, self.blocks = [], []
        for j in np.argsort(-lam.real, kind="stable"):
            lj = lam[j]
            if abs(lj.imag) <= 1e-12 * abs(lj):
                self.blocks.append((len(cols), float(lj.real), 0.0))
                cols.append(Vc[:, j].real)
            elif lj.imag > 0:
                self.blocks.append((len(cols), float(lj.real), float(lj.imag)))
                cols += [Vc[:, j].real, Vc[:, j].imag]
        self.T = np.array(cols).T
        # the real modal matrix: T⁻¹ A T = Ab, block-diagonal
        self.Ab = np.zeros((n, n))
        for j, a, b in self.blocks:
            self.Ab[j, j] = a
            if b != 0.0:
                self.Ab[j, j + 1], self.Ab[j + 1, j], self.Ab[j + 1, j + 1] = b, -b, a
        self.T_inv = np.linalg.inv(self.T)
        self.G = -np.linalg.solve(A, B)
        # M(τ) d = e^{aτ}(cos(bτ) d + s·sin(bτ) d[p]) coordinate-wise: a, b
        # per coordinate, p its partner in a pair, s = ±1 (0: real mode)
        self._a, self._b = np.zeros(n), np.zeros(n)
        self._p, self._s = np.arange(n), np.zeros(n)
        for j, a, b in self.blocks:
            self._a[j] = a
            if b != 0.0:
                self._a[j + 1], self._b[j : j + 2] = a, b
                self._p[j], self._p[j + 1] = j + 1, j
                self._s[j], self._s[j + 1] = 1.0, -1.0
        self._qinf_gain = self.T_inv @ self.G

    def transient(self, d, tau: float):
        """(M(τ) d, d/dτ M(τ) d = Ab M(τ) d)."""
        d = np.asarray(d, float)
        bt = self._b * tau
        q = np.exp(self._a * tau) * (np.cos(bt) * d + self._s * np.sin(bt) * d[self._p])
        return q, self.Ab @ q

    def response(self, d, qinf, tau: float) -> np.ndarray:
        """ξ at τ after the last sample."""
        return self.T @ (qinf + self.transient(d, tau)[0])

    def restart(self, xi, noise):
        """(d, q∞) that continue ξ = `xi` under the new sample `noise`."""
        return self.restart_modal(self.T_inv @ np.asarray(xi, float), noise)

    def restart_modal(self, q, noise):
        """(d, q∞) that continue the modal coordinates q = T⁻¹ξ."""
        qinf = self._qinf_gain @ np.asarray(noise, float)
        return q - qinf, qinf


class HeldNoiseResponse(LeafSystem):
    """Draws n_k at t_k = k·period and holds it. With `modes`, it also keeps
    the coefficients of the closed-form response ξ(t) (module docstring).

    Discrete state and the output port `response`: [t_k, n_k (m), d (n),
    q∞ (n)] (`NoiseModes`; without modes: [t_k, n_k]). Output port
    `noise`: n_k. Both depend on the discrete state only. The samples
    change only at t_k, where the integrator stops for the update."""

    def __init__(self, samples: HeldNoiseSamples, period: float, modes=None):
        LeafSystem.__init__(self)
        self.samples = samples
        self.period = V.positive("HeldNoiseResponse", "period", period)
        self.modes = modes
        m = samples.m
        n = 0 if modes is None else modes.n
        if modes is not None and modes.m != m:
            raise ValueError(
                f"HeldNoiseResponse: the modes take {modes.m} noise channels, "
                f"the samples have {m}"
            )
        self.m, self.n = m, n
        self.size = 1 + m + 2 * n
        self._state = self.DeclareDiscreteState(self.size)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._update)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            self.period, self.period, self._update
        )
        self.DeclareStateOutputPort("response", self._state)
        self.DeclareVectorOutputPort(
            "noise",
            BasicVector(m),
            self._calc_noise,
            prerequisites_of_calc={self.discrete_state_ticket(self._state)},
        )
        self.set_name("measurement_noise")

    def split(self, s):
        """(t_k, n_k, d, q∞) of a state vector."""
        m, n = self.m, self.n
        s = np.asarray(s, float)
        return s[0], s[1 : 1 + m], s[1 + m : 1 + m + n], s[1 + m + n :]

    def xi(self, context) -> np.ndarray:
        """ξ(t) at the context's time (zeros without modes)."""
        if self.modes is None:
            return np.zeros(0)
        tk, _, d, qinf = self.split(context.get_discrete_state(self._state).value())
        return self.modes.response(d, qinf, context.get_time() - tk)

    def _update(self, context, state):
        t = context.get_time()
        k = max(0, int(round(t / self.period)))
        noise = self.samples(k)
        new = np.zeros(self.size)
        new[0] = t
        new[1 : 1 + self.m] = noise
        if self.modes is not None:
            # q(t_k⁻) = T⁻¹ξ(t_k⁻): ξ is continuous (zero in the default state)
            tk, _, d, qinf = self.split(context.get_discrete_state(self._state).value())
            q = qinf + self.modes.transient(d, t - tk)[0]
            d, qinf = self.modes.restart_modal(q, noise)
            new[1 + self.m : 1 + self.m + self.n] = d
            new[1 + self.m + self.n :] = qinf
        state.get_mutable_discrete_state(self._state).SetFromVector(new)

    def _calc_noise(self, context, output):
        output.SetFromVector(
            context.get_discrete_state(self._state).value()[1 : 1 + self.m]
        )


class HeldNoise:
    """Held white noise on every output channel.

    Gaussian with standard deviation σ, a new sample every `period`, held in
    between (`HeldNoiseSamples`).

    Parameters
    ----------
    std : float
        σ, ≥ 0.
    period : float
        The hold [s], > 0.
    seed : int
        The seed of the samples.

    Raises
    ------
    ValueError
        A value out of range, named.
    """

    def __init__(self, std: float, period: float, seed: int = 0):
        o = "HeldNoise"
        self.std = V.number(o, "std", std, 0.0, V.MAX_NOISE_STD)
        self.period = V.positive(o, "period", period)
        self.seed = V.integer(o, "seed", seed, 0, V.MAX_SEED)

    def samples(self, m: int = 1) -> HeldNoiseSamples:
        """The noise's samples.

        Parameters
        ----------
        m : int
            The number of channels.

        Returns
        -------
        HeldNoiseSamples
            A pure function of the seed and the sample index.
        """
        return HeldNoiseSamples(self.std, self.seed, m)
