"""The Python files a scenario runs: a user system's module and the local
modules it imports, found without running them, and their content hash.

A case key includes this hash (an edit of a user's model reruns exactly the
cases that use it), and `--force` never removes these files. "Local" means
a module found beside the importing file (or in a package folder there),
followed transitively. The package's own modules are covered by its
version in the key, and Drake by its version; the standard library and
other installed packages are not hashed (upgrading one of those does not
rerun a study's cases).
"""

import ast
import hashlib
import importlib.util
import sys
from pathlib import Path

_CACHE: dict = {}


def _is_installed(path: Path) -> bool:
    """Under site-packages/dist-packages or the standard library."""
    parts = set(path.parts)
    if "site-packages" in parts or "dist-packages" in parts:
        return True
    std = Path(sys.base_prefix).resolve()
    return std in path.parents and "lib" in path.relative_to(std).parts[:1]


def module_file(spec: str) -> Path | None:
    """The file of a system spec 'file.py:fn' or 'package.module:fn'; None
    for the package's own systems and installed modules."""
    if not isinstance(spec, str) or spec.count(":") != 1:
        return None
    mod = spec.split(":")[0]
    if mod.endswith(".py"):
        p = Path(mod)
        return p.resolve() if p.is_file() else None
    if mod.split(".")[0] == "drake_ofnmpc":
        return None
    try:
        found = importlib.util.find_spec(mod)
    except (ImportError, ValueError, AttributeError):
        return None
    if found is None or not found.origin or not found.origin.endswith(".py"):
        return None
    p = Path(found.origin).resolve()
    return None if _is_installed(p) else p


def _local_imports(path: Path) -> list[Path]:
    """The files of the modules `path` imports that lie beside it."""
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return []
    here = path.parent
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [(a.name, here) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = here
            for _ in range(max(node.level - 1, 0)):
                base = base.parent
            if node.module:
                names.append((node.module, base))
                names += [(f"{node.module}.{a.name}", base) for a in node.names]
            else:
                names += [(a.name, base) for a in node.names]
    found = []
    for dotted, base in names:
        rel = Path(*dotted.split("."))
        for cand in (base / rel.with_suffix(".py"), base / rel / "__init__.py"):
            if cand.is_file():
                found.append(cand.resolve())
        parts = dotted.split(".")
        for i in range(1, len(parts)):  # the packages on the way
            init = base.joinpath(*parts[:i], "__init__.py")
            if init.is_file():
                found.append(init.resolve())
    return found


def system_sources(spec: str) -> list[Path]:
    """The user module of `spec` and, transitively, its local imports."""
    first = module_file(spec)
    if first is None:
        return []
    seen, todo = {first}, [first]
    while todo:
        for p in _local_imports(todo.pop()):
            if p not in seen and not _is_installed(p):
                seen.add(p)
                todo.append(p)
    return sorted(seen)


def sources_digest(spec: str) -> str:
    """sha256 over the paths and contents of `system_sources(spec)` ('' for
    none); cached per file state (size and modification time)."""
    files = system_sources(spec)
    if not files:
        return ""
    h = hashlib.sha256()
    root = files[0].parent if len(files) == 1 else Path(*_common(files))
    for p in files:
        st = p.stat()
        key = (p, st.st_size, st.st_mtime_ns)
        if key not in _CACHE:
            _CACHE[key] = hashlib.sha256(p.read_bytes()).hexdigest()
        # named relative to their common folder: moving the project keeps
        # the keys, editing any of its files changes them
        h.update(f"{p.relative_to(root).as_posix()}\0{_CACHE[key]}\0".encode())
    return h.hexdigest()


def _common(files: list[Path]) -> tuple:
    parts = files[0].parent.parts
    for p in files[1:]:
        q = p.parent.parts
        n = 0
        while n < min(len(parts), len(q)) and parts[n] == q[n]:
            n += 1
        parts = parts[:n]
    return parts
