"""Solver options checked against each solver's own option list at load
(`control/solver_options.py`), Ipopt never on stdout, and no files left
outside --out."""

import json
import os
import subprocess
import sys

import pytest

from drake_ofnmpc import load_scenario
from drake_ofnmpc.control.solver_options import ipopt_option_table

IPOPT = ["controller.mode=converged", "controller.solver=ipopt"]


def ipopt_set(options: dict) -> list[str]:
    return [*IPOPT, f"controller.solver_options={json.dumps(options)}"]


@pytest.mark.parametrize(
    "options, needle",
    [
        ({"max_iter": -1}, "solver_options.max_iter = -1: must be in [0, inf]"),
        ({"max_iter": 2.5}, "solver_options.max_iter = 2.5: must be an integer"),
        ({"tol": "abc"}, "solver_options.tol = 'abc': must be a finite number"),
        ({"tol": 0}, "solver_options.tol = 0: must be in (0, inf]"),
        ({"maxiter": 10}, "Ipopt has no option 'maxiter'"),
        ({"mu_strategy": "fast"}, "must be one of monotone, adaptive"),
        ({"print_level": 13}, "print_level = 13: must be in [0, 12]"),
    ],
)
def test_ipopt_options_refused_at_load(options, needle):
    with pytest.raises(ValueError) as err:
        load_scenario("state_feedback", ipopt_set(options))
    assert f"ControllerConfig.{needle}" in str(err.value) or needle in str(err.value)
    assert "ControllerConfig.solver_options" in str(err.value)


def test_ipopt_options_it_documents_are_accepted():
    s = load_scenario(
        "state_feedback",
        ipopt_set({"max_iter": 50, "tol": 1e-7, "mu_strategy": "adaptive"}),
    )
    assert s.controller.solver_options["max_iter"] == 50


def test_the_option_table_is_ipopts_own():
    """Read from Ipopt: the ranges Ipopt's documentation states."""
    t = ipopt_option_table()
    assert len(t) > 150  # measured 215 with the advanced options
    assert t["max_iter"][0] == "integer" and t["max_iter"][1] == (0.0, False)
    assert t["tol"][0] == "real" and t["tol"][1] == (0.0, True)
    assert t["print_level"][2] == (12.0, False)


@pytest.mark.parametrize(
    "mode, options, needle",
    [
        ("rti", {"bogus": 1}, "not recognized: bogus"),
        ("rti", {"max_iter": -1}, "non-negative value"),
        ("converged", {"bogus": 1}, "not recognized: bogus"),
    ],
)
def test_qp_and_nlopt_options_refused_with_the_solvers_words(mode, options, needle):
    extra = ["controller.solver=nlopt"] if mode == "converged" else []
    with pytest.raises(ValueError, match=needle):
        load_scenario(
            "state_feedback",
            [
                f"controller.mode={mode}",
                *extra,
                f"controller.solver_options={json.dumps(options)}",
            ],
        )


def test_ipopt_writes_nothing_to_stdout_and_no_temp_files(tmp_path):
    """A run with Ipopt at print_level 5: stdout is only the summary JSON,
    and the system temp folder gains no file of ours."""
    env = dict(os.environ, TMPDIR=str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    sets = ipopt_set({"print_level": 5}) + ["duration=0.03"]
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "drake_ofnmpc",
            "run",
            "--scenario",
            "state_feedback",
            *[a for s in sets for a in ("--set", s)],
            "--out",
            str(tmp_path / "o"),
            "--no-animation",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["solver"] == "ipopt"
    assert list((tmp_path / "tmp").iterdir()) == []
