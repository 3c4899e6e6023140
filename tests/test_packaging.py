"""The wheel: what `pip wheel .` builds holds every module and the package
data, and the command line and an example run from it alone, outside the
source tree (the installed copy, not the checkout, is what a user gets)."""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "drake_ofnmpc"


@pytest.fixture(scope="module")
def wheel_site(tmp_path_factory):
    """(the wheel, a folder with the wheel installed alone in it)."""
    tmp = tmp_path_factory.mktemp("wheel")
    # built from a copy: setuptools writes build/ and *.egg-info next to the
    # sources, and two test workers must not share them
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(
        PKG, src / "drake_ofnmpc", ignore=shutil.ignore_patterns("__pycache__")
    )
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps",
         "--no-build-isolation", "-w", str(tmp / "dist"), "-q"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr[-2000:]
    (whl,) = (tmp / "dist").glob("drake_ofnmpc-*.whl")
    site = tmp / "site"
    inst = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
         str(site), str(whl)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert inst.returncode == 0, inst.stderr[-2000:]
    return whl, site


def _env(site):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(site)  # ahead of the editable checkout
    return env


@pytest.mark.slow
def test_the_wheel_holds_every_module_the_sdf_files_and_the_scenarios(wheel_site):
    whl, _ = wheel_site
    names = set(zipfile.ZipFile(whl).namelist())
    modules = {p.relative_to(ROOT).as_posix() for p in PKG.rglob("*.py")}
    sdf = {p.relative_to(ROOT).as_posix() for p in PKG.rglob("*.sdf")}
    yaml = {p.relative_to(ROOT).as_posix() for p in PKG.rglob("*.yaml")}
    assert len(yaml) == 5, yaml  # the built-in scenarios
    assert sdf and modules and not (modules | sdf | yaml) - names
    assert not any(n.startswith(("tests/", "benchmarks/")) for n in names)
    meta = next(n for n in names if n.endswith(".dist-info/METADATA"))
    text = zipfile.ZipFile(whl).read(meta).decode()
    assert "License-Expression: BSD-3-Clause" in text


@pytest.mark.slow
def test_the_command_line_and_an_example_run_from_the_wheel(wheel_site, tmp_path):
    """`python -m drake_ofnmpc run --set duration=0.2` (the two-link arm,
    whose animation reads the SDF files) and the output-feedback example,
    with the wheel's copy of the package first on the path and
    the working folder outside the checkout: the package imported is the
    wheel's, and both write their results."""
    _, site = wheel_site
    env = _env(site)
    where = subprocess.run(
        [sys.executable, "-c", "import drake_ofnmpc; print(drake_ofnmpc.__file__)"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert Path(where.stdout.strip()).is_relative_to(site), where.stdout
    run = subprocess.run(
        [sys.executable, "-m", "drake_ofnmpc", "run", "--scenario", "two_link",
         "--set", "duration=0.2", "--out", str(tmp_path / "run")],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert (tmp_path / "run" / "animation.html").stat().st_size > 0  # SDF read
    ex = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "output_feedback.py"), "--out",
         str(tmp_path / "ex"), "--duration", "0.1"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600,
    )  # fmt: skip
    assert ex.returncode == 0, ex.stderr[-2000:]
    assert (tmp_path / "ex" / "trajectory.csv").exists()
