"""
A MIMO system (m = 2)
=====================

Two pendulums, each driven through a torsional spring by its own motor —
and each motor also pulls, through a weaker spring, on the *other*
pendulum. Only the motor angles are measured. The model is of the class
the observer needs (docs: theory, §4), with m = 2 channels of relative
degree 2: in block order X = (z1, z2, x1, x2) = (q, q', θ, θ')::

    q_i''  = −(g/l) sin q_i + [k (θ_i − q_i) + k_x (θ_j − q_i)] / J_l
    θ_i''  = [u_i − k (θ_i − q_i) − k_x (θ_i − q_j)] / J        (j ≠ i)

that is θ'' = C_σ q + a(θ, u) with C_σ = (1/J) [[k, k_x], [k_x, k]] and
a = (u − (k + k_x) θ) / J. C_σ is not diagonal: each estimate of σ = C_σ z1 mixes both pendulums.
`SystemModel` finds the normal form itself and checks it.
"""

# %%
# The model
# ---------
import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_ofnmpc import (
    ControllerConfig,
    ObserverConfig,
    SystemModel,
    add_output_feedback,
    restart_at_samples,
)

G_L, J_L, J, K, K_X = 9.81, 1.0, 1.0, 50.0, 10.0


def cross_coupled(X, u):
    q, qd, th, thd = X[0:2], X[2:4], X[4:6], X[6:8]
    # link i: its own motor through k, the other motor through k_x
    qdd = [
        -G_L * np.sin(q[i]) + (K * (th[i] - q[i]) + K_X * (th[1 - i] - q[i])) / J_L
        for i in range(2)
    ]
    thdd = [
        (u[i] - K * (th[i] - q[i]) - K_X * (th[i] - q[1 - i])) / J for i in range(2)
    ]
    return np.array([qd[0], qd[1], qdd[0], qdd[1], thd[0], thd[1], thdd[0], thdd[1]])


model = SystemModel(
    cross_coupled, n=8, m=2, output=lambda X: [X[4], X[5]], name="cross_coupled"
)
nf = model.normal_form()
print("C_sigma =\n", nf.C)

# %%
# Controller and observer
# -----------------------
# δ = 10 ms, a 0.2-s horizon, torques within ±20 N·m per channel; the
# extended high-gain observer with e = 0.01 and its saturations.
controller = ControllerConfig(
    Q=(8 * np.eye(8)).tolist(),
    R=(0.35 * np.eye(2)).tolist(),
    Tp=0.2,
    N=20,
    delta=0.01,
    u_max=20.0,
    x_max=[1.5, 1.5, 5.0, 5.0, 1.5, 1.5, 5.0, 5.0],
    terminal_set="ellipsoid",
    mode="rti",
)
observer = ObserverConfig(
    e=0.01,
    alpha=[15.0, 6.0],
    beta=[12.0, 14.0, 1.0],
    sat_z1=5.0,
    sat_z2=5.0,
    sat_sigma=100.0,
    initial_estimate=[0.0] * 10,  # (ẑ1, ẑ2, x̂1, x̂2, σ̂), 2 each
)

# %%
# The loop
# --------
# `add_output_feedback` adds the plant, the observer and the controller
# and wires them: y → observer → X̂ → NMPC → u → plant and observer.
builder = DiagramBuilder()
loop = add_output_feedback(builder, model, controller, observer)
x_log = LogVectorOutput(loop["plant"].get_output_port_state(), builder, 0.01)
xhat_log = LogVectorOutput(
    loop["observer"].get_output_port_estimated_state(), builder, 0.01
)
u_log = LogVectorOutput(loop["controller"].get_output_port_control(), builder, 0.01)
diagram = builder.Build()

simulator = Simulator(diagram)
# the observer is stiff (eigenvalues up to ~1/e² = 10⁴ rad/s): an implicit
# integrator, restarted at every sample where the input jumps
ApplySimulatorConfig(
    SimulatorConfig(integration_scheme="radau3", accuracy=5e-6, max_step_size=0.01),
    simulator,
)
context = simulator.get_mutable_context()
loop["plant"].GetMyMutableContextFromRoot(context).SetContinuousState(
    [0.4, -0.3, 0, 0, 0.4, -0.3, 0, 0]
)
simulator.Initialize()
restart_at_samples(simulator, controller.delta, 3.0)

# %%
# Estimates and inputs
# --------------------
X, Xh, U = (log.FindLog(context) for log in (x_log, xhat_log, u_log))
t = X.sample_times()
fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
for i in range(2):
    ax[0].plot(t, X.data()[i], color=f"C{i}", label=f"q{i + 1}")
    ax[0].plot(t, Xh.data()[i], "--", color=f"C{i}", label=f"q̂{i + 1} (estimate)")
ax[0].set_ylabel("link angle [rad]")
ax[0].legend(ncol=2)
for i in range(2):
    ax[1].step(
        U.sample_times(), U.data()[i], where="post", color=f"C{i}", label=f"u{i + 1}"
    )
for b in (-controller.u_max, controller.u_max):
    ax[1].axhline(b, color="k", ls=":", lw=0.8)
ax[1].set_ylabel("torque [N·m]")
ax[1].set_xlabel("time [s]")
ax[1].legend()
fig.tight_layout()
print("‖X(3 s)‖ =", np.linalg.norm(X.data()[:, -1]))
