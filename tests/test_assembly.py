"""One assembly: `add_closed_loop` wires every loop — `build_closed_loop`
(the command line and the studies), `add_output_feedback` and a user's own
diagram — for any plant with `u` and `y` (or `state`) ports.

The closed loops of the built-in scenarios (with noise, faults, a
disturbance and the two-link arm) are those stored in
tests/data/loops_reference.npz before the assembly was restructured
(tests/loops_reference.py says how they were made), to 1e-12: the same
systems in the same order, the same connections."""

import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

sys.path.insert(0, str(Path(__file__).resolve().parent))
import loops_reference as ref  # noqa: E402

from drake_ofnmpc import (  # noqa: E402
    ControllerConfig,
    NmpcController,
    SystemModel,
    add_closed_loop,
)

HERE = ref.path().is_file()
STORED = np.load(ref.path() if HERE else sorted(ref.FOLDER.glob("*.npz"))[0])


@pytest.mark.parametrize("name", list(ref.CASES))
def test_the_loops_are_the_stored_ones(name):
    """To 1e-12 where loops were stored on a machine of this one's
    numerics (`loops_reference.fingerprint`). Elsewhere the stored loops
    differ from the ones run here by the loop's own amplification of
    round-off, which is measured here: 10× the change a shift of X(0) by
    1e-15 makes (measured across an Intel AVX-512 and an AMD AVX2 machine:
    0.4-3.4× that change)."""
    got = ref.run(name)
    keys = sorted(k.split("/", 1)[1] for k in STORED.files if k.startswith(name + "/"))
    assert sorted(got) == keys
    moved = None if HERE else ref.run(name, shift=1e-15)
    for k in keys:
        want = STORED[f"{name}/{k}"]
        assert got[k].shape == want.shape, k
        tol = 1e-12 if HERE else max(1e-12, 10 * np.abs(moved[k] - got[k]).max())
        np.testing.assert_allclose(got[k], want, rtol=0, atol=tol, err_msg=k)


def _pendulum(X, u):
    return np.array([X[1], -np.sin(X[0]) - 0.1 * X[1] + u[0]])


def test_add_closed_loop_state_feedback_of_a_plain_model():
    """State feedback of a user's plant through add_closed_loop: the loop
    regulates it, and the controller reads the plant's state (its input
    port is fed, so the first sample's plan starts at X(0))."""
    model = SystemModel(_pendulum, n=2, m=1, name="pendulum")
    cfg = ControllerConfig(
        Q=np.eye(2).tolist(), R=[[1.0]], Tp=1.0, N=10, delta=0.1, u_max=2.0,
        x_max=None, terminal_set="ellipsoid", terminal_box=[1.0, 1.0],
    )  # fmt: skip
    builder = DiagramBuilder()
    loop = add_closed_loop(
        builder, model.plant(), NmpcController(cfg, model.prediction_model())
    )
    assert set(loop) == {"plant", "controller"}
    log = LogVectorOutput(loop["plant"].get_output_port_state(), builder, 0.1)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    loop["plant"].GetMyMutableContextFromRoot(ctx).SetContinuousState([0.5, 0.0])
    sim.AdvanceTo(5.0)
    X = log.FindLog(ctx).data()
    assert np.linalg.norm(X[:, -1]) < 0.05 < np.linalg.norm(X[:, 0])
    first = loop["controller"].solve_log(ctx)[0]
    np.testing.assert_allclose(first.x, [0.5, 0.0], rtol=0, atol=1e-15)


def test_add_closed_loop_refuses_a_plant_without_the_ports_it_needs():
    from pydrake.systems.primitives import ConstantVectorSource

    model = SystemModel(_pendulum, n=2, m=1, name="pendulum")
    cfg = ControllerConfig(
        Q=np.eye(2).tolist(), R=[[1.0]], Tp=1.0, N=10, delta=0.1, u_max=2.0,
        x_max=None, terminal_set="ellipsoid", terminal_box=[1.0, 1.0],
    )  # fmt: skip
    with pytest.raises(ValueError, match="no input port 'u'"):
        add_closed_loop(
            DiagramBuilder(),
            ConstantVectorSource([0.0]),
            NmpcController(cfg, model.prediction_model()),
        )
