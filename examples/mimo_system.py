"""A MIMO user system (m = 2, non-diagonal C_σ) under output feedback,
wired with add_closed_loop.

    python examples/mimo_system.py [--duration S]

Two pendulums, each driven through a spring by its own motor and, more
weakly, by the other's; only the motor angles are measured. Prints the
final state's norm and the median sample time as JSON.
"""

import argparse
import json

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

import drake_ofnmpc as of

K, K_X = 50.0, 10.0  # own and cross spring [N·m/rad]; unit inertias, g/l = 9.81


def cross_coupled(X, u):
    q, qd, th, thd = X[0:2], X[2:4], X[4:6], X[6:8]
    qdd = [-9.81 * np.sin(q[i]) + K * (th[i] - q[i]) + K_X * (th[1 - i] - q[i])
           for i in range(2)]  # fmt: skip
    thdd = [u[i] - K * (th[i] - q[i]) - K_X * (th[i] - q[1 - i]) for i in range(2)]
    return np.array([*qd, *qdd, *thd, *thdd])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=3.0)
    args = p.parse_args(argv)
    model = of.SystemModel(cross_coupled, n=8, m=2, output=lambda X: [X[4], X[5]])
    ctrl = of.ControllerConfig(
        Q=(8 * np.eye(8)).tolist(), R=(0.35 * np.eye(2)).tolist(), Tp=0.2, N=20,
        delta=0.01, u_max=20.0, x_max=[1.5, 1.5, 5, 5, 1.5, 1.5, 5, 5],
        terminal_set="ellipsoid", mode="rti",
    )  # fmt: skip
    obs = of.ObserverConfig(e=0.01, alpha=[15.0, 6.0], beta=[12.0, 14.0, 1.0],
                         sat_sigma=100.0, initial_estimate=[0.0] * 10)  # fmt: skip
    builder = DiagramBuilder()  # plant.y → observer → X̂ → NMPC → plant.u
    loop = of.add_closed_loop(
        builder,
        model.plant(),
        of.NmpcController(ctrl, model.prediction_model()),
        of.SymbolicExtendedHighGainObserver(model.normal_form(), obs),
    )
    log = LogVectorOutput(loop["plant"].get_output_port_state(), builder, ctrl.delta)
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="radau3", accuracy=5e-6, max_step_size=0.01),
        simulator,
    )
    context = simulator.get_mutable_context()
    loop["plant"].GetMyMutableContextFromRoot(context).SetContinuousState(
        [0.4, -0.3, 0, 0, 0.4, -0.3, 0, 0]
    )
    simulator.Initialize()
    of.restart_at_samples(simulator, ctrl.delta, args.duration)  # stiff observer
    X = log.FindLog(context).data()
    walls = [r.wall_s * 1e3 for r in loop["controller"].solve_log(context)]
    out = {"final_norm": float(np.linalg.norm(X[:, -1])),
           "sample_ms_median": float(np.median(walls))}  # fmt: skip
    print(json.dumps(out))
    return 0 if out["final_norm"] < 0.05 else 3


if __name__ == "__main__":
    raise SystemExit(main())
