"""Does bf16 keep the numbers? Fixed-seed training runs, fp32 against bf16, at paper steps.

    python -m experiments.precision_check [--workers 2] [--out DIR] [--groups updates labels dt]

Three groups, each a controlled comparison (everything else equal, seed fixed):

- updates: the policy updates' precision (`precision`), fp32 vs bf16, for rvs and
  gcreinsl-rvs on pointmaze-umaze and pointmaze-medium, seed 0, paper steps. gcreinsl-rvs
  reads the same label set in both arms (bf16 VAE and estimator).
- labels: the Q-label pipeline's precision (`vae.precision` and `vae.label_precision`
  together), fp32 vs bf16, for gcreinsl-rvs on pointmaze-medium, seeds 0, 1, 2, paper steps,
  bf16 updates in both arms.
- dt: the DT family's updates, fp32 vs bf16, dt and gcreinsl-dt on pointmaze-umaze at
  reduced steps (2,000), seed 0.

Each run is `gcrsl train ... --run-dir OUT/<group>/<name> --json` in its own process with
one torch thread, `--workers` at a time, so an interrupted experiment resumes where it
stopped when run again (OUT defaults outside the checkout: ~/.cache/gcrsl/runs/precision_check).
Writes experiments/results/precision_check.json: per run its final and best success, the
success at every evaluation, the median ms per update, and the config.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from gcrsl.files import atomic_write_json

RESULT = Path(__file__).resolve().parent / "results" / "precision_check.json"
SHARED_RUN = "gcreinsl-rvs-medium-updates_bf16"  # also labels/...-labels_bf16-seed0
DEFAULT_OUT = Path.home() / ".cache" / "gcrsl" / "runs" / "precision_check"
# 30k VAE updates, the default chosen from the curve of benchmarks.label_speed
VAE = ["--set", "vae.steps=30000"]
BF16_LABELS = [*VAE, "--set", "vae.precision=bf16", "--set", "vae.label_precision=bf16"]
FP32_LABELS = [*VAE, "--set", "vae.precision=fp32", "--set", "vae.label_precision=fp32"]


def gcreinsl_rvs(group: str, dataset: str, seed: int, updates: str, labels: str) -> dict:
    short = dataset.split("-")[1]
    name = (
        f"gcreinsl-rvs-{short}-updates_{updates}"
        if group == "updates"
        else f"gcreinsl-rvs-{short}-labels_{labels}-seed{seed}"
    )
    flags = BF16_LABELS if labels == "bf16" else FP32_LABELS
    args = ["--algo", "gcreinsl-rvs", "--dataset", dataset, "--seed", str(seed)]
    return {"group": group, "name": name, "args": [*args, "--set", f"precision={updates}", *flags]}


def jobs() -> list[dict]:
    """Every run of the experiment, ordered so that runs which need different label sets
    come first (two workers then compute two label sets at once instead of one waiting)."""
    medium, umaze = "pointmaze-medium", "pointmaze-umaze"
    out = [
        gcreinsl_rvs("updates", medium, 0, "bf16", "bf16"),
        gcreinsl_rvs("labels", medium, 0, "bf16", "fp32"),
        gcreinsl_rvs("updates", umaze, 0, "bf16", "bf16"),
        gcreinsl_rvs("labels", medium, 1, "bf16", "fp32"),
        gcreinsl_rvs("labels", medium, 1, "bf16", "bf16"),
        gcreinsl_rvs("labels", medium, 2, "bf16", "fp32"),
        gcreinsl_rvs("labels", medium, 2, "bf16", "bf16"),
        gcreinsl_rvs("updates", medium, 0, "fp32", "bf16"),
        gcreinsl_rvs("updates", umaze, 0, "fp32", "bf16"),
    ]
    # labels/gcreinsl-rvs-medium-labels_bf16-seed0 is updates/gcreinsl-rvs-medium-updates_bf16
    for dataset in (umaze, medium):
        for precision in ("bf16", "fp32"):
            out.append(
                {
                    "group": "updates",
                    "name": f"rvs-{dataset.split('-')[1]}-updates_{precision}",
                    "args": [
                        "--algo",
                        "rvs",
                        "--dataset",
                        dataset,
                        "--seed",
                        "0",
                        "--set",
                        f"precision={precision}",
                    ],
                }
            )
    for algo in ("dt", "gcreinsl-dt"):
        for precision in ("bf16", "fp32"):
            out.append(
                {
                    "group": "dt",
                    "name": f"{algo}-umaze-2000steps-updates_{precision}",
                    "args": [
                        "--algo",
                        algo,
                        "--dataset",
                        umaze,
                        "--seed",
                        "0",
                        "--steps",
                        "2000",
                        "--set",
                        f"precision={precision}",
                        *BF16_LABELS,
                    ],
                }
            )
    return out


def run_one(job: dict, out: Path) -> dict:
    run_dir = out / job["group"] / job["name"]
    cmd = [
        sys.executable,
        "-m",
        "gcrsl.cli",
        "train",
        *job["args"],
        "--threads",
        "1",
        "--run-dir",
        str(run_dir),
        "--json",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    history = [json.loads(line) for line in lines if line.strip()]
    print(
        f"done {job['group']}/{job['name']}: final {result['metrics']['eval/success']:.3f}",
        flush=True,
    )
    return {
        "group": job["group"],
        "command": " ".join(["gcrsl", "train", *job["args"]]),
        "final_success": result["metrics"]["eval/success"],
        "best_success": max(h["eval/success"] for h in history),
        "curve": [[h["step"], h["eval/success"]] for h in history],
        "step_ms_median": sorted(h["time/step_ms"] for h in history)[len(history) // 2],
        "config": result["config"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--groups", nargs="+", default=["updates", "labels", "dt"])
    parser.add_argument("--only", nargs="+", help="run just these run names, in this order")
    parser.add_argument("--summary", action="store_true", help="print the tables and stop")
    args = parser.parse_args()
    if args.summary:
        print(summary(json.loads(RESULT.read_text())["runs"]))
        return
    selected = [j for j in jobs() if j["group"] in args.groups]
    if args.only:
        by_name = {j["name"]: j for j in selected}
        unknown = [n for n in args.only if n not in by_name]
        if unknown:
            raise SystemExit(f"precision_check: error: unknown run {unknown[0]!r}")
        selected = [by_name[n] for n in args.only]
    with ThreadPoolExecutor(args.workers) as pool:
        futures = {j["name"]: pool.submit(run_one, j, args.out.resolve()) for j in selected}
        runs = {name: f.result() for name, f in futures.items()}
    previous = json.loads(RESULT.read_text())["runs"] if RESULT.exists() else {}
    payload = {"runs": {**previous, **runs}}
    atomic_write_json(RESULT, payload)
    print(summary(payload["runs"]))
    print(f"wrote {RESULT}")


def summary(runs: dict) -> str:
    """Markdown: each comparison's fp32 and bf16 arms side by side."""
    pairs: dict[str, dict] = {}
    runs = dict(runs)
    if SHARED_RUN in runs:  # one run is the bf16 arm of two comparisons
        runs["gcreinsl-rvs-medium-labels_bf16-seed0"] = runs[SHARED_RUN]
    for name, run in runs.items():
        for arm in ("fp32", "bf16"):
            for kind in ("updates", "labels"):
                tag = f"{kind}_{arm}"
                if tag in name:
                    pairs.setdefault(name.replace(tag, f"{kind}_*"), {})[arm] = run
    lines = [
        "| comparison | fp32 final | bf16 final | fp32 best | bf16 best | ms/step fp32 | bf16 |",
        "|---|---|---|---|---|---|---|",
    ]
    for key in sorted(pairs):
        arms = pairs[key]
        if len(arms) < 2:
            continue
        a, b = arms["fp32"], arms["bf16"]
        lines.append(
            f"| {key} | {a['final_success']:.3f} | {b['final_success']:.3f} | "
            f"{a['best_success']:.3f} | {b['best_success']:.3f} | "
            f"{a['step_ms_median']:.1f} | {b['step_ms_median']:.1f} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
