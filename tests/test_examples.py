import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(script, tmp_path, *args):
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / script),
            "--out",
            str(tmp_path),
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    return out


@pytest.mark.slow
def test_state_feedback_example(tmp_path):
    out = run("state_feedback.py", tmp_path, "--duration", "0.3")
    assert out.returncode == 0, out.stderr
    for f in (
        "rotor_angle.png",
        "torque.png",
        "link_angle.png",
        "feasibility.png",
        "trajectory.csv",
        "summary.json",
        "scenario.yaml",
    ):
        assert (tmp_path / f).stat().st_size > 0
    with open(tmp_path / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "z1", "z2", "x1", "x2", "u", "status"]
    assert len(rows) - 1 == 31  # the samples 0, 0.01, ..., 0.3
    s = json.loads((tmp_path / "summary.json").read_text())
    for k in (
        "settling_time_s",
        "max_abs_u",
        "cost",
        "hard_feasible_from_s",
        "solve_ms_median",
        "solve_ms_p95",
        "solve_ms_max",
        "mode",
        "sim_wall_s",
    ):
        assert k in s
    assert s["status"] == "ok" and s["max_abs_u_plan"] <= 20.0 + 1e-6
    assert s["mode"] == "rti"  # the default: fastest mode meeting the agreement target


@pytest.mark.slow
def test_output_feedback_example(tmp_path):
    out = run("output_feedback.py", tmp_path, "--duration", "0.1")
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "trajectory.csv") as fh:
        header = next(csv.reader(fh))
    assert header == [
        "t",
        "z1",
        "z2",
        "x1",
        "x2",
        "u",
        "status",
        "zh1",
        "zh2",
        "xh1",
        "xh2",
        "sigmah",
        "z1_sf",
        "z2_sf",
        "x1_sf",
        "x2_sf",
        "u_sf",
    ]
    s = json.loads((tmp_path / "summary.json").read_text())
    for k in (
        "max_err_vs_sf_after_0.5s",
        "max_err_vs_sf_after_2s",
        "max_err_vs_sf_after_4s",
        "peak_raw_estimate",
        "settling_time_s",
    ):
        assert k in s
    for f in ("error_link_angle.png", "error_rotor_angle.png", "estimation_error.png"):
        assert (tmp_path / f).exists()


def test_bad_arguments_exit_2(tmp_path):
    out = run("state_feedback.py", tmp_path, "--set", "controller.N=0")
    assert out.returncode == 2 and "ControllerConfig.N = 0" in out.stderr


def test_mimo_example(tmp_path):
    """examples/mimo_system.py: a user's m = 2 system with a non-diagonal
    C_σ under output feedback through add_closed_loop, ≤ 60 lines of code;
    it ends inside the report's ball ‖X‖ ≤ 0.05 (measured 6e-3 at 3 s)."""
    src = (ROOT / "examples" / "mimo_system.py").read_text().splitlines()
    code = [s for s in src if s.strip() and not s.strip().startswith("#")]
    assert len(code) <= 60, len(code)
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "mimo_system.py")],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout)["final_norm"] < 0.05
