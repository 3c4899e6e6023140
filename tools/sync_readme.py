"""Copies generated tables into the README and the documentation pages.

The README and the pages of the user guide quote files that the benchmarks
and `ofnmpc reproduce` write under docs/ (each with its provenance header)
between markers

    <!-- quote docs/benchmarks/nmpc.md -->
    ...
    <!-- end quote -->

    python tools/sync_readme.py          # rewrite the quoted blocks
    python tools/sync_readme.py --check  # exit 1 if a block is out of date

tests/test_docs.py runs the check, so a hand-edited number fails the suite.
"""

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"(<!-- quote (\S+) -->\n)(.*?)(<!-- end quote -->)", re.S)


def quoting_files() -> list[Path]:
    """README.md and every Markdown page under docs/ with a quoted block."""
    pages = [ROOT / "README.md"]
    for p in sorted((ROOT / "docs").rglob("*.md")):
        if "_build" in p.parts or "tutorials" in p.parts:
            continue
        if "<!-- quote " in p.read_text():
            pages.append(p)
    return pages


def synced(text: str) -> str:
    def repl(m):
        src = (ROOT / m.group(2)).read_text()
        return m.group(1) + src.rstrip("\n") + "\n" + m.group(4)

    return BLOCK.sub(repl, text)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    stale = []
    for page in quoting_files():
        text = page.read_text()
        new = synced(text)
        if new == text:
            continue
        if "--check" in argv:
            stale.append(page.relative_to(ROOT).as_posix())
        else:
            page.write_text(new)
    if stale:
        print(
            f"{', '.join(stale)}: quoted blocks differ from their files; "
            "run tools/sync_readme.py"
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
