"""The layout of the OCP's decision vector z = [vec X, vec U, s_state, s_term]
(node states row by row, inputs interval by interval, the state-box slacks
node by node, the terminal slack): contiguous blocks, so that every part of
a plan is a slice or an index array of z."""

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class DecisionLayout:
    n: int
    m: int
    N: int
    state_slack_count: int
    """0, N·n (one slack per component of nodes 1 … N) or N (one per node)."""
    terminal_slack_count: int
    """0, n (one per component of the terminal box) or 1."""

    @property
    def nz(self) -> int:
        return (
            (self.N + 1) * self.n
            + self.N * self.m
            + self.state_slack_count
            + self.terminal_slack_count
        )

    @property
    def states(self) -> slice:
        """X_0 … X_N, row by row."""
        return slice(0, (self.N + 1) * self.n)

    @property
    def inputs(self) -> slice:
        """u_0 … u_{N−1}."""
        a = (self.N + 1) * self.n
        return slice(a, a + self.N * self.m)

    @property
    def slacks(self) -> slice:
        """Every slack: the state-box ones, then the terminal one."""
        return slice(self.inputs.stop, self.nz)

    @property
    def state_slacks(self) -> np.ndarray:
        a = self.inputs.stop
        return np.arange(a, a + self.state_slack_count)

    @property
    def terminal_slack(self) -> np.ndarray:
        a = self.inputs.stop + self.state_slack_count
        return np.arange(a, a + self.terminal_slack_count)

    @property
    def state_slacks_per_node(self) -> int:
        """n (one per component), 1 (one per node) or 0 (none)."""
        return self.state_slack_count // self.N

    def node(self, k: int) -> slice:
        """X_k."""
        return slice(k * self.n, (k + 1) * self.n)

    def split(self, z):
        """(X (N+1, n), U (N, m)) copies from z."""
        z = np.asarray(z, float)
        return (
            z[self.states].reshape(self.N + 1, self.n).copy(),
            z[self.inputs].reshape(self.N, self.m).copy(),
        )
