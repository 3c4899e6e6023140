import numpy as np
import pytest

from drake_ofnmpc import ManipulatorParams
from drake_ofnmpc.sqp import SqpSolver
from drake_ofnmpc.terminal import compute_terminal_ingredients
from drake_ofnmpc.transcription import MultipleShootingOCP, PredictionModel, TerminalSet

MODEL = PredictionModel.for_manipulator(ManipulatorParams())


@pytest.mark.parametrize("kind", ["box", "ellipsoid", "none"])
@pytest.mark.parametrize("x0", [[0.9, 0.0, 0.9, 0.0], [0.2, -0.3, 0.1, 0.4]])
def test_sqp_agrees_with_ipopt(kind, x0):
    ti = compute_terminal_ingredients(MODEL, np.eye(4), [[1.0]], 20.0, [1.5] * 4)
    term = {
        "box": TerminalSet("box", box=np.array([0.5, 1.0, 0.5, 1.0])),
        "ellipsoid": TerminalSet("ellipsoid", P=ti.P, alpha=ti.alpha),
        "none": TerminalSet(),
    }[kind]
    ocp = MultipleShootingOCP(
        MODEL, np.eye(4), [[1.0]], 0.2, 20, 20.0, [1.5] * 4, term, ti.P
    )
    x0 = np.array(x0)
    ip = ocp.solve(x0)
    sq = SqpSolver(ocp).solve(x0, None, 50, 1e-9)
    assert ip.success and sq.success and sq.status == "converged"
    assert sq.max_defect < 1e-9
    # Both are KKT points of the same NLP: inputs agree to solver tolerance
    # (Ipopt tol 1e-8 on a problem scaled by the 1e4 slack weight).
    np.testing.assert_allclose(sq.U, ip.U, atol=2e-3)
    np.testing.assert_allclose(sq.cost, ip.cost, rtol=1e-5, atol=1e-6)


def test_rti_step_from_converged_plan_stays_converged():
    ocp = MultipleShootingOCP(
        MODEL,
        np.eye(4),
        [[1.0]],
        0.2,
        20,
        20.0,
        [1.5] * 4,
        TerminalSet(),
        None,
        build_nlp=False,
    )
    sqp = SqpSolver(ocp)
    x0 = np.array([0.3, 0.0, 0.3, 0.0])
    conv = sqp.solve(x0, None, 50)
    rti = sqp.solve(x0, conv.z, 1)
    assert rti.iterations == 1
    np.testing.assert_allclose(rti.U, conv.U, atol=1e-8)
