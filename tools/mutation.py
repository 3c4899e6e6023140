"""Mutation testing with cosmic-ray, module by module (opt-in: `.ci/mutation`).

    python tools/mutation.py [--modules NAME ...] [--workdir DIR] [--out docs/mutation.md]

For each module of MODULES, cosmic-ray (a maintained mutation-testing tool)
applies each of its mutation operators at every place it can, one mutant
at a time, and runs that module's tests (the fast tests of its block,
`-x`: the first failure kills the mutant). It works on a copy of the
repository (`--workdir`, default a fresh temporary clone of this checkout's
HEAD), never on this tree. The report lists, per module, the mutants
killed, survived and timed out, and every survivor (operator, line, the
mutated code) for triage in docs/mutation-triage.md.

This complements tools/mutants.py: those are hand-written domain
mutants (a misprinted sign, a dropped penalty); these are every
mechanical mutation cosmic-ray can make.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

MODULES = {
    "validation": (
        "drake_ofnmpc/validation.py",
        ["tests/test_validation.py", "tests/test_schema.py", "tests/test_bad_input.py"],
    ),
    "verdicts": (
        "drake_ofnmpc/studies/verdicts.py",
        ["tests/test_verdicts.py", "tests/test_roa.py"],
    ),
    "observer_config": (
        "drake_ofnmpc/estimation/config.py",
        ["tests/test_schema.py", "tests/test_bad_input.py", "tests/test_observer.py"],
    ),
    "observer": ("drake_ofnmpc/estimation/observer.py", ["tests/test_observer.py"]),
    "held_noise": (
        "drake_ofnmpc/estimation/held_noise.py",
        ["tests/test_held_noise.py"],
    ),
    "controller_config": (
        "drake_ofnmpc/control/config.py",
        ["tests/test_schema.py", "tests/test_bad_input.py", "tests/test_controller.py"],
    ),
    "controller": (
        "drake_ofnmpc/control/controller.py",
        [
            "tests/test_controller.py",
            "tests/test_faults.py",
            "tests/test_reference_controller.py",
        ],
    ),
    "dense_qp": (
        "drake_ofnmpc/control/dense_qp.py",
        ["tests/test_dense_qp.py", "tests/test_sqp.py"],
    ),
    "sqp": (
        "drake_ofnmpc/control/sqp.py",
        [
            "tests/test_sqp.py",
            "tests/test_controller.py",
            "tests/test_reference_controller.py",
        ],
    ),
    "terminal": ("drake_ofnmpc/control/terminal.py", ["tests/test_terminal.py"]),
    "transcription": (
        "drake_ofnmpc/control/transcription.py",
        ["tests/test_transcription.py", "tests/test_reference_controller.py"],
    ),
    "prediction": (
        "drake_ofnmpc/control/prediction.py",
        ["tests/test_transcription.py"],
    ),
    "sweep": (
        "drake_ofnmpc/studies/sweep.py",
        ["tests/test_plan.py", "tests/test_cli.py"],
    ),
    "cases": (
        "drake_ofnmpc/studies/cases.py",
        ["tests/test_case_keys.py", "tests/test_outdir.py", "tests/test_plan.py"],
    ),
    "engine": (
        "drake_ofnmpc/studies/engine.py",
        ["tests/test_engine.py", "tests/test_outdir.py"],
    ),
    "analysis": (
        "drake_ofnmpc/studies/analysis.py",
        ["tests/test_state_feedback.py", "tests/test_cli.py"],
    ),
    "roa": ("drake_ofnmpc/studies/roa.py", ["tests/test_roa.py"]),
    "montecarlo": (
        "drake_ofnmpc/studies/montecarlo.py",
        ["tests/test_montecarlo.py", "tests/test_plants.py"],
    ),
    "plants": ("drake_ofnmpc/systems/plants.py", ["tests/test_plants.py"]),
}
"""module name -> (file, the tests of its block)."""


def _config(path: Path, module_file: str, tests: list[str], timeout: float) -> None:
    cmd = " ".join(
        [
            sys.executable,
            "-m",
            "pytest",
            "-x",
            "-q",
            "-p",
            "no:cacheprovider",
            "-p",
            "no:randomly",
            "-m",
            "'not slow'",
            *tests,
        ]
    )
    path.write_text(
        "[cosmic-ray]\n"
        f'module-path = "{module_file}"\n'
        f"timeout = {timeout}\n"
        "excluded-modules = []\n"
        f'test-command = "{cmd}"\n'
        "\n[cosmic-ray.distributor]\n"
        'name = "local"\n'
    )


def run_module(name, work: Path, timeout: float) -> dict:
    module_file, tests = MODULES[name]
    cfg, session = work / f"cr-{name}.toml", work / f"cr-{name}.sqlite"
    _config(cfg, module_file, tests, timeout)
    # No bytecode: a mutant of the same size written within the same second
    # as the file it replaces would otherwise run from the stale .pyc
    # (Python checks a source's mtime to the second, and its size), and
    # survive without being tested.
    env = dict(os.environ, PYTHONPATH=str(work), PYTHONDONTWRITEBYTECODE="1")
    for cache in work.rglob("__pycache__"):
        shutil.rmtree(cache, ignore_errors=True)
    t0 = time.time()
    subprocess.run(
        ["cosmic-ray", "init", str(cfg), str(session)], cwd=work, env=env, check=True
    )
    subprocess.run(
        ["cosmic-ray", "exec", str(cfg), str(session)], cwd=work, env=env, check=True
    )
    dump = subprocess.run(
        ["cosmic-ray", "dump", str(session)],
        cwd=work,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    counts = {"killed": 0, "survived": 0, "incompetent": 0, "timeout": 0}
    survivors = []
    for line in dump.splitlines():
        item, result = json.loads(line)
        if result is None:
            continue
        outcome = result.get("test_outcome")
        if result.get("worker_outcome") == "timeout":
            counts["timeout"] += 1
        elif outcome in counts:
            counts[outcome] += 1
        if outcome == "survived":
            m = item["mutations"][0]
            survivors.append(
                {
                    "operator": m["operator_name"],
                    "occurrence": m["occurrence"],
                    "line": m["start_pos"][0],
                    "diff": result.get("diff", ""),
                }
            )
    return {
        "module": module_file,
        "tests": tests,
        "wall_s": time.time() - t0,
        **counts,
        "survivors": survivors,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--modules", nargs="+", default=list(MODULES), choices=list(MODULES))
    p.add_argument(
        "--workdir", default=None, help="a clone to mutate (default: a fresh one)"
    )
    p.add_argument("--timeout", type=float, default=300.0, help="seconds per mutant")
    p.add_argument("--out", default="docs/mutation.json")
    args = p.parse_args(argv)
    if args.workdir:
        work = Path(args.workdir).resolve()
    else:
        work = Path(tempfile.mkdtemp(prefix="ofnmpc-mutation-")) / "repo"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(work)], check=True)
    results = []
    for name in args.modules:
        r = run_module(name, work, args.timeout)
        results.append(r)
        print(
            f"{name}: {r['killed']} killed, {r['survived']} survived, "
            f"{r['timeout']} timed out, {r['incompetent']} incompetent, "
            f"{r['wall_s']:.0f} s",
            flush=True,
        )
    Path(args.out).write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
