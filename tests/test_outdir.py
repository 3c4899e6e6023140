"""Output folders (`drake_ofnmpc/outdir.py`) and the command line's
containment of hostile input: nothing the tool did not write is ever
removed or written through, a result is swapped in whole or not at all,
signals and OS errors end a command in one line, and user code that
aborts, exits or hangs is reported without ending the caller.

Each test asserts what is left on disk file by file."""

import errno
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_ofnmpc.cli import main
from drake_ofnmpc.outdir import MARKER, OutputError, OutputFolder
from drake_ofnmpc.studies.engine import Engine

RUN = ["run", "--scenario", "state_feedback", "--set", "duration=0.02"]


def snapshot(root: Path) -> dict:
    """Every entry under root (links not followed): path -> content, link
    target or 'dir'."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = p.relative_to(root).as_posix()
            if p.is_symlink():
                out[rel] = ("link", os.readlink(p))
            elif p.is_dir():
                out[rel] = ("dir",)
            else:
                out[rel] = ("file", p.read_bytes())
    return out


def ofnmpc(*argv, cwd=None, timeout=180):
    return subprocess.run(
        [sys.executable, "-m", "drake_ofnmpc", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
    )


# ----------------------------------------------------------- the folder


def test_an_ancestor_of_the_working_folder_is_refused_even_with_force(tmp_path):
    """`cd a/b && ofnmpc run --out .. --force` once deleted a/."""
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    (tmp_path / "a" / "notes.txt").write_text("mine")
    before = snapshot(tmp_path)
    for out in ("..", str(tmp_path / "a"), ".", str(tmp_path)):
        p = ofnmpc(*RUN, "--out", out, "--force", cwd=work)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and "contains the working folder" in lines[0], lines
    assert snapshot(tmp_path) == before


def test_force_never_removes_what_ofnmpc_did_not_write(tmp_path, capsys):
    """A sweep with --force into the folder of its own scenario file, its
    system module and the user's notes: all three stay byte for byte."""
    d = tmp_path / "d"
    d.mkdir()
    (d / "s.yaml").write_text("name: state_feedback\nduration: 0.02\n")
    (d / "notes.md").write_text("my notes")
    (d / "sub").mkdir()
    (d / "sub" / "data.csv").write_text("1,2\n")
    before = snapshot(d)
    argv = ["sweep", "--scenario", str(d / "s.yaml"), "--grid", "controller.N=20,40"]
    assert main([*argv, "--jobs", "1", "--out", str(d)]) == 2
    assert "not empty and not a result" in capsys.readouterr().err
    assert main([*argv, "--jobs", "1", "--out", str(d), "--force"]) == 0
    after = snapshot(d)
    assert {k: after[k] for k in before} == before
    assert (d / "sweep.csv").is_file() and len(list((d / "cases").iterdir())) == 2
    # a run with --force replaces the sweep: the sweep's files go, the
    # user's stay
    capsys.readouterr()
    assert main([*RUN, "--out", str(d), "--force"]) == 0
    after = snapshot(d)
    assert {k: after[k] for k in before} == before
    assert not (d / "sweep.csv").exists() and not (d / "cases").exists()
    assert (d / "summary.json").is_file()


def test_a_file_ofnmpc_did_not_write_is_never_overwritten(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / "summary.json").write_text("the user's own")
    assert main([*RUN, "--out", str(d), "--force"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'summary.json' there was not written by ofnmpc" in err[0]
    assert (d / "summary.json").read_text() == "the user's own"
    kept = d / "ofnmpc-run-result-1"
    assert (kept / "summary.json").is_file() and str(kept) in err[0]
    assert not list(d.glob(".partial-*")) and not list(d.glob(".trash-*"))


def test_a_marker_that_is_a_link_is_refused_and_not_written_through(tmp_path):
    target = tmp_path / "victim.txt"
    target.write_text("do not overwrite")
    d = tmp_path / "d"
    d.mkdir()
    (d / MARKER).symlink_to(target)
    for force in (False, True):
        with pytest.raises(OutputError, match=r"its \.ofnmpc is not a regular file"):
            OutputFolder(str(d), "run", force)
    assert target.read_text() == "do not overwrite"
    assert (d / MARKER).is_symlink()


def test_a_link_inside_an_earlier_result_is_replaced_as_a_link(tmp_path):
    """A link (to a folder or a file) that an earlier result listed is
    removed as a link; what it points to is untouched; the new result is
    complete and no stage is left."""
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("outside")
    d = tmp_path / "d"
    f = OutputFolder(str(d), "run", False)
    f.staged(lambda stage: (stage / "a.txt").write_text("1"))
    f.close()
    (d / "linkdir").symlink_to(outside)
    (d / "linkfile").symlink_to(outside / "keep.txt")
    marker = json.loads((d / MARKER).read_text())
    marker["files"] += ["linkdir", "linkfile"]
    (d / MARKER).write_text(json.dumps(marker))
    f = OutputFolder(str(d), "run", False)
    f.staged(lambda stage: (stage / "b.txt").write_text("2"))
    f.close()
    assert snapshot(d) == {MARKER: snapshot(d)[MARKER], "b.txt": ("file", b"2")}
    assert snapshot(outside) == {"keep.txt": ("file", b"outside")}


def test_a_manifest_cannot_reach_outside_the_folder(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    d = tmp_path / "d"
    d.mkdir()
    (d / "x").write_text("x")
    (d / MARKER).write_text(
        json.dumps(
            {"command": "run", "format": 2, "files": ["../victim.txt"], "stores": []}
        )
    )
    # an invalid manifest makes the folder "not a result"
    with pytest.raises(OutputError, match="not empty and not a result"):
        OutputFolder(str(d), "run", False)
    f = OutputFolder(str(d), "run", True)
    f.staged(lambda stage: (stage / "y").write_text("y"))
    assert victim.read_text() == "keep" and (d / "x").read_text() == "x"


def test_a_failed_swap_leaves_the_old_result(tmp_path, monkeypatch):
    """Disk full while the new files move in (os.replace raising ENOSPC):
    the earlier result is back, byte for byte, and nothing is left over."""
    d = tmp_path / "d"
    f = OutputFolder(str(d), "run", False)
    f.staged(lambda stage: [(stage / n).write_text(n) for n in ("a", "b")])
    f.close()
    before = snapshot(d)
    real = os.replace
    calls = []

    def full(src, dst, *a, **k):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(dst))
        return real(src, dst, *a, **k)

    f = OutputFolder(str(d), "run", False)
    monkeypatch.setattr(os, "replace", full)

    def work(stage):
        for n in ("a", "b", "c"):
            (stage / n).write_text("new " + n)

    with pytest.raises(OSError, match="No space left"):
        f.staged(work)
    monkeypatch.setattr(os, "replace", real)
    assert snapshot(d) == before


def test_disk_full_on_the_command_line_is_one_line_exit_3(
    tmp_path, monkeypatch, capsys
):
    import drake_ofnmpc.outdir as outdir

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", "x")

    d = tmp_path / "d"
    monkeypatch.setattr(outdir, "_walk_files", full)
    assert main([*RUN, "--out", str(d)]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["ofnmpc run: error: No space left on device: x"]
    assert sorted(p.name for p in d.iterdir()) == [MARKER]


def test_a_name_too_long_is_one_line_exit_2(tmp_path):
    p = ofnmpc(*RUN, "--out", str(tmp_path / ("x" * 300)))
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot be used (File name too long)" in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_stale_stages_of_dead_processes_are_removed(tmp_path):
    d = tmp_path / "d"
    f = OutputFolder(str(d), "run", False)
    f.staged(lambda stage: (stage / "a").write_text("a"))
    f.close()
    for name in (".partial-999999", ".trash-999998"):
        (d / name).mkdir()
        (d / name / "half.png").write_text("")
    (d / ".partial-notapid").mkdir()  # not ours by name: kept
    OutputFolder(str(d), "run", False).close()
    assert sorted(p.name for p in d.iterdir()) == [
        MARKER,
        ".partial-notapid",
        "a",
    ]


def test_a_folder_in_use_is_refused(tmp_path):
    d = tmp_path / "d"
    first = OutputFolder(str(d), "run", False)
    with pytest.raises(OutputError, match="another ofnmpc command is writing"):
        OutputFolder(str(d), "run", False)
    first.close()
    OutputFolder(str(d), "run", False).close()


def test_a_store_ofnmpc_did_not_write_is_refused(tmp_path):
    d = tmp_path / "d"
    (d / "cases").mkdir(parents=True)
    (d / "cases" / "mine.txt").write_text("mine")
    with pytest.raises(OutputError, match="has a 'cases' that ofnmpc did not write"):
        OutputFolder(str(d), "sweep", True, stores=("cases",))
    assert (d / "cases" / "mine.txt").read_text() == "mine"


def test_force_refuses_to_remove_the_scenario_file(tmp_path):
    """A scenario file the user moved into an earlier result under a name
    that result lists is never removed."""
    d = tmp_path / "d"
    f = OutputFolder(str(d), "run", False)
    f.staged(lambda stage: (stage / "s.yaml").write_text("old"))
    f.close()
    with pytest.raises(OutputError, match="replacing it would remove .*s.yaml"):
        OutputFolder(str(d), "sweep", True, protect=[d / "s.yaml"])
    assert (d / "s.yaml").read_text() == "old"


# A random folder: user files, folders and links (inside and out), an
# earlier result with a manifest, or a marker of another command.
NAMES = st.sampled_from(["a", "b", "summary.json", "cases", "fig.png", "n"])


@st.composite
def layouts(draw):
    entries = draw(
        st.lists(
            st.tuples(
                st.lists(NAMES, min_size=1, max_size=3).map("/".join),
                st.sampled_from(["file", "dir", "link_out", "link_in"]),
            ),
            max_size=6,
        )
    )
    marker = draw(st.sampled_from([None, "run", "sweep", "garbage", "legacy"]))
    listed = draw(st.lists(NAMES, max_size=3))
    new = draw(st.lists(NAMES, min_size=1, max_size=3, unique=True))
    force = draw(st.booleans())
    return entries, marker, listed, new, force


@settings(
    max_examples=int(os.environ.get("PROPERTY_RUNS", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(layout=layouts())
def test_property_no_user_file_is_ever_touched(tmp_path_factory, layout):
    """Whatever the folder holds, replacing a result removes or changes
    only entries that the earlier marker listed; what links point to is
    untouched; the new files are there, or the command failed and left
    the folder (but the stage) as it was."""
    entries, marker, listed, new, force = layout
    root = tmp_path_factory.mktemp("layout")
    outside = root / "outside"
    outside.mkdir()
    (outside / "t.txt").write_text("outside")
    d = root / "d"
    d.mkdir()
    for rel, kind in entries:
        p = d / rel
        if any(os.path.lexists(q) and not q.is_dir() for q in p.parents):
            continue
        if os.path.lexists(p):
            continue
        p.parent.mkdir(parents=True, exist_ok=True)
        if kind == "file":
            p.write_text(rel)
        elif kind == "dir":
            p.mkdir()
        elif kind == "link_out":
            p.symlink_to(outside)
        else:
            p.symlink_to(d)
    if marker == "garbage":
        (d / MARKER).write_text("{not json")
    elif marker == "legacy":
        (d / MARKER).write_text(json.dumps({"command": "run"}))
    elif marker is not None:
        (d / MARKER).write_text(
            json.dumps({"command": marker, "format": 2, "files": listed, "stores": []})
        )
    valid = marker in ("run", "sweep")
    owned = set(listed) if valid else set()
    before = snapshot(d)
    before_out = snapshot(outside)
    try:
        f = OutputFolder(str(d), "run", force)
    except OutputError:
        assert snapshot(d) == before
        return
    try:
        f.staged(lambda stage: [(stage / n).write_text("new") for n in new])
        ok = True
    except OutputError as err:
        assert err.ran
        ok = False
    finally:
        f.close()
    after = snapshot(d)
    assert snapshot(outside) == before_out
    for rel, what in before.items():
        if rel == MARKER or rel in owned:
            continue
        if any(rel.startswith(o + "/") for o in owned):
            continue
        if what == ("dir",) and rel not in after:
            # an empty folder of an owned file may be pruned
            assert any(o.startswith(rel + "/") for o in owned)
            continue
        assert after.get(rel) == what, rel
    if ok:
        for n in new:
            assert after[n] == ("file", b"new")
    assert not [k for k in after if k.startswith((".partial-", ".trash-"))]


# ------------------------------------------------------ signals, processes


def _start_and_wait_for_stage(argv, out, timeout=60):
    proc = subprocess.Popen(
        [sys.executable, "-m", "drake_ofnmpc", *argv, "--out", str(out)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + timeout
    while time.time() < deadline and not (out.exists() and any(out.glob(".partial-*"))):
        time.sleep(0.1)
    time.sleep(0.5)
    return proc


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_behave_like_ctrl_c(tmp_path, sig, code):
    out = tmp_path / "o"
    proc = _start_and_wait_for_stage(["run", "--set", "duration=100"], out)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert err.strip().splitlines() == [
        f"ofnmpc run: terminated ({signal.Signals(sig).name}); partial output removed"
    ]
    assert sorted(p.name for p in out.iterdir()) == [MARKER]


CHILD = r"""
import os, sys, time
from drake_ofnmpc.studies.engine import run_tasks

def task(path):
    with open(path, "a") as fh:
        fh.write(f"{os.getpid()}\n")
    time.sleep(300)

if __name__ == "__main__":
    for _ in run_tasks(task, [(sys.argv[1],), (sys.argv[1],)], jobs=2):
        pass
"""


def test_pool_workers_die_with_their_parent_even_after_kill_9(tmp_path):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    pids = tmp_path / "pids.txt"
    proc = subprocess.Popen([sys.executable, str(script), str(pids)])
    deadline = time.time() + 60
    while time.time() < deadline and (
        not pids.exists() or len(pids.read_text().split()) < 2
    ):
        time.sleep(0.1)
    workers = [int(p) for p in pids.read_text().split()]
    assert len(workers) == 2
    proc.kill()
    proc.wait()
    deadline = time.time() + 20
    alive = workers
    while time.time() < deadline and alive:
        alive = [p for p in workers if _alive(p)]
        time.sleep(0.1)
    assert alive == []


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _die_on_three(i):
    if i == 3:
        os._exit(7)
    return i * 10


def test_a_dead_worker_costs_only_the_task_it_held():
    from drake_ofnmpc.studies.engine import Lost, run_tasks

    got = dict(run_tasks(_die_on_three, [(i,) for i in range(8)], jobs=2))
    assert got == {i: (Lost("worker died") if i == 3 else i * 10) for i in range(8)}


# --------------------------------------------------------------- user code

SYSTEM_MODULE = """
import numpy as np
from drake_ofnmpc import SystemModel
{extra}

def f(X, u):
    return np.array([X[1], -{k} * X[0] + u[0]])

def make():
    {body}
    return SystemModel(f, n=2, m=1, name="osc")
"""


def user_scenario(d: Path, body="pass", extra="", k="1.0") -> Path:
    (d / "osc.py").write_text(SYSTEM_MODULE.format(body=body, extra=extra, k=k))
    s = d / "osc.yaml"
    s.write_text(
        "plant: osc.py:make\nX0: [0.5, 0.0]\nduration: 0.1\n"
        "controller: {Tp: 0.2, N: 4, delta: 0.05, u_max: 10.0, mode: rti}\n"
    )
    return s


@pytest.mark.parametrize(
    "system, needle",
    [
        ("os:abort", "loading its system was killed by SIGABRT"),
        ("sys:exit", "exit() raised SystemExit"),
    ],
)
def test_user_code_that_aborts_or_exits_is_one_line_exit_2(tmp_path, system, needle):
    p = ofnmpc(*RUN, "--set", f"plant={system}", "--out", str(tmp_path / "o"))
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], lines
    assert not (tmp_path / "o").exists()


def test_user_make_that_exits_or_hangs(tmp_path):
    s = user_scenario(tmp_path, body="import sys; sys.exit(0)")
    p = ofnmpc("run", "--scenario", str(s), "--out", str(tmp_path / "o"))
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "make() raised SystemExit" in lines[0], lines
    s = user_scenario(tmp_path, body="while True: pass")
    p = ofnmpc(
        "run", "--scenario", str(s), "--timeout", "3", "--out", str(tmp_path / "o")
    )
    assert p.returncode == 2, p.stderr
    assert "did not finish within 3 s" in p.stderr
    assert not (tmp_path / "o").exists()


def test_a_relative_system_path_is_taken_from_the_scenario_folder_only(tmp_path):
    """A module of the same name in the working folder is never loaded."""
    d = tmp_path / "d"
    d.mkdir()
    s = user_scenario(d)
    (d / "osc.py").unlink()
    work = tmp_path / "w"
    work.mkdir()
    user_scenario(work)  # osc.py in the working folder
    p = ofnmpc("run", "--scenario", str(s), "--out", "o", cwd=work)
    assert p.returncode == 2 and f"no file {d / 'osc.py'}" in p.stderr, p.stderr


# ---------------------------------------------------------------- case keys


def test_editing_a_user_module_or_its_local_import_reruns_the_cases(tmp_path):
    from drake_ofnmpc.studies.cases import case_key
    from drake_ofnmpc.systems.registry import _SYSTEMS
    from drake_ofnmpc.systems.scenario import load_scenario

    (tmp_path / "helper.py").write_text("K = 1.0\n")
    s = user_scenario(tmp_path, extra="import helper")

    def key():
        _SYSTEMS.clear()
        return case_key(load_scenario(str(s)), 0.05)

    k0 = key()
    assert key() == k0  # nothing changed
    (tmp_path / "osc.py").write_text(
        (tmp_path / "osc.py").read_text().replace("-1.0 * X[0]", "-2.0 * X[0]")
    )
    k1 = key()
    assert k1 != k0
    (tmp_path / "helper.py").write_text("K = 2.0\n")
    assert key() not in (k0, k1)
    (tmp_path / "unrelated.py").write_text("x = 1\n")  # not imported
    k2 = key()
    (tmp_path / "unrelated.py").write_text("x = 2\n")
    assert key() == k2


def test_a_resumed_sweep_reruns_cases_of_an_edited_model(tmp_path):
    """The cost of a case follows the model's source, not the stale file."""
    s = user_scenario(tmp_path)
    argv = ["sweep", "--scenario", str(s), "--grid", "controller.N=4", "--jobs", "1"]
    out = tmp_path / "sw"
    p = ofnmpc(*argv, "--out", str(out))
    assert p.returncode == 0, p.stderr
    first = (out / "sweep.csv").read_text()
    user_scenario(tmp_path, k="4.0")
    p = ofnmpc(*argv, "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert (out / "sweep.csv").read_text() != first
    assert len(list((out / "cases").glob("*.json"))) == 2


@pytest.mark.parametrize(
    "metrics",
    [
        {"cost": "abc"},
        {"cost": None, "final_state_norm": True},
        {"converged": 1},
        {},
    ],
)
def test_a_case_file_of_the_wrong_shape_is_recomputed(tmp_path, metrics):
    from drake_ofnmpc.studies.cases import run_cases

    cases = lambda: [{"values": {"v": 1}, "overrides": ["duration=0.02"]}]  # noqa: E731
    first = run_cases("state_feedback", cases(), tmp_path, Engine(jobs=1))
    (path,) = (tmp_path / "cases").glob("*.json")
    rec = json.loads(path.read_text())
    good = dict(rec["metrics"])
    rec["metrics"].update(metrics)
    if not metrics:
        rec["metrics"] = {}
    path.write_text(json.dumps(rec))
    again = run_cases("state_feedback", cases(), tmp_path, Engine(jobs=1))
    assert json.loads(path.read_text())["metrics"]["cost"] == pytest.approx(
        good["cost"], rel=1e-12
    )
    assert again[0]["cost"] == pytest.approx(first[0]["cost"], rel=1e-12)


# -------------------------------------------------------------- study size


def test_a_study_larger_than_the_limit_is_refused_at_once(tmp_path, capsys):
    values = ",".join(str(10 + i) for i in range(400))
    rc = main(
        [
            "sweep",
            "--grid",
            f"controller.N={values}",
            "--grid",
            f"observer.e={values}",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert rc == 2  # refused before a single case is expanded
    err = capsys.readouterr().err
    assert "--grid: 160000 cases, more than 100000; pass --allow-large" in err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------- kills and partial resume

SWEEP = [
    "sweep",
    "--scenario",
    "state_feedback",
    "--set",
    "duration=0.3",
    "--grid",
    "controller.N=20,40",
    "--grid",
    "controller.Q=[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]],"
    "[[2,0,0,0],[0,1,0,0],[0,0,3,0],[0,0,0,1]],"
    "[[1,0,0,0],[0,5,0,0],[0,0,1,0],[0,0,0,0.5]]",
    "--jobs",
    "2",
]
TIMING = ("wall", "solve_ms", "over_delta")  # wall-clock measurements


def _table(path: Path) -> list[dict]:
    import csv

    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return [
        {k: v for k, v in r.items() if not any(t in k for t in TIMING)} for r in rows
    ]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The sweep's table run without interruption, and how long it took
    (only to choose kill times below; nothing asserts on it)."""
    out = tmp_path_factory.mktemp("fresh") / "sw"
    t0 = time.time()
    p = ofnmpc(*SWEEP, "--out", str(out))
    assert p.returncode == 0, p.stderr
    return _table(out / "sweep.csv"), time.time() - t0


def _resume_equals(out, table):
    p = ofnmpc(*SWEEP, "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert _table(out / "sweep.csv") == table
    assert len(list((out / "cases").glob("*.json"))) == 6
    assert not list(out.glob(".partial-*")) and not list(out.glob(".trash-*"))


@pytest.mark.parametrize("kill_after", [1, 4])
def test_a_sweep_killed_and_resumed_equals_an_uninterrupted_one(
    tmp_path, uninterrupted, kill_after
):
    """kill -9 of the client after `kill_after` of 6 case files: the resume
    runs the rest, and its table equals the uninterrupted run's case by
    case (timing columns aside), each row under its own grid values."""
    out = tmp_path / "sw"
    proc = subprocess.Popen(
        [sys.executable, "-m", "drake_ofnmpc", *SWEEP, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if len(list((out / "cases").glob("*.json"))) >= kill_after:
            break
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    done = len(list((out / "cases").glob("*.json")))
    assert done >= kill_after
    _resume_equals(out, uninterrupted[0])


@pytest.mark.parametrize("seed", [1, 3, 0])  # at 16 %, 29 %, 101 % of its run
def test_a_sweep_killed_at_a_random_moment_and_resumed_equals_an_uninterrupted_one(
    tmp_path, uninterrupted, seed
):
    """kill -9 of the client at a random moment of its run (seeded; set-up,
    pool start, mid-case, between writes or after the end): whatever was
    left, the resume's table equals the uninterrupted run's, and nothing of
    the killed run's stage or trash remains."""
    table, wall = uninterrupted
    delay = random.Random(seed).uniform(0.0, 1.2 * wall)
    out = tmp_path / "sw"
    proc = subprocess.Popen(
        [sys.executable, "-m", "drake_ofnmpc", *SWEEP, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    _resume_equals(out, table)


def test_a_case_file_that_is_a_folder_is_one_line_exit_3(tmp_path, capsys):
    from drake_ofnmpc.studies.cases import case_key
    from drake_ofnmpc.systems.scenario import load_scenario

    out = tmp_path / "sw"
    argv = ["sweep", "--scenario", "state_feedback", "--set", "duration=0.02"]
    argv += ["--grid", "controller.N=20", "--jobs", "1", "--out", str(out)]
    assert main(argv) == 0
    (path,) = (out / "cases").glob("*.json")
    key = case_key(
        load_scenario("state_feedback", ["duration=0.02", "controller.N=20"]), 0.05
    )
    assert path.name == f"{key}.json"
    path.unlink()
    path.mkdir()  # a folder where the case file was
    (path / "x").write_text("not ours")
    capsys.readouterr()
    assert main(argv) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Is a directory" in err[0], err
    assert (path / "x").read_text() == "not ours"
    assert sorted(p.name for p in (out / "cases").iterdir()) == [path.name]


def test_a_folder_without_write_permission_is_one_line_exit_2(
    tmp_path, monkeypatch, capsys
):
    """EACCES (here raised by a patched os.mkdir: the tests may run as root,
    which permissions do not stop)."""
    real = os.mkdir

    def denied(path, *a, **k):
        if str(path).startswith(str(tmp_path / "ro")):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real(path, *a, **k)

    monkeypatch.setattr(os, "mkdir", denied)
    assert main([*RUN, "--out", str(tmp_path / "ro" / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not writable (Permission denied)" in err[0], err
    assert not (tmp_path / "ro").exists()
