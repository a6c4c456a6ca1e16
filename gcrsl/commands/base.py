"""What every command shares: the parser that errors in one line, and `computing`, which
marks a failure once compute has begun (a traceback, exit 1) apart from bad input (exit 2)."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator

AFTER_COMPUTE = "_gcrsl_after_compute"  # marks an exception raised once compute began


@contextlib.contextmanager
def computing() -> Iterator[None]:
    """The compute part of a command: what fails in it keeps its traceback (exit 1)."""
    try:
        yield
    except BaseException as exc:
        setattr(exc, AFTER_COMPUTE, True)
        raise


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        sys.stderr.write(f"gcrsl: error: {message}\n")
        raise SystemExit(2)
