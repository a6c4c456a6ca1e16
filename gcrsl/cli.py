"""The `gcrsl` command line: collect, info, evaluate, train, report.

Errors in arguments or inputs print one line, `gcrsl: error: ...`, and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from gcrsl.datasets import COLLECTABLE, DEFAULT_TRANSITIONS, DatasetError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        sys.stderr.write(f"gcrsl: error: {message}\n")
        raise SystemExit(2)


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer > 0, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


def nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _cmd_collect(args: argparse.Namespace) -> int:
    from gcrsl.collect import collect

    start = time.perf_counter()
    path = collect(args.dataset, args.transitions, args.seed, args.out, progress=True)
    seconds = time.perf_counter() - start
    from gcrsl.datasets import read_metadata

    meta = read_metadata(path)
    rate = meta["transitions"] / seconds
    print(
        f"wrote {path}: {meta['transitions']} transitions, {meta['episodes']} episodes, "
        f"{seconds:.1f} s ({rate:,.0f} transitions/s)"
    )
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    import numpy as np

    from gcrsl.datasets import load_dataset

    data = load_dataset(args.path)
    lengths = data.episode_lengths
    info = {
        "path": str(Path(args.path).resolve()),
        "dataset": data.name,
        "seed": data.metadata["seed"],
        "generator_version": data.metadata["generator_version"],
        "transitions": len(data),
        "episodes": len(lengths),
        "episode_length": {
            "mean": float(lengths.mean()),
            "std": float(lengths.std()),
            "min": int(lengths.min()),
            "median": float(np.median(lengths)),
            "max": int(lengths.max()),
        },
        "terminal_fraction": float(data.terminals[data.episode_ends - 1].mean()),
    }
    if args.json:
        print(json.dumps(info, sort_keys=True))
    else:
        for key, value in info.items():
            print(f"{key}: {value}")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from gcrsl.evaluate import evaluate, reference_policy

    policy = reference_policy(args.policy, args.dataset, args.seed)
    result = evaluate(policy, args.dataset, episodes_per_pair=args.episodes, seed=args.seed)
    if args.json:
        print(
            json.dumps(
                {
                    "dataset": result.dataset,
                    "policy": args.policy,
                    "episodes_per_pair": result.episodes_per_pair,
                    "seed": result.seed,
                    "success": result.success,
                    "success_per_pair": result.success_per_pair,
                    "mean_length_per_pair": result.mean_length_per_pair,
                },
                sort_keys=True,
            )
        )
    else:
        print(
            f"{args.policy} on {args.dataset}: success {result.success:.3f} "
            f"({result.episodes_per_pair} episodes per pair, seed {result.seed})"
        )
        for label, value in result.success_per_pair.items():
            mean_len = result.mean_length_per_pair[label]
            print(f"  {label:>14}  success {value:.2f}  mean length {mean_len:.0f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gcrsl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("collect", help="collect a pointmaze stitching dataset")
    p.add_argument(
        "dataset", choices=COLLECTABLE, metavar="DATASET", help=f"one of {', '.join(COLLECTABLE)}"
    )
    p.add_argument(
        "--transitions",
        type=positive_int,
        default=DEFAULT_TRANSITIONS,
        help="at least this many transitions, whole episodes (default 10^6)",
    )
    p.add_argument("--seed", type=nonnegative_int, default=0)
    p.add_argument("--out", type=Path, help="output file (default: the data directory)")
    p.set_defaults(func=_cmd_collect)

    p = sub.add_parser("info", help="validate a dataset file and print its statistics")
    p.add_argument("path", type=Path)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("evaluate", help="evaluate a reference policy on the test pairs")
    p.add_argument(
        "dataset", choices=COLLECTABLE, metavar="DATASET", help=f"one of {', '.join(COLLECTABLE)}"
    )
    p.add_argument("--policy", choices=("oracle", "random"), required=True)
    p.add_argument("--episodes", type=positive_int, default=10, help="episodes per test pair")
    p.add_argument("--seed", type=nonnegative_int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_evaluate)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (DatasetError, ValueError, OSError) as exc:
        sys.stderr.write(f"gcrsl: error: {exc}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
