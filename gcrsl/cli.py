"""The `gcrsl` command line: collect, info, evaluate, train, labels, ant-policy (the method, no Ray
or MLflow; sweeps and their reports are the platform's: sweeps/*.py, `python -m sweeps.report`).

Errors in arguments or inputs, found before any compute starts, print one line,
`gcrsl: error: ...`, and exit with status 2. A failure once compute has begun (collection,
VAE training, updates, evaluation) is not bad input: it shows its traceback and exits 1.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from gcrsl.argtypes import HelpWithDefaults
from gcrsl.commands.ant_policy import add_ant_policy
from gcrsl.commands.base import AFTER_COMPUTE, Parser, computing
from gcrsl.commands.data import add_collect, add_evaluate, add_info
from gcrsl.commands.labels import add_labels
from gcrsl.commands.train import add_train, train_config_from_args

__all__ = ["COMMANDS", "build_parser", "computing", "main", "train_config_from_args"]


COMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None]]] = {
    "collect": ("collect a stitching dataset", add_collect),
    "info": ("validate a dataset file and print its statistics", add_info),
    "evaluate": ("evaluate a reference policy on the test (or validation) pairs", add_evaluate),
    "train": ("train and evaluate one run", add_train),
    "labels": (
        "list a label cache's sets, or describe some (log p percentiles per goal kind)",
        add_labels,
    ),
    "ant-policy": (
        "train or evaluate the goal-reaching ant policy that collects antmaze data",
        add_ant_policy,
    ),
}


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser; with `argv`, only the command that argv names gets its options
    (the others keep their names and help), so that `gcrsl --help` and a bad argument
    import nothing that another command needs (`ant-policy` brings torch)."""
    parser = Parser(prog="gcrsl", description=_description(), formatter_class=HelpWithDefaults)
    sub = parser.add_subparsers(dest="command", parser_class=Parser)
    words = [w for w in argv if not w.startswith("-")] if argv is not None else None
    for name, (text, add_options) in COMMANDS.items():
        p = sub.add_parser(name, help=text, formatter_class=HelpWithDefaults)
        if words is None or words[:1] == [name]:
            add_options(p)
    return parser


def _description() -> str:
    """The module docstring's first paragraph, on one line."""
    return " ".join(__doc__.split("\n\n")[0].split())


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if args.command is None:  # plain `gcrsl`: what it can do, not an error
        parser.print_help()
        return 0
    try:
        return args.func(args)
    # a DatasetError is a ValueError, a FileNotFoundError an OSError
    except (ValueError, OSError) as exc:
        if getattr(exc, AFTER_COMPUTE, False):
            raise  # a failure, not bad input: the traceback says where (exit 1)
        sys.stderr.write(f"gcrsl: error: {exc}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
