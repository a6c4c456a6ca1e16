"""`gcrsl collect`, `gcrsl info` and `gcrsl evaluate`: the datasets and the reference
policies. Each handler imports what it runs when it runs (so --help loads no torch)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from gcrsl.argtypes import (
    nonnegative_float,
    nonnegative_int,
    positive_int,
)
from gcrsl.choices import DEFAULT_TRANSITIONS
from gcrsl.commands.base import computing
from gcrsl.mazes import PAIR_SETS, TASKS, get_task


def _cmd_collect(args: argparse.Namespace) -> int:
    from gcrsl.collect import check_collectable, collect
    from gcrsl.datasets import check_writable

    check_collectable(args.dataset, args.ant_policy)  # antmaze: the ant policy's weights
    if args.out is not None:
        check_writable(args.out)  # before collecting, not after
    start = time.perf_counter()
    with computing():
        path = collect(
            args.dataset,
            args.transitions,
            args.seed,
            args.out,
            progress=True,
            ant_weights=args.ant_policy,
            ant_lookahead=args.ant_lookahead,
        )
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

    from gcrsl.readers import file_kind, read_dataset

    data = read_dataset(args.path, args.dataset)
    lengths = data.episode_lengths
    info = {
        "path": str(Path(args.path).resolve()),
        "format": file_kind(args.path),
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
        # the xy the CVAE models (next achieved goals), metres: its standardisation
        "goal_xy": {
            "mean": data.next_achieved_goals.mean(0).tolist(),
            "std": data.next_achieved_goals.std(0).tolist(),
        },
    }
    if data.rewards is not None:  # D4RL's antmaze-v2: the sparse reward's share of rows
        info["reward_fraction"] = float((data.rewards > 0).mean())
    if args.json:
        print(json.dumps(info, sort_keys=True))
    else:
        for key, value in info.items():
            print(f"{key}: {value}")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from gcrsl.evaluate import evaluate, reference_policy

    policy = reference_policy(
        args.policy, args.dataset, args.seed, args.ant_policy, args.ant_lookahead, args.ant_actions
    )
    with computing():
        pairs = get_task(args.dataset).pairs(args.pairs)
        result = evaluate(
            policy, args.dataset, args.episodes, seed=args.seed, horizon=args.horizon, pairs=pairs
        )
    ant_controller = {}  # how the ant oracle walked, for the record
    if args.policy == "oracle" and get_task(args.dataset).robot == "ant":
        ant_controller = {"ant_lookahead": args.ant_lookahead, "ant_actions": args.ant_actions}
    if args.json:
        print(
            json.dumps(
                {
                    "dataset": result.dataset,
                    "policy": args.policy,
                    "pairs": args.pairs,
                    "episodes_per_pair": result.episodes_per_pair,
                    "seed": result.seed,
                    "success": result.success,
                    "success_per_pair": result.success_per_pair,
                    "mean_length_per_pair": result.mean_length_per_pair,
                    "horizon": result.horizon,
                    **ant_controller,
                },
                sort_keys=True,
            )
        )
    else:
        print(
            f"{args.policy} on {args.dataset} ({args.pairs} pairs): success {result.success:.3f} "
            f"({result.episodes_per_pair} episodes per pair, seed {result.seed})"
        )
        for label, value in result.success_per_pair.items():
            mean_len = result.mean_length_per_pair[label]
            print(f"  {label:>14}  success {value:.2f}  mean length {mean_len:.0f}")
    return 0


def add_ant_lookahead(p: argparse.ArgumentParser) -> None:
    from gcrsl.control import ANT_LOOKAHEAD

    p.add_argument(
        "--ant-lookahead",
        type=nonnegative_float,
        default=ANT_LOOKAHEAD,
        metavar="M",
        help="antmaze: the ant heads for the point M metres ahead on the planned path; 0: "
        "the reference's cell-centre waypoints (docs/datasets.md)",
    )


def add_collect(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", choices=TASKS, metavar="DATASET", help=f"one of {', '.join(TASKS)}")
    p.add_argument(
        "--transitions",
        type=positive_int,
        default=DEFAULT_TRANSITIONS,
        help="at least this many transitions, whole episodes (default 10^6)",
    )
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the run")
    p.add_argument("--out", type=Path, help="output file (default: the data directory)")
    p.add_argument(
        "--ant-policy", type=Path, help="antmaze: ant policy weights (default: the shipped ones)"
    )
    add_ant_lookahead(p)
    p.set_defaults(func=_cmd_collect)


def add_info(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "path",
        type=Path,
        help="a dataset: our Parquet file, a D4RL hdf5 file or a Minari dataset directory",
    )
    p.add_argument(
        "--dataset",
        choices=TASKS,
        metavar="DATASET",
        help="the task a D4RL or Minari file is read as, where its name does not say",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_info)


def add_evaluate(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", choices=TASKS, metavar="DATASET", help=f"one of {', '.join(TASKS)}")
    p.add_argument("--policy", choices=("oracle", "random"), required=True)
    p.add_argument(
        "--ant-policy", type=Path, help="antmaze oracle: ant policy weights (default: shipped)"
    )
    add_ant_lookahead(p)
    from gcrsl.control import ANT_ACTIONS, ANT_ORACLE_ACTIONS  # numpy only

    p.add_argument(
        "--ant-actions",
        choices=ANT_ACTIONS,
        default=ANT_ORACLE_ACTIONS,
        help="antmaze oracle: the ant policy's mean action (the controller without noise), "
        "or sampled from its Gaussian as when collecting",
    )
    p.add_argument("--episodes", type=positive_int, default=10, help="episodes per pair")
    p.add_argument(
        "--pairs",
        choices=PAIR_SETS,
        default="test",
        help="test: the reported tasks; validation: tasks disjoint from them, for choosing "
        "variants and hyperparameters (docs/reproduction.md)",
    )
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the run")
    p.add_argument(
        "--horizon",
        type=positive_int,
        help="env steps per episode (default: the dataset's, reference facts: point "
        "300/600/800, ant 700/1000/1000); a longer one tells a slow policy from a stuck one",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_evaluate)
