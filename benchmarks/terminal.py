"""The terminal level of each built-in scenario: certified, falsified,
sampled — and what each costs.

    python benchmarks/terminal.py [--repeats 3] [--out docs/benchmarks]

The rows of `drake_ofnmpc.studies.terminal_levels` (the single link with
Table 3.2's and Table 4.1's weights, the two-link arm with its scenario's
weights and with Q = I, R = I), with the certificate timed over
`--repeats` fresh runs (median / max) and the falsifier once. Writes
terminal.json, terminal.md and terminal_margin.png (the report publishes
its own figure as docs/figures/terminal_margin.png).
"""

import argparse
import json
import sys
from pathlib import Path

from drake_ofnmpc.provenance import header
from drake_ofnmpc.studies.terminal_levels import (
    margin_figure,
    markdown,
    terminal_levels,
)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--repeats", type=int, default=3, help="fresh certificates timed per case"
    )
    p.add_argument(
        "--out", default="docs/benchmarks", help="folder of the .md/.json tables"
    )
    p.add_argument(
        "--figure",
        default="docs/benchmarks/terminal_margin.png",
        help="the margin figure",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = terminal_levels(args.repeats, say=lambda s: print(s, flush=True))
    fig = Path(args.figure)
    fig.parent.mkdir(parents=True, exist_ok=True)
    margin_figure(rows, fig)
    (out / "terminal.json").write_text(json.dumps(dict(rows=rows), indent=2))
    md = markdown(rows, fig.name)
    intro = (
        "Terminal level α of Ω_α = {X'PX ≤ α} (docs/theory.md §3.1), per built-in "
        f"scenario. Times: the certificate over {args.repeats} fresh runs "
        "(median / max), the falsifier once; single thread.\n\n"
    )
    (out / "terminal.md").write_text(header() + "\n" + intro + md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
