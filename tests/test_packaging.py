"""The wheel: what `pip wheel .` builds holds every module and the package
data, and the command line and an example run from it alone, outside the
source tree (the installed copy, not the checkout, is what a user gets).

The wheel is installed into a fresh virtual environment of its own (its
`ofnmpc` script included). Its dependencies are not downloaded again: a
`.pth` file puts this environment's site-packages after the new one's, as
plain paths, so this checkout's editable install (a `.pth` hook there) is
never loaded and the package imported is the wheel's."""

import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "drake_ofnmpc"


def _sources(tmp: Path) -> Path:
    """A copy of what a build reads: setuptools writes build/ and
    *.egg-info next to the sources, and two test workers must not share
    them."""
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(
        PKG, src / "drake_ofnmpc", ignore=shutil.ignore_patterns("__pycache__")
    )
    return src


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory):
    """(the wheel, the bin folder of a fresh venv with the wheel installed)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = _sources(tmp)
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps",
         "--no-build-isolation", "-w", str(tmp / "dist"), "-q"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr[-2000:]
    (whl,) = (tmp / "dist").glob("drake_ofnmpc-*.whl")
    venv = tmp / "venv"
    made = subprocess.run(
        [sys.executable, "-m", "venv", "--without-pip", str(venv)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr[-2000:]
    py = venv / "bin" / "python"
    purelib = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    ours = {sysconfig.get_paths()["purelib"], *site.getsitepackages()}
    Path(purelib, "_outer_site.pth").write_text("\n".join(sorted(ours)) + "\n")
    inst = subprocess.run(
        [str(py), "-m", "pip", "install", "--no-deps", "-q", str(whl)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert inst.returncode == 0, inst.stderr[-2000:]
    return whl, venv / "bin", Path(purelib)


@pytest.mark.slow
def test_the_wheel_holds_every_module_the_sdf_files_and_the_scenarios(wheel_venv):
    whl, _, _ = wheel_venv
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
def test_the_installed_ofnmpc_and_an_example_run_from_the_wheel(wheel_venv, tmp_path):
    """The venv's own `ofnmpc` script: --version, and `run --set
    duration=0.2` of the two-link arm (whose animation reads the SDF files
    and whose scenario is a packaged YAML file), then the output-feedback
    example with the venv's python, all from a folder outside the
    checkout: the package imported is the wheel's."""
    _, bin_dir, purelib = wheel_venv
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = subprocess.run(
        [str(bin_dir / "python"), "-c",
         "import drake_ofnmpc; print(drake_ofnmpc.__file__)"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert Path(where.stdout.strip()).is_relative_to(purelib), where.stdout
    version = subprocess.run(
        [str(bin_dir / "ofnmpc"), "--version"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert version.returncode == 0 and "0." in version.stdout, version
    run = subprocess.run(
        [str(bin_dir / "ofnmpc"), "run", "--scenario", "two_link",
         "--set", "duration=0.2", "--out", str(tmp_path / "run")],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert (tmp_path / "run" / "animation.html").stat().st_size > 0  # SDF read
    ex = subprocess.run(
        [str(bin_dir / "python"), str(ROOT / "examples" / "output_feedback.py"),
         "--out", str(tmp_path / "ex"), "--duration", "0.1"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600,
    )  # fmt: skip
    assert ex.returncode == 0, ex.stderr[-2000:]
    assert (tmp_path / "ex" / "trajectory.csv").exists()


def test_the_sdist_holds_the_sources_the_package_data_and_the_license(tmp_path):
    """What `python -m build --sdist` makes, through setuptools' own PEP 517
    hook (no download): every module, the SDF files, the scenarios, the
    license and the README, under one top folder."""
    import tarfile

    src = _sources(tmp_path)
    made = subprocess.run(
        [sys.executable, "-c",
         "import sys; from setuptools import build_meta as b; "
         "print(b.build_sdist(sys.argv[1]))", str(tmp_path / "dist")],
        cwd=src, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr[-2000:]
    name = made.stdout.strip().splitlines()[-1]
    with tarfile.open(tmp_path / "dist" / name) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    wanted = {p.relative_to(src).as_posix() for p in src.rglob("*") if p.is_file()}
    assert not {n for n in wanted if not n.startswith("drake_ofnmpc.egg")} - names
    assert {"LICENSE", "README.md", "pyproject.toml"} <= names
    assert any(n.endswith(".sdf") for n in names)
    assert sum(n.startswith("drake_ofnmpc/scenarios/") for n in names) == 5
