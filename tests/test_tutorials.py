"""The tutorials of the documentation site run as scripts, the way a
reader downloads them: each of docs/gallery/tutorial_*.py in a fresh
interpreter, outside the source tree, with a non-interactive matplotlib.
(`.ci/docs` also runs them inside Sphinx; this keeps them working in the
default suite, where Sphinx is not installed.)"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = sorted((ROOT / "docs" / "gallery").glob("tutorial_*.py"))


def test_there_are_four_tutorials():
    assert [p.stem.split("_", 2)[1] for p in TUTORIALS] == ["1", "2", "3", "4"]


@pytest.mark.parametrize("path", TUTORIALS, ids=lambda p: p.stem)
def test_the_tutorial_runs(path, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    run = subprocess.run(
        [sys.executable, str(path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip(), "a tutorial prints what it found"
    # every regulation tutorial ends inside the report's ball ‖X‖ ≤ 0.05 (its
    # convergence criterion); measured 7e-4, 6e-3 and 2.5e-3
    for line in run.stdout.splitlines():
        if line.startswith("‖X("):
            assert float(line.rsplit("=", 1)[1]) < 0.05, line
