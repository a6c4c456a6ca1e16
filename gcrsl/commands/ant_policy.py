"""`gcrsl ant-policy train|export|evaluate`: the goal-reaching ant policy. Its options come
from gcrsl.ant.policy (torch), so only `gcrsl ant-policy ...` builds this parser."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from gcrsl.argtypes import (
    HelpWithDefaults,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
)
from gcrsl.commands.base import Parser, computing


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


def add_ant_policy(ant: argparse.ArgumentParser) -> None:
    # torch comes with these: only `gcrsl ant-policy ...` builds this parser
    from gcrsl.ant.policy import ACTIONS, SAC_IMPLEMENTATIONS, TRAINING_TARGETS, AntTrainingConfig

    verbs = ant.add_subparsers(dest="verb", parser_class=Parser, required=True)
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
        help="whose SAC: gcrsl/ant/sac.py, or stable-baselines3's (the same algorithm, slower)",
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
