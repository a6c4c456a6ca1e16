"""Build every number table of docs/reproduction.md from the committed records.

    python -m sweeps.paper                 # rewrite the generated blocks of the page in place
    python -m sweeps.paper --check         # exit 1 naming the blocks that differ from the records
    python -m sweeps.paper --figures DIR   # one PNG per paper figure

Each `<!-- paper:NAME -->` ... `<!-- /paper:NAME -->` block of the page is what `BLOCKS[NAME]`
(manifest.py) renders (render.py) from the reports of `REPORTS` (sources.py); page.py rewrites
the blocks, figures.py draws the PNGs. Refresh after committing a record, then commit the page.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sweeps.paper.figures import FIGURES, PUBLISHED, figures
from sweeps.paper.manifest import BLOCKS, CLAIMS, Block, claims, fill, signs
from sweeps.paper.page import MARKER, PageError, build, render_block, rewrite, write_atomic
from sweeps.paper.render import interval, num, pair_name, span, steps_text, table
from sweeps.paper.sources import PAGE, REPORTS, RESULTS, ROOT, Source, record, report, row

__all__ = [
    "BLOCKS",
    "CLAIMS",
    "FIGURES",
    "MARKER",
    "PAGE",
    "PUBLISHED",
    "REPORTS",
    "RESULTS",
    "ROOT",
    "Block",
    "PageError",
    "Source",
    "build",
    "claims",
    "figures",
    "fill",
    "interval",
    "main",
    "num",
    "pair_name",
    "record",
    "render_block",
    "report",
    "rewrite",
    "row",
    "signs",
    "span",
    "steps_text",
    "table",
    "write_atomic",
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sweeps.paper", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--page", type=Path, default=PAGE)
    parser.add_argument("--check", action="store_true", help="exit 1 if any block is stale")
    parser.add_argument("--figures", type=Path, metavar="DIR", help="write one PNG per figure")
    args = parser.parse_args(argv)
    try:
        new, stale, missing = build(args.page)
    except (PageError, ValueError) as exc:
        sys.stderr.write(f"paper: error: {exc}\n")
        return 2
    if missing:
        sys.stderr.write(f"paper: error: blocks not on the page: {', '.join(missing)}\n")
        return 2
    if args.figures:
        for path in figures(args.figures):
            print(f"wrote {path}")
    if args.check:
        if stale:
            sys.stderr.write(
                f"paper: {args.page} is stale in {len(stale)} block(s): {', '.join(stale)}; "
                "run python -m sweeps.paper\n"
            )
            return 1
        print(f"{args.page}: {len(BLOCKS)} blocks agree with the records")
        return 0
    if stale:
        write_atomic(args.page, new)
    print(
        f"{args.page}: rewrote {len(stale)} of {len(BLOCKS)} blocks"
        + (f" ({', '.join(stale)})" if stale else "")
    )
    return 0
