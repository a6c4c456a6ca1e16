"""argparse pieces shared by the `gcrsl` command line and the sweep scripts: a help
formatter that shows defaults, and number types whose errors name the bad value."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any


class HelpWithDefaults(argparse.HelpFormatter):
    """--help shows every option's default, unless its help already says what it is."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if "default" in text or default is None or default is False or not action.option_strings:
            return action.help
        if default is argparse.SUPPRESS:
            return action.help
        return f"{text} (default: {default})".lstrip()


def _at_least(kind: type, low: float, strict: bool) -> Callable[[str], Any]:
    """An argparse type: `kind(text)` that is > low (strict) or >= low; otherwise the
    one-line error that names the bad value and what is allowed (NaN is refused)."""
    noun, op = ("an integer" if kind is int else "a number"), (">" if strict else ">=")

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            expected = f"expected {noun} {op} {low:g}, got {text!r}"
            raise argparse.ArgumentTypeError(expected) from None
        if not (value > low if strict else value >= low):
            raise argparse.ArgumentTypeError(f"must be {op} {low:g}, got {value}")
        return value

    parse.__name__ = f"{'integer' if kind is int else 'number'} {op} {low:g}"  # for docs/cli.md
    return parse


positive_int = _at_least(int, 0, strict=True)
nonnegative_int = _at_least(int, 0, strict=False)
positive_float = _at_least(float, 0, strict=True)
nonnegative_float = _at_least(float, 0, strict=False)
