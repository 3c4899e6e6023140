"""Bring your own system, from scratch: a cart-pole under state-feedback
NMPC, and a relative-degree-3 system of the class under output feedback.

    python examples/custom_system.py [--loop state|output] [--mode rti] [--time-budget S]

The dynamics are written once, with numpy functions (they are evaluated on
floats, AutoDiffXd and symbolic expressions); `SystemModel` derives the
vectorised f and Jacobians for the fast SQP/RTI path, the plant as a Drake
system and, for output feedback, the observer's normal form. The origin is
the equilibrium the controller regulates to (the cart-pole's pole upright).
"""

import argparse
import json

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_ofnmpc import (
    ControllerConfig,
    NmpcController,
    ObserverConfig,
    SystemModel,
    add_closed_loop,
    add_output_feedback,
    restart_at_samples,
)


def cart_pole(X, u, mc=1.0, mp=0.1, l=0.5, g=9.81):
    """X = (cart position, pole angle from upright, their rates); u = force."""
    _x, th, xd, thd = X[0], X[1], X[2], X[3]  # the force acts on the cart
    s, c = np.sin(th), np.cos(th)
    den = mc + mp * s * s
    xdd = (u[0] + mp * s * l * thd * thd - mp * g * s * c) / den
    thdd = (-u[0] * c - mp * l * thd * thd * c * s + (mc + mp) * g * s) / (l * den)
    return np.array([xd, thd, xdd, thdd])


CART_POLE_CONTROLLER = dict(
    Q=np.diag([1.0, 10.0, 0.1, 0.1]).tolist(),
    R=[[0.1]],
    Tp=1.0,
    N=25,
    delta=0.04,
    u_max=10.0,
    x_max=[2.0, 1.0, 5.0, 10.0],
    terminal_set="ellipsoid",
)


def chain3(X, u):
    """Relative degree 3 from u to y = x1, internal state (z1, z2):
    z1' = z2, z2' = φ(z, x), x1' = x2, x2' = x3, x3' = c_σ z1 + a(x, u)."""
    z1, z2, x1, x2, x3 = X[0], X[1], X[2], X[3], X[4]
    return np.array([z2, -np.sin(z1) - (z1 - x1), x2, x3, (z1 - x1) - x3 + u[0]])


def output_feedback(mode: str, duration: float, time_budget=None) -> dict:
    model = SystemModel(chain3, n=5, m=1, output=lambda X: [X[2]], name="chain3")
    config = ControllerConfig(
        Q=np.eye(5).tolist(),
        R=[[0.1]],
        Tp=1.0,
        N=20,
        delta=0.05,
        u_max=10.0,
        x_max=[3.0] * 5,
        terminal_set="ellipsoid",
        mode=mode,
        time_budget=time_budget,
    )
    observer = ObserverConfig(  # r = 3: four EHGO gains, (s + 1)^4
        e=0.05, beta=[4.0, 6.0, 4.0, 1.0], initial_estimate=[0.0] * 6, sat_sigma=20.0
    )
    builder = DiagramBuilder()
    loop = add_output_feedback(builder, model, config, observer)
    logger = LogVectorOutput(
        loop["plant"].get_output_port_state(), builder, config.delta
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="radau3", accuracy=1e-6, max_step_size=0.01),
        simulator,
    )
    context = simulator.get_mutable_context()
    loop["plant"].GetMyMutableContextFromRoot(context).SetContinuousState(
        [0.3, 0.0, 0.2, 0.0, 0.0]
    )
    obs = loop["observer"]
    obs.set_observer_state(
        obs.GetMyMutableContextFromRoot(context), observer.initial_estimate
    )
    simulator.Initialize()
    restart_at_samples(simulator, config.delta, duration)  # stiff observer
    return logger.FindLog(context).data().T, loop["controller"].solve_log(context)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--loop", default="state", choices=["state", "output"])
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--mode", default="rti", choices=["converged", "rti", "sqp"])
    p.add_argument(
        "--time-budget",
        type=float,
        default=None,
        help="wall-clock budget of a sample [s] (default: δ in rti and sqp)",
    )
    args = p.parse_args(argv)
    if args.loop == "output":
        X, log = output_feedback(args.mode, args.duration or 10.0, args.time_budget)
        return report(X, log)
    args.duration = args.duration or 4.0

    model = SystemModel(cart_pole, n=4, m=1, name="cart_pole")
    config = ControllerConfig(
        **CART_POLE_CONTROLLER, mode=args.mode, time_budget=args.time_budget
    )
    builder = DiagramBuilder()
    loop = add_closed_loop(
        builder, model.plant(), NmpcController(config, model.prediction_model())
    )
    plant, nmpc = loop["plant"], loop["controller"]
    logger = LogVectorOutput(plant.get_output_port_state(), builder, config.delta)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.GetMyMutableContextFromRoot(context).SetContinuousState([0.5, 0.3, 0.0, 0.0])
    simulator.AdvanceTo(args.duration)

    return report(logger.FindLog(context).data().T, nmpc.solve_log(context))


def report(X, log) -> int:
    walls = np.array([r.wall_s for r in log]) * 1e3
    summary = {
        "final_state": X[-1].round(6).tolist(),
        "final_norm": float(np.linalg.norm(X[-1])),
        "sample_ms_median": float(np.median(walls)),
        "all_succeeded": bool(all(r.diagnostics[0] for r in log)),
    }
    print(json.dumps(summary, indent=2))
    return 0 if summary["final_norm"] < 0.05 else 3


if __name__ == "__main__":
    raise SystemExit(main())
