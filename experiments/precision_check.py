"""Does bf16 keep the numbers? Fixed-seed training runs, fp32 against bf16, at paper steps.

    python -m experiments.precision_check [--workers 2] [--out DIR] [--groups updates labels dt]
    python -m experiments.precision_check --groups seeds \
        --data-dir STORAGE/datasets --cache-dir STORAGE/label_cache

Three groups, each a controlled comparison (everything else equal, seed fixed):

- updates: the policy updates' precision (`precision`), fp32 vs bf16, for rvs and
  gcreinsl-rvs on pointmaze-umaze and pointmaze-medium, seed 0, paper steps. gcreinsl-rvs
  reads the same label set in both arms (bf16 VAE and estimator).
- labels: the Q-label pipeline's precision (`vae.precision` and `vae.label_precision`
  together), fp32 vs bf16, for gcreinsl-rvs on pointmaze-medium, seeds 0, 1, 2, paper steps,
  bf16 updates in both arms.
- dt: the DT family's updates, fp32 vs bf16, dt and gcreinsl-dt on pointmaze-umaze at
  reduced steps (2,000), seed 0.
- seeds: the policy updates' precision paired over seeds 0-2 on pointmaze-umaze, with the
  umaze reproduction's configs (docs/reproduction.md: paper steps, log-spaced evaluations,
  100 final episodes): its trials are the bf16 arms (read from
  experiments/results/reproduce_umaze.json) and this runs the fp32 arms, for rvs, rvs +
  TGDA and gcreinsl-rvs (which reads the reproduction's bf16 label sets: pass its
  `--data-dir` and `--cache-dir`). One bf16 arm is rerun here too, to check that the CLI
  gives the sweep trial's numbers exactly.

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
REPRODUCTION = RESULT.parent / "reproduce_umaze.json"  # the bf16 arms of group seeds
SEED_METHODS = {  # reproduce.py's METHODS label -> gcrsl train flags
    "rvs": ["--algo", "rvs"],
    "rvs+tgda": ["--algo", "rvs", "--augment", "tgda"],
    "gcreinsl-rvs": ["--algo", "gcreinsl-rvs"],
}
PAIRED_SEEDS = (0, 1, 2)
# reproduce.py's paper-preset evaluation on umaze: 50 final episodes per pair, log schedule
REPRODUCTION_EVAL = ["--set", "final_eval_episodes=50", "--set", "eval_schedule=log"]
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
    return out + seed_jobs()


def seed_jobs() -> list[dict]:
    """Group seeds: fp32-update arms of the umaze reproduction's trials, seed by seed (a
    gcreinsl-rvs arm reads the label set the reproduction computed for its seed)."""
    out = []
    for seed in PAIRED_SEEDS:  # seed by seed: stopped early, it leaves whole seeds
        for method, flags in SEED_METHODS.items():
            labels = BF16_LABELS if method.startswith("gcreinsl") else []
            args = [*flags, "--dataset", "pointmaze-umaze", "--seed", str(seed)]
            out.append(
                {
                    "group": "seeds",
                    "name": f"{method}-umaze-seed{seed}-updates_fp32",
                    "args": [*args, "--precision", "fp32", *labels, *REPRODUCTION_EVAL],
                }
            )
    check = ["--algo", "rvs", "--dataset", "pointmaze-umaze", "--seed", "0"]
    out.insert(1, {  # the same run as the reproduction's rvs seed 0 trial
        "group": "seeds",
        "name": "rvs-umaze-seed0-updates_bf16-cli",
        "args": [*check, "--precision", "bf16", *REPRODUCTION_EVAL],
    })  # fmt: skip
    return out


def run_one(job: dict, out: Path, dirs: list[str] = ()) -> dict:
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
        *dirs,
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
    parser.add_argument(
        "--groups",
        nargs="+",
        choices=["updates", "labels", "dt", "seeds"],
        default=["updates", "labels", "dt"],
    )
    parser.add_argument("--data-dir", help="datasets of gcrsl train (group seeds: the sweep's)")
    parser.add_argument("--cache-dir", help="label cache of gcrsl train (seeds: the sweep's)")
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
    dirs = [f"--{k}-dir={v}" for k, v in (("data", args.data_dir), ("cache", args.cache_dir)) if v]
    with ThreadPoolExecutor(args.workers) as pool:
        futures = {j["name"]: pool.submit(run_one, j, args.out.resolve(), dirs) for j in selected}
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
    return "\n".join([*lines, "", paired_summary(runs)])


def paired_summary(runs: dict) -> str:
    """Markdown for group seeds: per method, each seed's fp32 final success against the
    reproduction's bf16 trial of the same seed, and the mean paired difference with its
    95 % t-interval over the seeds."""
    from gcrsl.report import t_interval

    if not REPRODUCTION.exists():
        return f"(group seeds: no {REPRODUCTION.name} yet)"
    bf16 = {
        (r["value"], int(r["params"]["seed"])): r
        for r in json.loads(REPRODUCTION.read_text())["runs"]
        if r["reached_last_step"]
    }
    lines = [
        "| method | seed | bf16 final (sweep) | fp32 final | fp32 − bf16 |",
        "|---|---|---|---|---|",
    ]
    for method in SEED_METHODS:
        diffs = []
        for seed in PAIRED_SEEDS:
            fp32 = runs.get(f"{method}-umaze-seed{seed}-updates_fp32")
            ref = bf16.get((method, seed))
            if fp32 is None or ref is None:
                continue
            diffs.append(fp32["final_success"] - ref["final_success"])
            lines.append(
                f"| {method} | {seed} | {ref['final_success']:.3f} | "
                f"{fp32['final_success']:.3f} | {diffs[-1]:+.3f} |"
            )
        if len(diffs) >= 2:
            lo, hi = t_interval(diffs, bounds=(-1.0, 1.0))
            mean = sum(diffs) / len(diffs)
            lines.append(f"| {method} | mean | | | {mean:+.3f} [{lo:+.3f}, {hi:+.3f}] |")
    check = runs.get("rvs-umaze-seed0-updates_bf16-cli")
    if check is not None and ("rvs", 0) in bf16:
        same = check["curve"] == bf16[("rvs", 0)]["curve"]
        lines.append("")
        lines.append(
            f"CLI rerun of the sweep's rvs seed 0 (bf16): final {check['final_success']:.3f} "
            f"against {bf16[('rvs', 0)]['final_success']:.3f}; curves "
            f"{'identical' if same else 'DIFFER'}"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
