"""`ofnmpc run`'s set-up: the wall time of a run that simulates one sample,
so that almost all of it is loading, validating and building.

    python benchmarks/run_setup.py [--rounds 5] [--before PATH] [--out docs/benchmarks]

Each round runs, in a fresh process, `ofnmpc run --scenario S --set
duration=δ --no-animation` for each built-in output-feedback scenario (the
closed loop and its state-feedback twin are built; one controller sample
each). With `--before PATH` (another checkout of the package, e.g. an
earlier commit in a `git worktree`) the same commands run from it too,
alternating with this tree's in every round, so that a loaded machine
slows both alike: the table gives median, p95 and max per scenario and
tree, and the ratio of the medians. The processes start cold (Python,
pydrake and the package imported, the models' symbolic derivatives and the
terminal certificate computed): what a user waits for at every run.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from drake_ofnmpc.provenance import header

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = {"output_feedback": 0.01, "two_link_output_feedback": 0.01}
"""Scenario -> its δ: one sample of each."""


def _one(tree: Path, scenario: str, delta: float, tmp: Path) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    argv = [sys.executable, "-m", "drake_ofnmpc", "run", "--scenario", scenario]
    argv += ["--set", f"duration={delta}", "--no-animation", "--force"]
    argv += ["--out", str(tmp / "run")]
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, capture_output=True, cwd=tmp)
    return time.perf_counter() - t0


def _commit(tree: Path) -> str:
    """The short commit of a checkout (with "+dirty" if it has changes)."""
    git = ["git", "-C", str(tree)]
    head = subprocess.run(
        [*git, "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True
    )
    if head.returncode != 0:
        return "unknown"
    dirty = subprocess.run(
        [*git, "status", "--porcelain"], capture_output=True, text=True
    )
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def _stats(v):
    v = sorted(v)
    p95 = v[min(len(v) - 1, round(0.95 * (len(v) - 1)))]
    return statistics.median(v), p95, v[-1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--before", default=None, help="another checkout to compare")
    p.add_argument("--out", default="docs/benchmarks")
    args = p.parse_args(argv)
    trees = {"this tree": ROOT}
    if args.before:
        trees = {"before": Path(args.before).resolve(), **trees}
    walls = {(t, s): [] for t in trees for s in SCENARIOS}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for r in range(args.rounds):
            for s, delta in SCENARIOS.items():
                for t, tree in trees.items():
                    w = _one(tree, s, delta, tmp)
                    walls[t, s].append(w)
                    print(f"round {r}: {s}, {t}: {w:.2f} s", flush=True)
    commits = ", ".join(f"{t}: commit {_commit(tree)}" for t, tree in trees.items())
    lines = [
        header(),
        "",
        "`ofnmpc run` of one sample (`--set duration=δ --no-animation`), each in a "
        "fresh process: almost all of it is importing, loading and validating "
        "the scenario, building the closed loop and its state-feedback twin "
        "(the models' symbolic derivatives, the terminal certificate) and "
        f"writing the files. {args.rounds} rounds"
        + (", the two trees alternating in each" if args.before else "")
        + f" ({commits}).",
        "",
        "| scenario | tree | median [s] | p95 [s] | max [s] |"
        + (" median / before |" if args.before else ""),
        "|---|---|---|---|---|" + ("---|" if args.before else ""),
    ]
    for s in SCENARIOS:
        base = statistics.median(walls["before", s]) if args.before else None
        for t in trees:
            med, p95, mx = _stats(walls[t, s])
            row = f"| {s} | {t} | {med:.2f} | {p95:.2f} | {mx:.2f} |"
            if base is not None:
                row += f" {med / base:.2f} |"
            lines.append(row)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "run_setup.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
