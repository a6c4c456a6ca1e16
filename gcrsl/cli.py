"""The `gcrsl` command line: collect, info, evaluate, train, labels, ant-policy (the method, no Ray
or MLflow; sweeps and their reports are the platform's: sweeps/*.py, `python -m sweeps.report`).

Errors in arguments or inputs, found before any compute starts, print one line,
`gcrsl: error: ...`, and exit with status 2. A failure once compute has begun (collection,
VAE training, updates, evaluation) is not bad input: it shows its traceback and exits 1.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from gcrsl.argtypes import (
    HelpWithDefaults,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
)
from gcrsl.choices import ALGOS, AUGMENTATIONS, DEFAULT_TRANSITIONS, DEVICES, PRECISIONS
from gcrsl.mazes import PAIR_SETS, TASKS, get_task

_AFTER_COMPUTE = "_gcrsl_after_compute"  # marks an exception raised once compute began


@contextlib.contextmanager
def computing() -> Iterator[None]:
    """The compute part of a command: what fails in it keeps its traceback (exit 1)."""
    try:
        yield
    except BaseException as exc:
        setattr(exc, _AFTER_COMPUTE, True)
        raise


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        sys.stderr.write(f"gcrsl: error: {message}\n")
        raise SystemExit(2)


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
        # the xy the CVAE models (next achieved goals), metres: its standardisation
        "goal_xy": {
            "mean": data.next_achieved_goals.mean(0).tolist(),
            "std": data.next_achieved_goals.std(0).tolist(),
        },
    }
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


def _parse_override(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, raw = text.split("=", 1)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw  # a bare string such as augment=tgda
    return key.strip(), value


def train_config_from_args(args: argparse.Namespace):
    """The TrainConfig that `gcrsl train` arguments describe (validated)."""
    from gcrsl.config import TrainConfig, flag_keys

    raw: dict = {
        "algo": args.algo,
        "dataset": args.dataset,
        "seed": args.seed,
    }
    flags = {
        "m": args.m,
        "context": args.context,
        "steps": args.steps,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
        "transitions": args.transitions,
        "threads": args.threads,
        "device": args.device,
        "augment": args.augment,
        "eval_pairs": args.pairs,
    }
    raw.update({k: v for k, v in flags.items() if v is not None})
    # --precision is all three precisions; --set vae.precision=... after it splits them
    raw.update(flag_keys(L=args.L, precision=args.precision))
    raw.update(args.set or [])
    return TrainConfig.from_dict(raw)


def _cmd_train(args: argparse.Namespace) -> int:
    from gcrsl.collect import check_dataset_available
    from gcrsl.compute import resolve_device
    from gcrsl.labels import LabelCache
    from gcrsl.train import check_run_dir, train

    # everything that can be bad input is checked here, before any compute
    config = train_config_from_args(args)
    check_dataset_available(config, args.data_dir)  # antmaze: the ant policy's weights
    device = resolve_device(config.device)  # an absent GPU is an error before any compute
    if args.run_dir:
        check_run_dir(config, args.run_dir)  # a run dir of another config
    cache = LabelCache(args.cache_dir)  # a bad cache path or URI
    quiet = args.json
    if not quiet:
        print(f"device {device}, precision {config.precision}", flush=True)

    def report(step: int, metrics: dict, checkpoint) -> None:
        if not quiet:
            print(
                f"step {step:>7}  success {metrics['eval/success']:.3f}  "
                f"loss {metrics['train/loss']:.4f}  {metrics['time/step_ms']:.1f} ms/step",
                flush=True,
            )

    with computing():
        result = train(
            config,
            run_dir=args.run_dir,
            callback=report,
            data_dir=args.data_dir,
            cache=cache,
            progress=not quiet and sys.stderr.isatty(),
        )
    if args.json:
        print(
            json.dumps(
                {
                    "config": result.config.to_dict(),
                    "metrics": result.metrics,
                    "resumed_from": result.resumed_from,
                },
                sort_keys=True,
            )
        )
    else:
        print(
            f"final success {result.metrics.get('eval/success', float('nan')):.3f} "
            f"after {result.config.steps} steps"
        )
    return 0


def _ant_training():
    """gcrsl.ant_training, or a one-line error without the [ant] extra (stable-baselines3)."""
    try:
        from gcrsl.ant import training as ant_training
    except ModuleNotFoundError as exc:
        raise ValueError(
            f"training or exporting the ant policy needs the [ant] extra ({exc.name} is "
            "missing): pip install -e '.[ant]'"
        ) from None
    return ant_training


def _cmd_ant_policy_train(args: argparse.Namespace) -> int:
    from gcrsl.ant.policy import AntTrainingConfig

    ant_training = _ant_training()
    # every config key that has a flag (lr keeps SAC's default)
    keys = [f.name for f in dataclasses.fields(AntTrainingConfig) if hasattr(args, f.name)]
    if args.init_from:  # absolute, as the run's record keeps it
        args.init_from = str(Path(args.init_from).expanduser().resolve())
    config = AntTrainingConfig(**{k: getattr(args, k) for k in keys})
    config.validate()
    from gcrsl.datasets import check_writable

    ant_training.check_run_dir(args.out, config)  # before check_writable makes the dir
    check_writable(args.out / "config.json")
    with computing():
        record = ant_training.train_ant_policy(args.out, config, progress=not args.json)
    if args.json:
        print(json.dumps(record["final"]))
    else:
        print(f"wrote {args.out / 'ant_policy.pt'} and its record ant_policy.json")
    return 0


def _cmd_ant_policy_export(args: argparse.Namespace) -> int:
    record = _ant_training().export_run_actor(args.out, args.to)
    print(json.dumps(record) if args.json else f"wrote {record['weights']} "
          f"(the actor at {record['env_steps']} env steps of {record['run']})")  # fmt: skip
    return 0


def _cmd_ant_policy_evaluate(args: argparse.Namespace) -> int:
    from gcrsl.ant.policy import SHIPPED_WEIGHTS, AntPolicy, ReachingTask, reaching_success

    policy = AntPolicy.load(args.weights or SHIPPED_WEIGHTS)
    task = ReachingTask(distance=(args.distance, args.distance), steps=args.steps)
    with computing():
        result = reaching_success(policy, args.trials, task, seed=args.seed, actions=args.actions)
    result["weights"] = str(args.weights or SHIPPED_WEIGHTS)
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"reached ({args.actions} actions) {result['success']:.3f} of {args.trials} targets "
            f"{args.distance} m away "
            f"within {args.steps} steps (median {result['median_steps'] or 0:.0f}); "
            f"fell {result['fell']:.3f}"
        )
    return 0


def _cmd_labels(args: argparse.Namespace) -> int:
    from gcrsl.labels import CEILING_MARGIN, LabelCache

    if args.cache_dir and "://" not in args.cache_dir and not Path(args.cache_dir).is_dir():
        raise ValueError(f"--cache-dir {args.cache_dir} is not a directory")
    cache = LabelCache(args.cache_dir)  # None: GCRSL_CACHE_DIR, as `gcrsl train` uses
    if not args.keys:  # the list
        rows = [
            {
                "key": m["key"],
                "dataset": m["dataset"],
                "seed": m["seed"],
                "columns": m["vae"]["goals_per_transition"]
                + (m["vae"]["augmented_goals"] if m["vae"]["augment"] != "none" else 0),
                **{k: m["vae"][k] for k in ("augment", "label_precision", "goal_discount")},
                "seconds": round(sum(m["seconds"].values()), 1),
            }
            for m in cache.entries()
        ]
        # sets stopped part way (or being computed now): what the next computation resumes
        partial = [{"key": p["key"], "status": "partial", "vae_trained": p["vae"],
                    "columns_done": p["columns"]} for p in cache.in_progress()]  # fmt: skip
        if args.json:
            print(json.dumps([{**r, "status": "whole"} for r in rows] + partial, sort_keys=True))
            return 0
        if not rows and not partial:
            print(f"no label sets in {cache.uri}")
        for row in rows:
            print("  ".join(f"{k} {v}" for k, v in row.items()))
        for p in partial:
            done = ", ".join(
                f"{name} {c['done']:,} of {c['rows']:,} rows"
                for name, c in p["columns_done"].items()
            )
            vae = "VAE trained" if p["vae_trained"] else "VAE not saved"
            print(f"key {p['key']}  partial: {vae}; {done or 'no labels saved'}")
        return 0
    keys = [cache.resolve_key(prefix) for prefix in args.keys]  # all checked before reading
    described = [cache.load(key).describe() for key in keys]
    if args.json:
        print(json.dumps(described, sort_keys=True))
        return 0
    for d in described:
        print(f"{d['key']}  {d['dataset']}  seed {d['seed']}  augment {d['augment']}")
        print(f"  log p floor {d['log_density_floor']:.3f}  labels {d['label_min']:.3f} .. "
              f"{d['label_max']:.3f}")  # fmt: skip
        for kind in ("hindsight", "augmented"):
            if kind in d:
                k = d[kind]
                pct = "  ".join(f"p{q} {v:.3f}" for q, v in k["log_density_percentiles"].items())
                near = (
                    f"; within {CEILING_MARGIN} of the ceiling {d['log_density_ceiling']:.3f}"
                    f" {k['share_near_ceiling']:.2%}"
                    if "share_near_ceiling" in k
                    else ""
                )
                print(f"  {kind}: {k['labels']} labels; log p {pct}; at the floor "
                      f"{k['share_at_floor']:.2%}{near}")  # fmt: skip
    return 0


def _add_ant_policy(ant: argparse.ArgumentParser) -> None:
    # torch comes with these: only `gcrsl ant-policy ...` builds this parser
    from gcrsl.ant.policy import ACTIONS, SAC_IMPLEMENTATIONS, TRAINING_TARGETS, AntTrainingConfig

    verbs = ant.add_subparsers(dest="verb", parser_class=_Parser, required=True)
    p = verbs.add_parser(
        "train", help="SAC in the open arena (needs the [ant] extra)",
        formatter_class=HelpWithDefaults,
    )  # fmt: skip
    p.add_argument("--out", type=Path, required=True, help="run dir; a rerun resumes from it")
    d = AntTrainingConfig()  # the defaults are the config's own
    p.add_argument("--steps", type=positive_int, default=d.steps, help="env steps in all")
    p.add_argument("--seed", type=nonnegative_int, default=d.seed, help="seed of the run")
    p.add_argument("--envs", type=positive_int, default=d.envs, help="ants stepped together")
    p.add_argument("--hidden", type=positive_int, default=d.hidden, help="units per layer (2)")
    p.add_argument(
        "--gradient-steps",
        type=positive_int,
        default=d.gradient_steps,
        help="SAC updates per vectorised step",
    )
    p.add_argument(
        "--learning-starts",
        type=nonnegative_int,
        default=d.learning_starts,
        help="env steps before the first update: random actions, or with --init-from the "
        "loaded policy's",
    )
    p.add_argument("--batch-size", type=positive_int, default=d.batch_size, help="SAC minibatch")
    p.add_argument("--save-every", type=positive_int, default=d.save_every, help="env steps")
    p.add_argument("--eval-trials", type=positive_int, default=d.eval_trials, help="per point")
    p.add_argument("--buffer-size", type=positive_int, default=d.buffer_size, help="transitions")
    p.add_argument("--threads", type=positive_int, default=d.threads, help="torch threads")
    for key, help_text in (
        ("progress_reward", "reward per metre closer to the target"),
        ("reach_bonus", "reward on reaching a target"),
        ("healthy_reward", "reward per step not fallen"),
        ("fall_penalty", "reward subtracted on falling"),
        ("ctrl_cost", "cost per unit of squared torque"),
    ):
        p.add_argument(
            f"--{key.replace('_', '-')}", type=nonnegative_float, default=getattr(d, key),
            help=help_text,
        )  # fmt: skip
    p.add_argument(
        "--flush-denormal", action=argparse.BooleanOptionalAction, default=d.flush_denormal,
        help="compute subnormal floats as 0 in SAC's updates (faster on x86)",
    )  # fmt: skip
    p.add_argument(
        "--targets", choices=TRAINING_TARGETS, default=d.targets,
        help="points: targets 1-6 m away; paths: the pursuit point on cell paths to random "
        "goal cells, as the antmaze oracle walks",
    )  # fmt: skip
    p.add_argument(
        "--path-lookahead", type=positive_float, default=d.path_lookahead, metavar="M",
        help="--targets paths: metres ahead on the path",
    )  # fmt: skip
    p.add_argument(
        "--init-from", default=d.init_from, metavar="RUN_DIR",
        help="start a new run from this run's SAC model (not its replay buffer)",
    )  # fmt: skip
    p.add_argument(
        "--sac", choices=SAC_IMPLEMENTATIONS, default=d.sac,
        help="whose SAC: gcrsl/sac.py, or stable-baselines3's (the same algorithm, slower)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the final curve point as JSON")
    p.set_defaults(func=_cmd_ant_policy_train)
    p = verbs.add_parser(
        "export", help="a run's latest actor as weights (also mid-run)",
        formatter_class=HelpWithDefaults,
    )  # fmt: skip
    p.add_argument("--out", type=Path, required=True, help="the run dir of `train`")
    p.add_argument(
        "--to", type=Path, required=True,
        help="the weights file to write (.pt; {env_steps} in it becomes the run's env steps)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the record as JSON")
    p.set_defaults(func=_cmd_ant_policy_export)
    p = verbs.add_parser(
        "evaluate", help="reaching trials in the open arena", formatter_class=HelpWithDefaults
    )
    p.add_argument("--weights", type=Path, help="ant_policy.pt (default: the shipped weights)")
    p.add_argument("--trials", type=positive_int, default=200, help="trials, all at once")
    p.add_argument("--distance", type=positive_float, default=4.0, help="metres to the target")
    p.add_argument("--steps", type=positive_int, default=300, help="env steps (50 ms) a trial has")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the trials")
    p.add_argument(
        "--actions",
        choices=ACTIONS,
        default="sampled",
        help="sample the policy's Gaussian (as collection does) or take its mean",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_ant_policy_evaluate)


def _add_ant_lookahead(p: argparse.ArgumentParser) -> None:
    from gcrsl.control import ANT_LOOKAHEAD

    p.add_argument(
        "--ant-lookahead",
        type=nonnegative_float,
        default=ANT_LOOKAHEAD,
        metavar="M",
        help="antmaze: the ant heads for the point M metres ahead on the planned path; 0: "
        "the reference's cell-centre waypoints (docs/datasets.md)",
    )


def _add_collect(p: argparse.ArgumentParser) -> None:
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
    _add_ant_lookahead(p)
    p.set_defaults(func=_cmd_collect)


def _add_info(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", type=Path)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_info)


def _add_evaluate(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", choices=TASKS, metavar="DATASET", help=f"one of {', '.join(TASKS)}")
    p.add_argument("--policy", choices=("oracle", "random"), required=True)
    p.add_argument(
        "--ant-policy", type=Path, help="antmaze oracle: ant policy weights (default: shipped)"
    )
    _add_ant_lookahead(p)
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


def _add_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--algo", choices=ALGOS, required=True)
    p.add_argument(
        "--dataset", choices=TASKS, required=True, metavar="DATASET",
        help=f"one of {', '.join(TASKS)}",
    )  # fmt: skip
    p.add_argument(
        "--augment",
        choices=AUGMENTATIONS,
        help="goal augmentation (default: tgda for gcreinsl-*, whose augmented goals get Q "
        "labels, docs/algorithms.md; none for rvs and dt)",
    )
    p.add_argument("--m", type=float, help="expectile in (0, 1) (GCReinSL; default: paper)")
    p.add_argument("--context", type=int, help="DT context K >= 2 (default: paper)")
    p.add_argument("--L", type=int, help="importance samples per Q label (GCReinSL; default 500)")
    p.add_argument("--steps", type=positive_int, help="gradient updates (default: paper)")
    p.add_argument("--eval-every", type=positive_int, help="updates between evaluations")
    p.add_argument("--eval-episodes", type=positive_int, help="episodes per pair (10)")
    p.add_argument(
        "--pairs",
        choices=PAIR_SETS,
        default=None,
        help="test: the reported tasks; validation: tasks disjoint from them, for choosing "
        "variants and hyperparameters (default: test; docs/reproduction.md)",
    )
    p.add_argument("--transitions", type=positive_int, help="dataset size (10^6)")
    p.add_argument("--threads", type=positive_int, help="torch threads")
    p.add_argument(
        "--device", choices=DEVICES, help="auto (default: CUDA if torch sees a GPU), cpu, cuda"
    )
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        help="auto, fp32 or bf16 for the policy updates, the VAE training and the Q-label "
        "estimator at once (auto: bf16 where the device has native bf16 matmuls, CUDA or a CPU "
        "with AMX or AVX512-BF16, else fp32). Unset: auto for the updates and the VAE, fp32 for "
        "the estimator (docs/benchmarks.md); --set vae.precision=... / "
        "vae.label_precision=... sets those apart",
    )
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the run")
    p.add_argument(
        "--set",
        type=_parse_override,
        action="append",
        metavar="KEY=VALUE",
        help="any other config key, e.g. --set vae.steps=20000 --set lr=3e-4",
    )
    p.add_argument("--run-dir", type=Path, help="checkpoints and metrics here; rerun resumes")
    p.add_argument("--data-dir", type=Path, help="datasets (default $GCRSL_DATA_DIR)")
    p.add_argument("--cache-dir", help="Q-label cache, path or URI (default $GCRSL_CACHE_DIR)")
    p.add_argument("--json", action="store_true", help="print the final metrics as JSON")
    p.set_defaults(func=_cmd_train)


def _add_labels(p: argparse.ArgumentParser) -> None:
    p.add_argument("keys", nargs="*", metavar="KEY", help="keys or unique key prefixes to describe")
    p.add_argument("--cache-dir", help="the label cache, a path or URI (default: "
                   "GCRSL_CACHE_DIR's; a sweep's is STORAGE/label_cache)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_labels)


COMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None]]] = {
    "collect": ("collect a stitching dataset", _add_collect),
    "info": ("validate a dataset file and print its statistics", _add_info),
    "evaluate": ("evaluate a reference policy on the test (or validation) pairs", _add_evaluate),
    "train": ("train and evaluate one run", _add_train),
    "labels": (
        "list a label cache's sets, or describe some (log p percentiles per goal kind)",
        _add_labels,
    ),
    "ant-policy": (
        "train or evaluate the goal-reaching ant policy that collects antmaze data",
        _add_ant_policy,
    ),
}


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser; with `argv`, only the command that argv names gets its options
    (the others keep their names and help), so that `gcrsl --help` and a bad argument
    import nothing that another command needs (`ant-policy` brings torch)."""
    parser = _Parser(prog="gcrsl", description=_description(), formatter_class=HelpWithDefaults)
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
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
        if getattr(exc, _AFTER_COMPUTE, False):
            raise  # a failure, not bad input: the traceback says where (exit 1)
        sys.stderr.write(f"gcrsl: error: {exc}\n")
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
