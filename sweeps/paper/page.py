"""Rewriting the page: the text between `<!-- paper:NAME -->` and `<!-- /paper:NAME -->` is
what `BLOCKS[NAME]` renders; `build` says which blocks are stale or missing."""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

from sweeps.paper.manifest import BLOCKS
from sweeps.paper.sources import PAGE

MARKER = re.compile(r"<!-- (/?)paper:([\w.-]+) -->")


class PageError(ValueError):
    pass


def rewrite(text: str, render: Callable[[str], str]) -> tuple[str, list[str]]:
    """The page with every block's content replaced by `render(name)`, and the names of
    the blocks whose content changed. A start marker without its end marker, an end
    marker without a start, an unknown name (`render` raises KeyError) and a block that
    appears twice are a PageError naming the block."""
    out, stale, seen, pos, skip = [], [], set(), 0, 0
    for match in MARKER.finditer(text):
        if match.start() < skip:
            continue  # the end marker of the block just handled
        closing, name = match.groups()
        line = text.count("\n", 0, match.start()) + 1
        if closing:
            raise PageError(f"block {name}: end marker on line {line} without a start marker")
        if name in seen:
            raise PageError(f"block {name}: on the page twice (line {line})")
        seen.add(name)
        end_marker = f"<!-- /paper:{name} -->"
        end = text.find(end_marker, match.end())
        other = MARKER.search(text, match.end())
        if end < 0 or (other and other.start() < end):
            raise PageError(f"block {name}: no end marker <!-- /paper:{name} --> after line {line}")
        try:
            body = render(name)
        except KeyError as exc:
            if exc.args and exc.args[0] == name:
                raise PageError(f"unknown block {name} on line {line}") from None
            raise
        out.append(text[pos : match.end()])
        if text[match.end() : end] != body:
            stale.append(name)
        out.append(body)
        pos, skip = end, end + len(end_marker)
    out.append(text[pos:])
    return "".join(out), stale


def render_block(name: str) -> str:
    block = BLOCKS[name]
    body = block.render()
    return body if block.inline else f"\n{body}\n"


def build(page: Path = PAGE) -> tuple[str, list[str], list[str]]:
    """(the regenerated page, the stale blocks, the manifest's blocks missing from it)."""
    text = page.read_text()
    new, stale = rewrite(text, render_block)
    present = set(MARKER.findall(text))
    missing = [n for n in BLOCKS if ("", n) not in present]
    return new, stale, missing


def write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
