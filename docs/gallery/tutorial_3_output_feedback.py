"""
Output feedback step by step
============================

The thesis's chapter-4 loop (Table 4.1) built by hand, one block at a
time: the single-link flexible-joint manipulator, the extended high-gain
observer of its normal form, the sampled-data NMPC controller, the wiring
in a ``DiagramBuilder``, and Drake's ``Simulator``. ``ofnmpc run
--scenario output_feedback`` runs the same loop (``build_closed_loop``).
"""

# %%
# The settings of the built-in scenario
# -------------------------------------
# A scenario is typed configuration; its parts are the blocks' configs.
import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_ofnmpc import (
    NmpcController,
    PredictionModel,
    SymbolicExtendedHighGainObserver,
    SymbolicFlexibleJointManipulator,
    load_scenario,
    manipulator_normal_form,
    restart_at_samples,
)

scenario = load_scenario("output_feedback")
params, ctrl_cfg, obs_cfg = (
    scenario.nominal.params(),
    scenario.controller,
    scenario.observer,
)
print(params)
print(f"δ = {ctrl_cfg.delta} s, N = {ctrl_cfg.N}, e = {obs_cfg.e}")

# %%
# 1. The plant
# ------------
# The manipulator's equations in C++ (a SymbolicVectorSystem): input u,
# outputs y = x1 (the rotor angle, the only measurement) and the state.
builder = DiagramBuilder()
plant = builder.AddSystem(SymbolicFlexibleJointManipulator(params, name="plant"))

# %%
# 2. The observer
# ---------------
# Its normal form (r = 2, σ = C_σ z1) is derived from the same model; the
# observer estimates X and σ from y and u, and its output is saturated
# against peaking.
nf = manipulator_normal_form(params)
observer = builder.AddSystem(
    SymbolicExtendedHighGainObserver(nf, obs_cfg, name="observer")
)

# %%
# 3. The controller
# -----------------
# A discrete-update system: every δ it solves the OCP from the estimate and
# holds the first input. The terminal penalty X'PX is computed at
# construction; the thesis's chapter-4 loop uses a terminal box.
controller = builder.AddSystem(
    NmpcController(ctrl_cfg, PredictionModel.for_manipulator(params), name="nmpc")
)
print("terminal set:", ctrl_cfg.terminal_set, ctrl_cfg.terminal_box)
print("terminal penalty P =\n", np.round(controller.terminal.P, 2))

# %%
# 4. The wiring
# -------------
# The disturbance input of the plant is connected to zero by a constant
# source; y → observer; u → plant and observer; X̂ → controller.
from pydrake.systems.primitives import ConstantVectorSource  # noqa: E402

zero = builder.AddSystem(ConstantVectorSource([0.0]))
builder.Connect(zero.get_output_port(), plant.get_input_port_disturbance())
builder.Connect(
    plant.get_output_port_y(), observer.get_input_port_observed_system_output()
)
builder.Connect(controller.get_output_port_control(), plant.get_input_port_u())
builder.Connect(
    controller.get_output_port_control(),
    observer.get_input_port_observed_system_input(),
)
builder.Connect(
    observer.get_output_port_estimated_state(),
    controller.get_input_port_estimated_state(),
)
logs = {
    "X": LogVectorOutput(plant.get_output_port_state(), builder, ctrl_cfg.delta),
    "Xhat": LogVectorOutput(
        observer.get_output_port_estimated_state(), builder, ctrl_cfg.delta
    ),
    "u": LogVectorOutput(controller.get_output_port_control(), builder, ctrl_cfg.delta),
}
diagram = builder.Build()

# %%
# 5. The simulation
# -----------------
# The plant starts at X(0), the observer at its configured initial
# estimate. The observer is stiff: Radau with error control, re-initialised
# at every sample (where the input jumps).
simulator = Simulator(diagram)
ApplySimulatorConfig(scenario.simulator, simulator)
context = simulator.get_mutable_context()
plant.GetMyMutableContextFromRoot(context).SetContinuousState(scenario.X0)
observer.set_observer_state(
    observer.GetMyMutableContextFromRoot(context), obs_cfg.initial_estimate
)
simulator.Initialize()
restart_at_samples(simulator, ctrl_cfg.delta, 3.0)

# %%
# 6. The figures
# --------------
# The rotor angle (Figure 4.1 of the thesis), its estimate, the torque with
# its bounds, and the estimation error of the link angle (Figure 4.3).
X, Xh, U = (logs[k].FindLog(context) for k in ("X", "Xhat", "u"))
t = X.sample_times()
fig, ax = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
ax[0].plot(t, X.data()[2], label="x1, rotor angle")
ax[0].plot(t, Xh.data()[2], "--", label="x̂1, estimate")
ax[0].set_ylabel("[rad]")
ax[0].legend()
ax[1].step(U.sample_times(), U.data()[0], where="post")
for b in (-ctrl_cfg.u_max, ctrl_cfg.u_max):
    ax[1].axhline(b, color="k", ls=":", lw=0.8)
ax[1].set_ylabel("torque u [N·m]")
ax[2].plot(t, X.data()[0] - Xh.data()[0])
ax[2].set_ylabel("z1 − ẑ1 [rad]")
ax[2].set_xlabel("time [s]")
fig.tight_layout()
print("‖X(3 s)‖ =", np.linalg.norm(X.data()[:, -1]))
