"""Stitching check of the RvS family: rvs, rvs + TGDA and gcreinsl-rvs on pointmaze-umaze
and pointmaze-medium, several seeds, paper steps and hyperparameters.

    python -m experiments.rvs_stitching [--seeds 0 1 2] [--workers 2] [--out runs/rvs_stitching]

Each run is `gcrsl train ... --run-dir OUT/<dataset>/<algo>/seed<S> --json` in its own
process (1 torch thread each, `--workers` at a time), so an interrupted experiment resumes
where it stopped when run again. Prints and writes OUT/summary.md and OUT/summary.json: the
final success per run and the mean +- std over seeds, and the best success over a run's
evaluations (the paper reports best scores; that one is selected on the test pairs, so it
is optimistic).
"""

from __future__ import annotations

import argparse
import json
import statistics
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from experiments.train_process import evaluations, gcrsl_train

DATASETS = ("pointmaze-umaze", "pointmaze-medium")
PAIR_PREFIX = "eval/success/"
METHODS = (("gcreinsl-rvs", "none"), ("rvs", "none"), ("rvs", "tgda"))


def method_name(algo: str, augment: str) -> str:
    return algo if augment == "none" else f"{algo}+{augment}"


def run_dir_of(out: Path, dataset: str, algo: str, augment: str, seed: int) -> Path:
    return out / dataset / method_name(algo, augment) / f"seed{seed}"


def mean_std(values: list[float]) -> tuple[float, float]:
    return statistics.mean(values), statistics.stdev(values) if len(values) > 1 else 0.0


def run_one(out: Path, dataset: str, algo: str, augment: str, seed: int, extra: list[str]):
    run_dir = run_dir_of(out, dataset, algo, augment, seed)
    args = ["--algo", algo, "--augment", augment, "--dataset", dataset, "--seed", str(seed)]
    return gcrsl_train(args, run_dir, extra)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--datasets", nargs="+", default=list(DATASETS))
    parser.add_argument("--out", type=Path, default=Path("runs/rvs_stitching"))
    parser.add_argument("extra", nargs="*", help="more `gcrsl train` arguments, after --")
    args = parser.parse_args()
    out = args.out.resolve()
    jobs = [(d, a, g, s) for (a, g) in METHODS for d in args.datasets for s in args.seeds]
    with ThreadPoolExecutor(args.workers) as pool:
        futures = {job: pool.submit(run_one, out, *job, args.extra) for job in jobs}
        results = {job: f.result() for job, f in futures.items()}

    rows, pair_rows, summary = [], [], {}
    for dataset in args.datasets:
        for algo, augment in METHODS:
            name = method_name(algo, augment)
            scores = [
                results[(dataset, algo, augment, s)]["metrics"]["eval/success"] for s in args.seeds
            ]
            steps = results[(dataset, algo, augment, args.seeds[0])]["config"]["steps"]
            bests, pooled = [], {}
            for s in args.seeds:
                history = evaluations(run_dir_of(out, dataset, algo, augment, s))
                bests.append(max(h["eval/success"] for h in history))
                for h in history:
                    for key, value in h.items():
                        if key.startswith(PAIR_PREFIX):
                            pooled.setdefault(key[len(PAIR_PREFIX) :], []).append(value)
            mean, std = mean_std(scores)
            best_mean, best_std = mean_std(bests)
            pair_means = {pair: statistics.mean(v) for pair, v in sorted(pooled.items())}
            summary[f"{dataset}/{name}"] = {
                "scores": scores,
                "mean": mean,
                "std": std,
                "steps": steps,
                "best_scores": bests,
                "best_mean": best_mean,
                "best_std": best_std,
                "pair_success_over_evaluations": pair_means,
            }
            rows.append(
                f"| {dataset} | {name} | {steps} | {mean:.3f} ± {std:.3f} | "
                f"{', '.join(f'{x:.2f}' for x in scores)} | {best_mean:.3f} ± {best_std:.3f} |"
            )
            cells = ", ".join(f"{pair} {m:.2f}" for pair, m in pair_means.items())
            pair_rows.append(f"| {dataset} | {name} | {cells} |")
    table = "\n".join(
        [
            "| dataset | method | steps | final success (mean ± std) | per seed | best eval |",
            "|---|---|---|---|---|---|",
            *rows,
            "",
            "Success per test pair, averaged over every evaluation and seed:",
            "",
            "| dataset | method | per pair |",
            "|---|---|---|",
            *pair_rows,
        ]
    )
    print(table)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.md").write_text(table + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
