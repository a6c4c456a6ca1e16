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
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

DATASETS = ("pointmaze-umaze", "pointmaze-medium")
PAIR_PREFIX = "eval/success/"
METHODS = (("gcreinsl-rvs", "none"), ("rvs", "none"), ("rvs", "tgda"))


def run_dir_of(out: Path, dataset: str, algo: str, augment: str, seed: int) -> Path:
    return out / dataset / (algo if augment == "none" else f"{algo}+{augment}") / f"seed{seed}"


def best_success(run_dir: Path) -> float:
    """The highest overall success over the run's evaluations (metrics.jsonl)."""
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return max(json.loads(line)["eval/success"] for line in lines if line.strip())


def pair_success(run_dir: Path) -> dict[str, list[float]]:
    """Success per test pair at each of the run's evaluations (metrics.jsonl)."""
    per_pair: dict[str, list[float]] = {}
    for line in (run_dir / "metrics.jsonl").read_text().splitlines():
        for key, value in json.loads(line).items() if line.strip() else ():
            if key.startswith(PAIR_PREFIX):
                per_pair.setdefault(key[len(PAIR_PREFIX) :], []).append(value)
    return per_pair


def run_one(out: Path, dataset: str, algo: str, augment: str, seed: int, extra: list[str]):
    run_dir = run_dir_of(out, dataset, algo, augment, seed)
    cmd = [
        sys.executable,
        "-m",
        "gcrsl.cli",
        "train",
        "--algo",
        algo,
        "--augment",
        augment,
        "--dataset",
        dataset,
        "--seed",
        str(seed),
        "--threads",
        "1",
        "--run-dir",
        str(run_dir),
        "--json",
        *extra,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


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

    rows, summary = [], {}
    for dataset in args.datasets:
        for algo, augment in METHODS:
            name = algo if augment == "none" else f"{algo}+{augment}"
            scores = [
                results[(dataset, algo, augment, s)]["metrics"]["eval/success"] for s in args.seeds
            ]
            bests = [best_success(run_dir_of(out, dataset, algo, augment, s)) for s in args.seeds]
            steps = results[(dataset, algo, augment, args.seeds[0])]["config"]["steps"]
            mean = statistics.mean(scores)
            std = statistics.stdev(scores) if len(scores) > 1 else 0.0
            best_mean = statistics.mean(bests)
            best_std = statistics.stdev(bests) if len(bests) > 1 else 0.0
            summary[f"{dataset}/{name}"] = {
                "scores": scores,
                "mean": mean,
                "std": std,
                "steps": steps,
                "best_scores": bests,
                "best_mean": best_mean,
                "best_std": best_std,
            }
            rows.append(
                f"| {dataset} | {name} | {steps} | {mean:.3f} ± {std:.3f} | "
                f"{', '.join(f'{x:.2f}' for x in scores)} | {best_mean:.3f} ± {best_std:.3f} |"
            )
    pair_rows = []
    for dataset in args.datasets:
        for algo, augment in METHODS:
            name = algo if augment == "none" else f"{algo}+{augment}"
            pooled: dict[str, list[float]] = {}
            for s in args.seeds:
                for pair, values in pair_success(
                    run_dir_of(out, dataset, algo, augment, s)
                ).items():
                    pooled.setdefault(pair, []).extend(values)
            means = {pair: statistics.mean(values) for pair, values in sorted(pooled.items())}
            summary[f"{dataset}/{name}"]["pair_success_over_evaluations"] = means
            cells = ", ".join(f"{pair} {mean:.2f}" for pair, mean in means.items())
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
