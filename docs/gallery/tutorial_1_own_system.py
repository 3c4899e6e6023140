"""
Bring your own system (m = 1)
=============================

A model of the class is written once, as a function ``f(X, u)`` generic over
the scalar type: numpy functions such as ``np.sin`` work on floats, on
Drake's ``AutoDiffXd`` and on symbolic expressions. ``SystemModel`` derives
from it everything the controller needs — vectorised dynamics and exact
Jacobians for the SQP, the plant as a Drake system, the normal form for an
observer — and the NMPC controller regulates the model to its equilibrium
at the origin.

The system here is a pendulum on a cart (the cart-pole), with the pole
upright at the origin: four states, one input (the force on the cart).
"""

# %%
# The model
# ---------
import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_ofnmpc import ControllerConfig, NmpcController, SystemModel, add_closed_loop


def cart_pole(X, u, mc=1.0, mp=0.1, l=0.5, g=9.81):
    """X = (cart position, pole angle from upright, their rates), u = force."""
    th, xd, thd = X[1], X[2], X[3]
    s, c = np.sin(th), np.cos(th)
    den = mc + mp * s * s
    xdd = (u[0] + mp * s * l * thd * thd - mp * g * s * c) / den
    thdd = (-u[0] * c - mp * l * thd * thd * c * s + (mc + mp) * g * s) / (l * den)
    return np.array([xd, thd, xdd, thdd])


model = SystemModel(cart_pole, n=4, m=1, name="cart_pole")

# %%
# The controller
# --------------
# A horizon of 1 s in 25 intervals, re-solved every δ = 40 ms; the force is
# bounded by 10 N and the states by a box; the terminal set is the
# quasi-infinite-horizon ellipsoid, its level certified (docs: theory).
config = ControllerConfig(
    Q=np.diag([1.0, 10.0, 0.1, 0.1]).tolist(),
    R=[[0.1]],
    Tp=1.0,
    N=25,
    delta=0.04,
    u_max=10.0,
    x_max=[2.0, 1.0, 5.0, 10.0],
    terminal_set="ellipsoid",
    mode="rti",
)

# %%
# The diagram
# -----------
# The plant's state is fed back directly (state feedback); the controller
# is a discrete-update system whose output is held between samples.
# `add_closed_loop` adds both and wires plant.state → controller → plant.u.
builder = DiagramBuilder()
loop = add_closed_loop(
    builder, model.plant(), NmpcController(config, model.prediction_model())
)
plant, nmpc = loop["plant"], loop["controller"]
state_log = LogVectorOutput(plant.get_output_port_state(), builder, config.delta)
input_log = LogVectorOutput(nmpc.get_output_port_control(), builder, config.delta)
diagram = builder.Build()

simulator = Simulator(diagram)
context = simulator.get_mutable_context()
plant.GetMyMutableContextFromRoot(context).SetContinuousState([0.5, 0.3, 0.0, 0.0])
simulator.AdvanceTo(6.0)

# %%
# The result
# ----------
X = state_log.FindLog(context)
U = input_log.FindLog(context)
fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
ax[0].plot(X.sample_times(), X.data()[0], label="cart position [m]")
ax[0].plot(X.sample_times(), X.data()[1], label="pole angle [rad]")
ax[0].legend()
ax[0].set_ylabel("state")
ax[1].step(U.sample_times(), U.data()[0], where="post")
for b in (-config.u_max, config.u_max):
    ax[1].axhline(b, color="k", ls=":", lw=0.8)
ax[1].set_ylabel("force u [N]")
ax[1].set_xlabel("time [s]")
fig.tight_layout()
print("‖X(6 s)‖ =", np.linalg.norm(X.data()[:, -1]))
