"""Atomic local file writes: a reader sees the old file or the new one, never a part of one.

The one way this project writes a local file that someone else may read (datasets,
checkpoints, run records, reports, benchmark results): a temporary file in the same folder,
flushed and fsynced, given the usual permissions, renamed over the target, and the folder
fsynced so the rename survives a crash. On any failure the temporary file is removed.
Remote stores (pyarrow filesystems) have their own commit protocol in gcrsl.labels.cache.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

Writer = Callable[[IO[bytes]], Any]


def atomic_write(path: Path | str, content: bytes | str | Writer) -> Path:
    """Write `content` to `path` atomically and return the resolved path.

    `content` is bytes, text (UTF-8), or a function that writes to a binary file object."""
    path = Path(path).expanduser().resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            if callable(content):
                content(f)
            else:
                f.write(content.encode() if isinstance(content, str) else content)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)
    return path


def atomic_write_json(path: Path | str, payload: Any, indent: int | None = 2) -> Path:
    """`payload` as sorted JSON with a final newline, written atomically."""
    return atomic_write(path, json.dumps(payload, indent=indent, sort_keys=True) + "\n")


def atomic_write_lines(path: Path | str, lines: list[str]) -> Path:
    """One line per item (no trailing newline when empty), written atomically."""
    return atomic_write(path, "\n".join(lines) + ("\n" if lines else ""))


def aside_name(path: str) -> str:
    """Where an unreadable file is moved so it is rebuilt but kept for inspection: the same
    name with a `.corrupt-<time>-<pid>` suffix (any filesystem's path string)."""
    return f"{path}.corrupt-{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"


def set_aside(path: Path, reason: str) -> Path:
    """Move an unreadable file out of the way (kept for inspection) and say so on stderr."""
    aside = Path(aside_name(str(path)))
    os.replace(path, aside)
    print(f"gcrsl: {path} is unreadable ({reason}); moved it to {aside}", file=sys.stderr)
    return aside


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # some filesystems do not open folders; the rename itself has happened
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
