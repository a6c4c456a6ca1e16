"""Expected wall time of every sweep's paper preset on this machine (2 CPUs).

    python -m benchmarks.sweep_budget [--cpus 2] [--skip-eval] [--eval-datasets D ...]

First measures what sweeps.budget needs besides the update and label benchmarks: the
seconds of one evaluation (10 episodes per test pair, an untrained policy, so every
episode runs to the horizon: an upper bound) for every algorithm on every dataset, one
thread, into benchmarks/results/eval_cost.json (`--eval-datasets` measures only those;
the file's other entries, measured earlier, perhaps on another machine, are kept:
`machines` names each entry's CPU, `machine` describes the latest run's; the default is the
pointmazes, and the antmazes are measured by naming them, since each first collects 10^5
ant transitions). Then builds the paper preset of each sweep as its script would (m, K,
L, main comparison, and sweeps/reproduce.py: Fig. 4's RvS panel on umaze and medium, and
its variants), in fp32 and in bf16, and prints the extrapolated wall time of each. Writes
benchmarks/results/sweep_budget.json.
"""

from __future__ import annotations

import argparse
import importlib
import json
import tempfile
import time
from collections.abc import Sequence

import torch

from benchmarks.common import add_per_cpu_flag, results_dir, write_result
from gcrsl.algos import build_algorithm
from gcrsl.collect import collected_dataset
from gcrsl.compute import cpu_model
from gcrsl.config import ALGOS, TrainConfig
from gcrsl.datasets import COLLECTABLE
from gcrsl.evaluate import evaluate
from gcrsl.labels import LabelCache, VAEConfig
from gcrsl.mazes import TASKS
from gcrsl.train import load_labels
from sweeps.budget import Costs, estimate_sweep
from sweeps.options import base_parser, parse_options, platform_config
from sweeps.plan import trial_order

PRESETS = {  # name -> (sweep module, its arguments)
    "m ablation": ("m_ablation", []),
    "K ablation": ("k_ablation", []),
    "L ablation": ("l_ablation", []),
    "main comparison": ("main_comparison", []),
    "reproduction (Fig. 4 RvS panel)": ("reproduce", []),
    "reproduction variants (umaze)": ("reproduce", ["--variants", "--datasets", "pointmaze-umaze"]),
}


def measure_eval_costs(datasets: Sequence[str] = COLLECTABLE) -> dict[str, float]:
    torch.set_num_threads(1)
    seconds = {}
    with tempfile.TemporaryDirectory() as tmp:
        for dataset in datasets:
            path, data = collected_dataset(dataset, 100_000, 0)
            for algo in ALGOS:
                cfg = TrainConfig(
                    algo=algo,
                    dataset=dataset,
                    transitions=100_000,
                    vae=VAEConfig(width=32, steps=20, samples=4),
                    device="cpu",
                ).resolved()
                labels = load_labels(cfg, data, path, LabelCache(tmp))
                model = build_algorithm(cfg, data, labels)
                start = time.perf_counter()
                with model.evaluating():
                    evaluate(model.policy(), dataset, 10, seed=0)
                seconds[f"{dataset}/{algo}"] = time.perf_counter() - start
                print(
                    f"evaluation {dataset} {algo}: {seconds[f'{dataset}/{algo}']:.1f} s", flush=True
                )
    return seconds


def preset_configs(module: str, argv: list[str], precision: str) -> list[TrainConfig]:
    sweep = importlib.import_module(f"sweeps.{module}")
    parser = base_parser("", sweep_default_datasets(module))
    if hasattr(sweep, "extend"):
        sweep.extend(parser)
    options = parse_options(parser, ["--preset", "paper", "--precision", precision, *argv])
    spec = sweep.build(options)
    runs = [spec.runs[i] for i in trial_order(spec.runs)]
    return [platform_config(r.config, options) for r in runs]


def sweep_default_datasets(module: str) -> list[str]:
    return {
        "m_ablation": ["pointmaze-medium"],
        "k_ablation": ["pointmaze-medium"],
        "l_ablation": ["pointmaze-large"],
        "reproduce": ["pointmaze-umaze", "pointmaze-medium"],
    }.get(module, list(COLLECTABLE))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cpus", type=int, default=2)
    parser.add_argument("--skip-eval", action="store_true", help="reuse eval_cost.json")
    parser.add_argument(
        "--eval-datasets",
        nargs="+",
        choices=TASKS,
        metavar="D",
        help="measure only these datasets' evaluations (default: the pointmazes); the "
        "file's other entries are kept either way",
    )
    add_per_cpu_flag(parser)
    args = parser.parse_args()
    if args.skip_eval and args.eval_datasets:
        parser.error("--eval-datasets measures evaluations; --skip-eval measures none")
    if not args.skip_eval:
        seconds: dict[str, float] = {}
        machines: dict[str, str] = {}  # entry -> the CPU it was measured on
        kept_path = results_dir(args.per_cpu) / "eval_cost.json"
        if kept_path.exists():  # entries of datasets not measured now stay as they were
            kept = json.loads(kept_path.read_text())
            seconds = kept["seconds"]
            machines = {
                key: kept.get("machines", {}).get(key, kept["machine"]["cpu"]) for key in seconds
            }
        measured = measure_eval_costs(args.eval_datasets or COLLECTABLE)
        seconds.update(measured)
        machines.update(dict.fromkeys(measured, cpu_model()))
        write_result(
            "eval_cost",
            {
                "threads": 1,
                "episodes_per_pair": 10,
                "seconds": dict(sorted(seconds.items())),
                "machines": dict(sorted(machines.items())),
            },
            args.per_cpu,
        )
    costs = Costs.load()
    table = {}
    for name, (module, argv) in PRESETS.items():
        table[name] = {}
        for precision in ("fp32", "bf16"):
            est = estimate_sweep(preset_configs(module, argv, precision), args.cpus, costs=costs)
            table[name][precision] = {
                "wall_hours": est.wall_seconds / 3600,
                "trials": est.trials,
                "label_sets": est.label_sets,
                "trial_cpu_hours": est.trial_seconds / 3600,
                "label_cpu_hours": est.label_seconds / 3600,
            }
            print(f"{name:34} {precision}: {est.summary()}", flush=True)
    payload = {"cpus": args.cpus, "presets": table}
    print(f"wrote {write_result('sweep_budget', payload, args.per_cpu)}")


if __name__ == "__main__":
    main()
