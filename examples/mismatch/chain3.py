"""A relative-degree-3 system of the class, as the controller's model and as
a different true plant (model mismatch):

    z1' = z2,  z2' = −sin z1 − k (z1 − x1) − b z2,
    x1' = x2,  x2' = x3,  x3' = k (z1 − x1) − x3 + u,   y = x1

`model()` is the nominal model (k = 1, b = 0) the controller and the
observer use; `plant()` the true plant, a 30 % stiffer coupling and some
damping the model does not know. The scenario beside this file runs them
(`ofnmpc run --scenario examples/mismatch/scenario.yaml`).
"""

import numpy as np

from drake_ofnmpc import SystemModel


def chain3(X, u, k=1.0, b=0.0):
    z1, z2, x1, x2, x3 = X[0], X[1], X[2], X[3], X[4]
    return np.array(
        [z2, -np.sin(z1) - k * (z1 - x1) - b * z2, x2, x3, k * (z1 - x1) - x3 + u[0]]
    )


def model():
    return SystemModel(chain3, n=5, m=1, output=lambda X: [X[2]], name="chain3")


def plant():
    return SystemModel(
        lambda X, u: chain3(X, u, k=1.3, b=0.1),
        n=5,
        m=1,
        output=lambda X: [X[2]],
        name="chain3_plant",
    )
