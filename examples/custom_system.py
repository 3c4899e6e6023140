"""Bring your own system: a cart-pole under state-feedback NMPC, from scratch.

    python examples/custom_system.py [--duration 4] [--mode rti]

The dynamics are written once, with numpy functions (they are evaluated on
floats, AutoDiffXd and symbolic expressions); `SystemModel` derives the
vectorised f and Jacobians for the fast SQP/RTI path and the plant as a
Drake system. The pole is upright at θ = 0, so the origin is the
equilibrium the controller regulates to.
"""

import argparse
import json

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_ofnmpc import ControllerConfig, NmpcController, SystemModel


def cart_pole(X, u, mc=1.0, mp=0.1, l=0.5, g=9.81):
    """X = (cart position, pole angle from upright, their rates); u = force."""
    _x, th, xd, thd = X[0], X[1], X[2], X[3]  # the force acts on the cart
    s, c = np.sin(th), np.cos(th)
    den = mc + mp * s * s
    xdd = (u[0] + mp * s * l * thd * thd - mp * g * s * c) / den
    thdd = (-u[0] * c - mp * l * thd * thd * c * s + (mc + mp) * g * s) / (l * den)
    return np.array([xd, thd, xdd, thdd])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=4.0)
    p.add_argument("--mode", default="rti", choices=["converged", "rti", "sqp"])
    args = p.parse_args(argv)

    model = SystemModel(cart_pole, n=4, m=1, name="cart_pole")
    config = ControllerConfig(
        Q=np.diag([1.0, 10.0, 0.1, 0.1]).tolist(),
        R=[[0.1]],
        Tp=1.0,
        N=25,
        delta=0.04,
        u_max=10.0,
        x_max=[2.0, 1.0, 5.0, 10.0],
        terminal_set="ellipsoid",
        mode=args.mode,
    )
    builder = DiagramBuilder()
    plant = builder.AddSystem(model.plant())
    nmpc = builder.AddSystem(NmpcController(config, model.prediction_model()))
    builder.Connect(plant.get_output_port(0), nmpc.get_input_port_estimated_state())
    builder.Connect(nmpc.get_output_port_control(), plant.get_input_port(0))
    logger = LogVectorOutput(plant.get_output_port(0), builder, config.delta)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.GetMyMutableContextFromRoot(context).SetContinuousState([0.5, 0.3, 0.0, 0.0])
    simulator.AdvanceTo(args.duration)

    X = logger.FindLog(context).data().T
    walls = np.array([r.wall_s for r in nmpc.solve_log]) * 1e3
    print(
        json.dumps(
            {
                "final_state": X[-1].round(6).tolist(),
                "max_abs_angle": float(np.abs(X[:, 1]).max()),
                "sample_ms_median": float(np.median(walls)),
                "all_succeeded": bool(all(r.diagnostics[0] for r in nmpc.solve_log)),
            },
            indent=2,
        )
    )
    return 0 if np.linalg.norm(X[-1]) < 0.05 else 3


if __name__ == "__main__":
    raise SystemExit(main())
