"""`gcrsl train`: one run of the method from its flags (`train_config_from_args`). The
handler imports the trainer when it runs (so --help loads no torch)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gcrsl.argtypes import nonnegative_int, positive_int
from gcrsl.choices import ALGOS, AUGMENTATIONS, DEVICES, PRECISIONS
from gcrsl.commands.base import computing
from gcrsl.mazes import PAIR_SETS, TASKS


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

    dataset = args.dataset
    if args.data is not None:  # a user's file: absolute (trials run elsewhere), and its task
        from gcrsl.readers import dataset_name

        args.data = args.data.expanduser().resolve()
        dataset = dataset or dataset_name(args.data)
        if dataset is None:
            raise ValueError(f"cannot tell which dataset {args.data} holds; pass --dataset")
    elif dataset is None:
        raise ValueError("--dataset is required (or --data FILE, a dataset file)")
    raw: dict = {
        "algo": args.algo,
        "dataset": dataset,
        "seed": args.seed,
    }
    if args.data is not None:
        raw["data"] = str(args.data)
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


def add_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--algo", choices=ALGOS, required=True)
    p.add_argument(
        "--dataset", choices=TASKS, metavar="DATASET",
        help=f"one of {', '.join(TASKS)} (collected; with --data, the task the file is read as)",
    )  # fmt: skip
    p.add_argument(
        "--data",
        type=Path,
        metavar="FILE",
        help="train on this dataset instead of a collected one: our Parquet file, a D4RL "
        "hdf5 file or a Minari dataset directory (docs/datasets.md)",
    )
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
