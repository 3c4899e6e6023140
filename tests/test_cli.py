import csv
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from drake_ofnmpc import load_scenario
from drake_ofnmpc.cli import main
from drake_ofnmpc.studies.cases import run_case
from drake_ofnmpc.studies.sweep import read_table


def test_run_writes_files_that_load_back(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "run",
            "--scenario",
            "output_feedback",
            "--set",
            "duration=0.05",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    for f in (
        "trajectory.csv",
        "trajectory.npz",
        "summary.json",
        "scenario.yaml",
        "rotor_angle.png",
        "torque.png",
        "error_link_angle.png",
    ):
        assert (out / f).stat().st_size > 0, f
    assert not any(p.name.startswith(".partial") for p in out.iterdir())
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"] == "output_feedback" and "max_err_vs_sf_after_0.5s" in s
    z = np.load(out / "trajectory.npz")
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:6] == ["t", "z1", "z2", "x1", "x2", "u"]
    np.testing.assert_allclose(
        np.array(rows[1:], float)[:, 1:5], z["X"], rtol=0, atol=1e-9
    )
    again = load_scenario(str(out / "scenario.yaml"))
    assert again.duration == 0.05 and again.observer.e == 0.01


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["run", "--scenario", "nosuch"], "nosuch"),
        (["run", "--set", "controller.foo=1"], "controller.foo"),
        (["run", "--set", "observer.e=-1"], "ObserverConfig.e"),
        (["sweep", "--grid", "observer.e=0.01,-2"], "ObserverConfig.e"),
        (["sweep", "--grid", "nokey=1,2"], "nokey"),
        (["sweep", "--grid", "observer.e"], "key=v1,v2"),
    ],
)
def test_bad_arguments_exit_2(argv, needle, capsys, tmp_path):
    rc = main([*argv, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc = main(["run", "--set", "duration=0.05", "--out", str(blocker / "sub")])
    assert rc == 2 and "not writable" in capsys.readouterr().err


def test_module_entry_point_help():
    out = subprocess.run(
        [sys.executable, "-m", "drake_ofnmpc", "sweep", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0 and "--grid" in out.stdout


def test_tiny_sweep_resumes_and_matches_single_runs(tmp_path, capsys):
    out = tmp_path / "sw"
    argv = [
        "sweep",
        "--scenario",
        "state_feedback",
        "--grid",
        "controller.u_max=15,20",
        "--grid",
        "controller.delta=0.01,0.02",
        "--set",
        "duration=0.1",
        "--out",
        str(out),
        "--jobs",
        "2",
    ]
    assert main(argv) == 0
    table = read_table(out / "sweep.csv")
    assert len(table) == 4
    mtimes = {p.name: p.stat().st_mtime_ns for p in (out / "cases").iterdir()}
    assert main(argv) == 0
    assert {p.name: p.stat().st_mtime_ns for p in (out / "cases").iterdir()} == mtimes
    assert "ofnmpc sweep: 4 cases, 0 failed" in capsys.readouterr().err
    row = next(
        r
        for r in table
        if r["controller.u_max"] == "15" and r["controller.delta"] == "0.02"
    )
    single = run_case(
        "state_feedback",
        [
            "duration=0.1",
            "controller.u_max=15",
            "controller.delta=0.02",
            "controller.N=10",
        ],
    )
    assert float(row["cost"]) == pytest.approx(single["cost"], rel=1e-9)
    assert float(row["max_abs_u"]) == pytest.approx(single["max_abs_u"], rel=1e-9)
    assert (out / "cost.png").exists()


@pytest.mark.slow
def test_reproduce_quick(tmp_path):
    out = tmp_path / "rep"
    env = dict(os.environ)
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "drake_ofnmpc",
            "reproduce",
            "--quick",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert res.returncode == 0, res.stderr
    text = (out / "report.md").read_text()
    for needle in (
        "Table 3.1",
        "Lemma 3.1",
        "Theorems 4.2 and 4.3",
        "Region of attraction, at chapter 4's settings",
        "Region of attraction, at chapter 3's settings",
        "Robustness",
        "Model mismatch",
        "Computation delay",
        "Noise at sensor rates",
        "For the thesis's e = 0.01",
        "MIMO, the two-link flexible-joint arm",
        "The terminal region: certified, falsified, sampled",
    ):
        assert needle in text
    for f in (
        "state_feedback/rotor_angle.png",
        "output_feedback/error_link_angle.png",
        "value_function.png",
        "sweep_e_delta/sweep.csv",
        "roa/state/converged.png",
        "roa/output/roa.csv",
        "roa/chapter3/state/roa.csv",
        "verdicts.json",
        "two_link_output_feedback/estimation_error.png",
        "two_link_sweep_e/sweep.csv",
        "robustness/noise_rate/sweep.csv",
        "terminal/margin.png",
    ):
        assert (out / f).exists(), f
    # the terminal table follows terminal.json: certified ≤ falsified, and
    # each row's re-check word
    for r in json.loads((out / "terminal" / "terminal.json").read_text())["rows"]:
        assert r["alpha_certified"] <= r["alpha_falsified"]
        row = next(ln for ln in text.splitlines() if ln.startswith(f"| {r['label']} |"))
        assert f"| {r['alpha_certified']:.4g} |" in row
        assert ("passes" in row) == r["recheck"]["ok"]
    assert "Figure: terminal/margin.png" in text
    # the verdict words follow verdicts.json (a flipped verdict is caught)
    v = json.loads((out / "verdicts.json").read_text())
    lemma_line = next(ln for ln in text.splitlines() if "thesis's terminal box" in ln)
    assert ("**holds**" in lemma_line) == bool(v["lemma_3_1"]["holds"])
    assert ("**does not hold**" in lemma_line) == (
        not v["lemma_3_1"]["holds"] and v["lemma_3_1"]["intervals_checked"] > 0
    )
    for loop, r in v["roa"].items():
        line = (
            f"{loop} feedback: {r['converged']}/{r['points']} initial states converge"
        )
        assert line in text
    # the results table: each loop beside its twin, run lengths stated
    head = next(ln for ln in text.splitlines() if "(the twin)" in ln)
    assert head.count("|") == 5
    runs = next(ln for ln in text.splitlines() if ln.startswith("| run length [s] |"))
    sf_T, twin_T, of_T = (float(c) for c in runs.strip("|").split("|")[1:])
    assert twin_T == of_T and sf_T > 0
    assert "| samples whose solve took longer than δ |" in text
    # the chapter-3 map's own sentence, in its own section, from its verdict
    r = v["roa_chapter3"]
    ch3 = text.split("at chapter 3's settings", 1)[1].split("\n### ", 1)[0]
    assert f"state feedback: {r['converged']}/{r['points']} initial states" in ch3
    assert "Q = 1 I, R = 1" in ch3 and "Simulated 0.05 s" in ch3
    # the chapter-3 loop with each softening, the one used named
    assert "### Chapter 3 with each softening" in text
    assert "`controller.penalty: component`" in text


def test_progress_is_quiet_off_a_terminal_and_ends_with_one_line(tmp_path, capsys):
    """Off a terminal a study prints no bar, only its final line (cases,
    failures, wall time); on a terminal CaseProgress draws a tqdm bar with
    the counts."""
    import io

    from drake_ofnmpc.progress import CaseProgress

    argv = [
        "sweep",
        "--scenario",
        "state_feedback",
        "--grid",
        "controller.R=[[1.0]],[[2.0]]",
        "--set",
        "duration=0.03",
        "--jobs",
        "1",
        "--out",
        str(tmp_path / "s"),
    ]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ofnmpc sweep: 2 cases, 0 failed, ")

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    bar = CaseProgress("sweep", stream=tty)
    for done in range(4):
        bar(done, 3, None)
    assert "3/3" in tty.getvalue() and "case" in tty.getvalue()
    # off a terminal, a long study prints its counts and ETA every INTERVAL
    # seconds (an injected clock: 10 s per case, 2 of 6 resumed)
    log, now = io.StringIO(), [0.0]
    bar = CaseProgress("roa", stream=log, clock=lambda: now[0])
    for done in range(2, 7):
        bar(done, 6, None)
        now[0] += 10.0 * CaseProgress.INTERVAL / 30.0
    lines = log.getvalue().splitlines()
    assert lines and all(ln.startswith("roa: ") for ln in lines)
    # at 30 s: 5/6 done, 3 cases in 30 s since the first call, 1 to go
    assert "roa: 5/6 cases, 30 s, ETA 10 s" in lines
    assert not any(ln.startswith("roa: 6/6") for ln in lines)  # the end: silent


@pytest.mark.parametrize(
    "name, nu, bound",
    [
        # measured 2.7e-9, 9.4e-9, 3.6e-7 (the run's integration accuracy;
        # one sample late: 0.12, 0.40, 0.40)
        ("state_feedback", 1, 3e-8),
        ("two_link", 2, 1e-7),
        ("output_feedback", 1, 4e-6),
    ],
)
def test_the_input_column_is_the_input_the_plant_received(tmp_path, name, nu, bound):
    """The zero-order hold as the oracle: the plant's equations, written out
    in tests/reference.py and integrated tightly by scipy from each logged
    state with the logged input held, reach the next logged state. An
    input logged one sample early or late, or on another channel, misses
    it by orders of magnitude more than the bound."""
    from reference import thesis_plant, two_link_plant
    from scipy.integrate import solve_ivp

    out = tmp_path / "o"
    argv = ["run", "--scenario", name, "--set", "duration=0.5", "--no-animation"]
    assert main([*argv, "--out", str(out)]) == 0
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    head, A = rows[0], np.array(rows[1:], float)
    ui = [i for i, c in enumerate(head) if c == "u" or re.fullmatch(r"u\d", c)]
    assert len(ui) == nu and ui[0] == 1 + (8 if nu == 2 else 4)
    nx = ui[0] - 1

    def plant(t, x, u):
        return two_link_plant(t, x, u) if nu == 2 else thesis_plant(t, x, u[0])

    worst = 0.0
    for k in range(len(A) - 1):
        sol = solve_ivp(
            plant,
            (A[k, 0], A[k + 1, 0]),
            A[k, 1 : 1 + nx],
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            args=(A[k, ui],),
        )
        worst = max(worst, np.abs(sol.y[:, -1] - A[k + 1, 1 : 1 + nx]).max())
    assert worst < bound, worst
    z = np.load(out / "trajectory.npz")
    np.testing.assert_allclose(A[:-1, ui], z["u_samples"][: len(A) - 1], rtol=1e-11)


def test_version_and_help_show_what_a_user_needs(capsys):
    """--version names ofnmpc's and Drake's versions (from the installed
    metadata); each command's --help shows its defaults."""
    from importlib.metadata import version

    assert main(["--version"]) == 0
    out = capsys.readouterr().out.strip()
    assert out == f"ofnmpc {version('drake_ofnmpc')} (drake {version('drake')})"
    assert main(["sweep", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 0.05)" in text and "(default: output_feedback)" in text
    assert "(default: results/sweep)" in text


def test_run_writes_to_a_folder_named_after_its_scenario(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = ["run", "--scenario", "state_feedback", "--set", "duration=0.02"]
    assert main([*argv, "--no-animation"]) == 0
    err = capsys.readouterr().err
    assert "ofnmpc run: wrote results/state_feedback" in err
    assert "Meshcat listening" not in err
    assert (tmp_path / "results" / "state_feedback" / "summary.json").is_file()
    (tmp_path / "mine.yaml").write_text("name: state_feedback\nduration: 0.02\n")
    assert main(["run", "--scenario", "mine.yaml", "--no-animation"]) == 0
    assert (tmp_path / "results" / "mine" / "summary.json").is_file()


def test_delta_without_n_keeps_the_horizon_and_says_so(tmp_path, capsys):
    """`--set controller.delta=0.02` alone: N = Tp/δ = 10 (Tp = 0.2 kept),
    said on stderr; with controller.N given, N is the user's (20: δ is then
    two intervals); the same rule as a sweep over δ, which also respects a
    fixed N."""
    import yaml_tags

    def n_of(folder):
        return yaml_tags.load((folder / "scenario.yaml").read_text())["controller"]

    def run(folder, *sets):
        argv = ["run", "--scenario", "state_feedback", "--set", "duration=0.03"]
        for kv in sets:
            argv += ["--set", kv]
        return main([*argv, "--out", str(folder)])

    a = tmp_path / "a"
    assert run(a, "controller.delta=0.02") == 0
    c = n_of(a)
    assert (c["delta"], c["N"], c["Tp"]) == (0.02, 10, 0.2)
    assert "N = Tp/δ = 10" in capsys.readouterr().err
    b = tmp_path / "b"
    assert run(b, "controller.delta=0.02", "controller.N=20") == 0
    assert n_of(b)["N"] == 20 and "N = Tp/δ" not in capsys.readouterr().err
    from drake_ofnmpc.studies.sweep import expand

    kept = expand("state_feedback", ["controller.N=20"], {"controller.delta": [0.02]})
    assert "controller.N=10" not in kept[0]["overrides"]
    ruled = expand("state_feedback", [], {"controller.delta": [0.02]})
    assert ruled[0]["overrides"][-1] == "controller.N=10"


def test_reproduce_refuses_quick_with_full(tmp_path):
    """--quick and --full contradict each other: exit 2, nothing written."""
    out = tmp_path / "rep"
    assert main(["reproduce", "--quick", "--full", "--out", str(out)]) == 2
    assert not out.exists()


def test_the_full_noise_grid_holds_the_default_and_more():
    """`--full` runs the default noise grids and the cases they leave out
    (e = 0.005 in both, σ = 1e-4 at sensor rates); everything else is the
    default's."""
    from drake_ofnmpc.studies.robustness import COMPLETE, FULL

    grown = ("e", "rate_e", "rate_noise")
    for k in grown:
        assert set(FULL[k]) < set(COMPLETE[k])
    assert 0.005 in COMPLETE["e"] and 0.005 in COMPLETE["rate_e"]
    assert 1e-4 in COMPLETE["rate_noise"]
    assert {k: v for k, v in COMPLETE.items() if k not in grown} == {
        k: v for k, v in FULL.items() if k not in grown
    }


def test_a_run_validates_once_and_builds_its_loops_once(tmp_path, monkeypatch):
    """`ofnmpc run` of an output-feedback scenario: the scenario validated
    once, the closed loop built once (the check before staging is the run's
    loop) and its state-feedback twin once, the terminal ingredients
    computed at most once (the twin's controller shares them; a cache may
    hold them already)."""
    import drake_ofnmpc.control.controller as C
    import drake_ofnmpc.systems.diagrams as D
    from drake_ofnmpc.systems.scenario import Scenario

    calls = {"validate": 0, "build": 0, "terminal": 0}

    def counting(key, fn):
        def wrapper(*a, **k):
            calls[key] += 1
            return fn(*a, **k)

        return wrapper

    monkeypatch.setattr(Scenario, "validate", counting("validate", Scenario.validate))
    monkeypatch.setattr(D, "build_closed_loop", counting("build", D.build_closed_loop))
    monkeypatch.setattr(
        C,
        "compute_terminal_ingredients",
        counting("terminal", C.compute_terminal_ingredients),
    )
    argv = ["run", "--set", "duration=0.03", "--no-animation", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert calls["validate"] == 1 and calls["build"] == 2 and calls["terminal"] <= 1
