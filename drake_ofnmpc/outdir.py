"""Output folders that never lose a user's files.

Every command writes into its `--out` folder through an `OutputFolder`:

- The folder carries a marker, `.ofnmpc`, a regular file holding the
  command that wrote the folder and the manifest of what it wrote: the
  `files` (paths relative to the folder) and the `stores` (folders such as
  `cases/` whose case files, and only those, are the tool's).
- A result is staged in `.partial-<pid>/` and swapped in only when it is
  complete: the old result's files are moved aside, the new ones moved in,
  the marker rewritten, the old files deleted. A failure or an interrupt
  removes the stage and leaves the folder as it was.
- Only what a manifest lists is ever removed, file by file (never a whole
  tree; folders only when they are left empty); symbolic links are removed
  as links, never followed. A marker that is a link is refused.
- A folder that is, or contains, the working folder, the home folder or the
  root is refused outright; one whose listed files include the scenario
  file or a file it references (`protect`) is refused.
- `--force` lets a command write into a folder that is not its result: it
  removes the files of an earlier result of another command (its
  manifest), and writes beside anything else, which it never touches; a
  new file whose name is already taken by a file it did not write is not
  written (the result stays in a visible folder, and the command fails).
- The folder is locked (`flock`) while a command writes it: a second
  command on the same folder is refused, and stage folders left by a
  process that died are removed.
"""

import contextlib
import fcntl
import json
import os
import re
import shutil
import stat
from pathlib import Path

MARKER = ".ofnmpc"
FORMAT = 2
_STAGE = re.compile(r"\.(partial|trash)-\d+")
_CASE_FILE = re.compile(r"[0-9a-f]{24}\.json(\.tmp-\d+)?")
"""The files of a store: case records (and their half-written temporaries)."""


class OutputError(Exception):
    """A folder that cannot be used or replaced; `stage` says whether
    anything ran (exit 3) or not (exit 2)."""

    def __init__(self, message: str, ran: bool = False):
        super().__init__(message)
        self.ran = ran


def _safe_rel(rel) -> bool:
    """A manifest entry: a relative path inside the folder, no '..'."""
    if not isinstance(rel, str) or not rel or rel.startswith("/") or "\0" in rel:
        return False
    parts = rel.split("/")
    return all(p not in ("", ".", "..") for p in parts)


def _lexists(p: Path) -> bool:
    return os.path.lexists(p)


def _is_real_dir(p: Path) -> bool:
    """A directory, not a link to one."""
    try:
        return stat.S_ISDIR(os.lstat(p).st_mode)
    except OSError:
        return False


def read_marker(out: Path):
    """(command, files, stores) of the folder's marker; (None, [], []) when
    there is none or it is not a valid marker of this format. Raises
    OutputError when the marker exists but is not a regular file."""
    m = out / MARKER
    try:
        st = os.lstat(m)
    except FileNotFoundError:
        return None, [], []
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(
            f"--out {str(out)!r}: its {MARKER} is not a regular file (a link or "
            "a folder); ofnmpc never writes through it: remove it by hand or "
            "choose another folder"
        )
    try:
        data = json.loads(m.read_text())
    except (OSError, ValueError):
        return None, [], []
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        return None, [], []
    command = data.get("command")
    files = data.get("files", [])
    stores = data.get("stores", [])
    if not (
        isinstance(command, str)
        and isinstance(files, list)
        and isinstance(stores, list)
        and all(_safe_rel(f) for f in files + stores)
    ):
        return None, [], []
    return command, files, stores


def _write_marker(out: Path, command: str, files, stores) -> None:
    """The marker, written whole (a temporary file renamed over it: a link
    of that name would be replaced, never written through)."""
    tmp = out / f"{MARKER}.tmp-{os.getpid()}"
    data = {
        "command": command,
        "format": FORMAT,
        "files": sorted(set(files)),
        "stores": sorted(set(stores)),
    }
    try:
        tmp.write_text(json.dumps(data, indent=0) + "\n")
        os.replace(tmp, out / MARKER)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _walk_files(root: Path) -> list[str]:
    """Files (and links) under root, relative, never following links."""
    found = []
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        rel_dir = Path(dirpath).relative_to(root)
        for name in filenames:
            found.append((rel_dir / name).as_posix())
        for name in list(dirnames):  # links to folders: entries, not folders
            if os.path.islink(os.path.join(dirpath, name)):
                found.append((rel_dir / name).as_posix())
                dirnames.remove(name)
    return sorted(found)


def _store_files(out: Path, store: str) -> list[Path]:
    """The tool's files in a store: case records only."""
    root = out / store
    if not _is_real_dir(root):
        return []
    return [
        root / rel
        for rel in _walk_files(root)
        if _CASE_FILE.fullmatch(rel.rsplit("/", 1)[-1])
        and not (root / rel).is_symlink()
    ]


def _prune_empty_dirs(out: Path, rels) -> None:
    """Removes the folders of these paths that are left empty (deepest
    first), never `out` itself and never through a link."""
    dirs = set()
    for rel in rels:
        parts = rel.split("/")[:-1]
        for i in range(len(parts), 0, -1):
            dirs.add("/".join(parts[:i]))
    for d in sorted(dirs, key=lambda d: -d.count("/")):
        p = out / d
        if _is_real_dir(p):
            with contextlib.suppress(OSError):
                p.rmdir()  # only when empty


def _contains(parent: Path, child: Path) -> bool:
    return child == parent or parent in child.parents


class OutputFolder:
    """The `--out` folder of one command (see the module docstring).

    path: the folder; command: the command's name; force: write into a
    folder that is not this command's result; stores: the folders the
    command keeps across runs (its resumable case stores); protect: files
    that must never be removed (the scenario file, the files it
    references)."""

    def __init__(self, path, command: str, force: bool, stores=(), protect=()):
        self._lock_fd = None
        if not isinstance(path, str) or not path.strip():
            raise OutputError("--out: must be a folder path, not empty")
        try:
            self._open(path, command, force, stores, protect)
        except OSError as err:  # a name too long, no permission, ...
            self.close()
            where = f" ({err.strerror})" if err.strerror else f" ({err})"
            raise OutputError(f"--out {path!r}: cannot be used{where}") from None

    def _open(self, path, command, force, stores, protect) -> None:
        out = Path(path)
        self.path, self.command, self.stores = out, command, tuple(stores)
        if _lexists(out) and not out.is_dir():
            raise OutputError(f"--out {path!r}: exists and is not a folder")
        resolved = out.resolve()
        for name, p in (
            ("the root folder", Path("/")),
            ("your home folder", Path.home().resolve()),
            ("the working folder", Path.cwd().resolve()),
        ):
            if _contains(resolved, p):
                raise OutputError(
                    f"--out {path!r}: is or contains {name} ({p}); choose a "
                    "folder of its own, e.g. results/NAME"
                )
        self.previous, self.old_files, old_stores = (None, [], [])
        if out.is_dir():
            self.previous, self.old_files, old_stores = read_marker(out)
            others = [
                e.name
                for e in out.iterdir()
                if e.name != MARKER and not _STAGE.fullmatch(e.name)
            ]
            if others and self.previous != command and not force:
                what = (
                    f"a result of `ofnmpc {self.previous}`"
                    if self.previous
                    else "not a result"
                )
                raise OutputError(
                    f"--out {path!r}: not empty and {what} of `ofnmpc {command}`; "
                    "choose another folder or pass --force to write into it "
                    "(--force removes only what ofnmpc wrote there)"
                )
            for s in self.stores:
                if _lexists(out / s) and s not in old_stores:
                    raise OutputError(
                        f"--out {path!r}: has a {s!r} that ofnmpc did not write; "
                        "choose another folder"
                    )
            self._check_protected(resolved, protect, old_stores)
        try:
            out.mkdir(parents=True, exist_ok=True)
            self._lock()
            self._remove_stale_stages()
            if self.previous is not None and self.previous != command:
                # a cache of another command: not this command's store
                for s in old_stores:
                    if s not in self.stores:
                        self._remove_store(s)
            _write_marker(out, command, self.old_files, self.stores)
        except OSError as err:
            self.close()
            raise OutputError(
                f"--out {path!r}: not writable ({err.strerror or err})"
            ) from None

    # -- checks --------------------------------------------------------
    def _check_protected(self, resolved: Path, protect, old_stores) -> None:
        listed = set(self.old_files)
        for p in protect:
            p = Path(p).resolve()
            if not _contains(resolved, p):
                continue
            rel = p.relative_to(resolved).as_posix()
            hit = rel in listed or any(f.startswith(rel + "/") for f in listed)
            in_store = any(
                _contains(resolved / s, p) and _CASE_FILE.fullmatch(p.name)
                for s in old_stores
            )
            if hit or in_store:
                raise OutputError(
                    f"--out {str(self.path)!r}: replacing it would remove {p}, "
                    "which this command reads; move it out of the folder or "
                    "choose another folder"
                )

    def _lock(self) -> None:
        fd = os.open(self.path, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputError(
                f"--out {str(self.path)!r}: another ofnmpc command is writing "
                "into it; wait for it or choose another folder"
            ) from None
        self._lock_fd = fd

    def close(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # releases the lock
            self._lock_fd = None

    def __del__(self):
        self.close()

    def _remove_stale_stages(self) -> None:
        """Stage and trash folders of processes that died (the lock is
        ours, so no live command owns them)."""
        for e in self.path.iterdir():
            if _STAGE.fullmatch(e.name) and _is_real_dir(e):
                shutil.rmtree(e, ignore_errors=True)

    def _remove_store(self, store: str) -> None:
        files = _store_files(self.path, store)
        for f in files:
            with contextlib.suppress(FileNotFoundError):
                f.unlink()
        rels = [f.relative_to(self.path).as_posix() for f in files]
        _prune_empty_dirs(self.path, rels + [f"{store}/."])

    # -- the swap ------------------------------------------------------
    def staged(self, work):
        """Runs work(stage_dir); when it returns, swaps the stage's files in
        for the old result's (the stores stay); on any failure or
        interrupt removes the stage and leaves the folder as it was."""
        out = self.path
        stage = out / f".partial-{os.getpid()}"
        if _lexists(stage):
            shutil.rmtree(stage)
        stage.mkdir()
        try:
            result = work(stage)
            new_files = _walk_files(stage)
            self._check_collisions(new_files, stage)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        trash = out / f".trash-{os.getpid()}"
        moved = []
        try:
            trash.mkdir()
            for rel in self.old_files:
                src = out / rel
                if _lexists(src) and not _is_real_dir(src):
                    (trash / rel).parent.mkdir(parents=True, exist_ok=True)
                    os.rename(src, trash / rel)
                    moved.append(rel)
            for rel in new_files:
                (out / rel).parent.mkdir(parents=True, exist_ok=True)
                os.replace(stage / rel, out / rel)
            _write_marker(out, self.command, new_files, self.stores)
        except BaseException:
            self._roll_back(moved, trash, new_files, stage)
            raise
        old, self.old_files = self.old_files, new_files
        shutil.rmtree(trash, ignore_errors=True)
        shutil.rmtree(stage, ignore_errors=True)
        _prune_empty_dirs(out, [r for r in old if r not in set(new_files)])
        return result

    def _check_collisions(self, new_files, stage) -> None:
        """A new file may take the place only of a file of the old result:
        never of a file ofnmpc did not write, and never through a link."""
        out, old = self.path, set(self.old_files)
        for rel in new_files:
            parts = rel.split("/")
            for i in range(1, len(parts)):
                p = out.joinpath(*parts[:i])
                if _lexists(p) and not _is_real_dir(p):
                    self._keep_stage(stage, p)
            target = out / rel
            if _lexists(target) and (rel not in old or _is_real_dir(target)):
                self._keep_stage(stage, target)

    def _keep_stage(self, stage: Path, taken: Path):
        n = 1
        while _lexists(kept := self.path / f"ofnmpc-{self.command}-result-{n}"):
            n += 1
        os.rename(stage, kept)
        raise OutputError(
            f"--out {str(self.path)!r}: {taken.name!r} there was not written by "
            f"ofnmpc and is left as it is; the new result is in {kept}",
            ran=True,
        )

    def _roll_back(self, moved, trash, new_files, stage) -> None:
        out = self.path
        for rel in new_files:  # new files back into the stage, then away
            with contextlib.suppress(OSError):
                if _lexists(out / rel) and not _lexists(stage / rel):
                    os.replace(out / rel, stage / rel)
        for rel in moved:
            with contextlib.suppress(OSError):
                os.replace(trash / rel, out / rel)
        with contextlib.suppress(OSError):
            _write_marker(out, self.command, self.old_files, self.stores)
        shutil.rmtree(trash, ignore_errors=True)
        shutil.rmtree(stage, ignore_errors=True)
