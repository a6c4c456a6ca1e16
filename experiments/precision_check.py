"""Does bf16 keep the numbers? Fixed-seed training runs, fp32 against bf16, at paper steps.

    python -m experiments.precision_check [--workers 2] [--out DIR] [--groups updates labels dt]
    python -m experiments.precision_check --groups seeds medium-seeds label-seeds \
        --data-dir STORAGE/datasets --cache-dir STORAGE/label_cache

Each group (`jobs`, `seed_jobs`) changes one precision with everything else equal: the
updates (`precision`), the label pipeline (`vae.precision` with `vae.label_precision`), the
estimator alone, or the DT family; the paired groups run fp32 arms against the bf16 trials
of the committed reproduction records, and the summary checks that each pair's configs
differ only in the precision under test. Each run is `gcrsl train ... --run-dir --json` in
its own process (one torch thread), so an interrupted check resumes; results go to
experiments/results/precision_check.json (docs/benchmarks.md, *Success with bf16*).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from experiments.train_process import evaluations, gcrsl_train
from gcrsl.files import atomic_write_json

RESULT = Path(__file__).resolve().parent / "results" / "precision_check.json"
# dataset -> the sweep records whose trials are the bf16 arms of the paired groups
REPRODUCTIONS = {
    "pointmaze-umaze": ("reproduce_umaze.json",),
    "pointmaze-medium": tuple(f"reproduce_medium_part_{p}.json" for p in "abcd"),
}
SEED_METHODS = {  # reproduce.py's METHODS label -> gcrsl train flags
    "rvs": ["--algo", "rvs"],
    "rvs+tgda": ["--algo", "rvs", "--augment", "tgda"],
    "gcreinsl-rvs": ["--algo", "gcreinsl-rvs"],
}
# paired group -> (dataset, methods, what its fp32 arm changes: "updates" or "labels")
PAIRED_GROUPS = {
    "seeds": ("pointmaze-umaze", ("rvs", "rvs+tgda", "gcreinsl-rvs"), "updates"),
    "medium-seeds": ("pointmaze-medium", ("rvs", "gcreinsl-rvs"), "updates"),
    "label-seeds": ("pointmaze-medium", ("gcreinsl-rvs",), "labels"),
}
UNDER_TEST = {"updates": ("precision",), "labels": ("vae.label_precision",)}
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


def paired_name(method: str, dataset: str, seed: int, kind: str) -> str:
    return f"{method}-{dataset.split('-')[1]}-seed{seed}-{kind}_fp32"


def seed_jobs() -> list[dict]:
    """The paired groups: fp32 arms of a reproduction's trials, seed by seed. An arm is the
    trial's config with one precision changed: the policy updates' (`precision`, group
    seeds and medium-seeds; gcreinsl-rvs then reads the label set the reproduction computed
    for its seed) or the Q-label estimator's (`vae.label_precision`, group label-seeds, which
    computes its fp32 label set: VAE, then 2·10⁶ labels). The trial's recorded params are
    checked against the arm's config afterwards (`paired_summary`)."""
    out = []
    for group, (dataset, methods, kind) in PAIRED_GROUPS.items():
        trials = reproduction_trials(dataset)
        for seed in PAIRED_SEEDS:  # seed by seed: stopped early, it leaves whole seeds
            for method in methods:
                trial = trials.get((method, seed))
                episodes = trial["params"]["final_eval_episodes"] if trial else "null"
                evaluation = [f"--set=final_eval_episodes={episodes}", "--set=eval_schedule=log"]
                if kind == "updates":
                    labels = BF16_LABELS if method.startswith("gcreinsl") else []
                    precision = ["--precision", "fp32", *labels]
                else:
                    precision = ["--precision", "bf16", *VAE, "--set", "vae.precision=bf16",
                                 "--set", "vae.label_precision=fp32"]  # fmt: skip
                args = [*SEED_METHODS[method], "--dataset", dataset, "--seed", str(seed)]
                out.append(
                    {
                        "group": group,
                        "name": paired_name(method, dataset, seed, kind),
                        "args": [*args, *precision, *evaluation],
                    }
                )
    check = ["--algo", "rvs", "--dataset", "pointmaze-umaze", "--seed", "0"]
    out.insert(1, {  # the same run as the reproduction's rvs seed 0 trial
        "group": "seeds",
        "name": "rvs-umaze-seed0-updates_bf16-cli",
        "args": [*check, "--precision", "bf16", *REPRODUCTION_EVAL],
    })  # fmt: skip
    return out


def reproduction_trials(dataset: str) -> dict[tuple[str, int], dict]:
    """(method, seed) -> the finished trial of `dataset`'s reproduction records."""
    trials = {}
    for name in REPRODUCTIONS[dataset]:
        path = RESULT.parent / name
        if path.exists():
            for run in json.loads(path.read_text())["runs"]:
                if run["reached_last_step"]:
                    trials[(run["value"], int(run["params"]["seed"]))] = run
    return trials


def run_one(job: dict, out: Path, dirs: list[str] = ()) -> dict:
    run_dir = out / job["group"] / job["name"]
    result = gcrsl_train(job["args"], run_dir, list(dirs))
    history = evaluations(run_dir)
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
        "loss_curve": [[h["step"], h["train/loss"]] for h in history if "train/loss" in h],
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
        choices=["updates", "labels", "dt", *PAIRED_GROUPS],
        default=["updates", "labels", "dt"],
    )
    parser.add_argument("--data-dir", help="datasets of gcrsl train (group seeds: the sweep's)")
    parser.add_argument("--cache-dir", help="label cache of gcrsl train (seeds: the sweep's)")
    parser.add_argument("--only", nargs="+", help="run just these run names, in this order")
    parser.add_argument("--summary", action="store_true", help="print the tables and stop")
    parser.add_argument(
        "--compare-labels",
        action="store_true",
        help="group label-seeds: compare the fp32 and bf16 label sets label by label (reads "
        "--data-dir and --cache-dir), store it in the results and stop",
    )
    args = parser.parse_args()
    if args.summary:
        payload = json.loads(RESULT.read_text())
        print(summary(payload["runs"]))
        if payload.get("label_sets"):
            print("\nlabel sets, fp32 against bf16 estimator:\n")
            print(label_set_table(payload["label_sets"]))
        return
    if args.compare_labels:
        payload = json.loads(RESULT.read_text())
        payload["label_sets"] = compare_label_sets(payload["runs"], args.data_dir, args.cache_dir)
        atomic_write_json(RESULT, payload)
        print(label_set_table(payload["label_sets"]))
        return
    selected = [j for j in jobs() if j["group"] in args.groups]
    if args.only:
        by_name = {j["name"]: j for j in selected}
        unknown = [n for n in args.only if n not in by_name]
        if unknown:
            raise SystemExit(f"precision_check: error: unknown run {unknown[0]!r}")
        selected = [by_name[n] for n in args.only]
    dirs = [f"--{k}-dir={v}" for k, v in (("data", args.data_dir), ("cache", args.cache_dir)) if v]
    runs = json.loads(RESULT.read_text())["runs"] if RESULT.exists() else {}
    with ThreadPoolExecutor(args.workers) as pool:
        futures = {pool.submit(run_one, j, args.out.resolve(), dirs): j for j in selected}
        for future in as_completed(futures):  # each finished run is saved at once
            runs[futures[future]["name"]] = future.result()
            previous = json.loads(RESULT.read_text()) if RESULT.exists() else {}
            atomic_write_json(RESULT, {**previous, "runs": dict(sorted(runs.items()))})
    print(summary(runs))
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
        "| comparison | fp32 final | bf16 final | fp32 best | bf16 best | last train loss fp32 "
        "| bf16 | ms/step fp32 | bf16 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key in sorted(pairs):
        arms = pairs[key]
        if len(arms) < 2:
            continue
        a, b = arms["fp32"], arms["bf16"]
        lines.append(
            f"| {key} | {a['final_success']:.3f} | {b['final_success']:.3f} | "
            f"{a['best_success']:.3f} | {b['best_success']:.3f} | {final_loss(a)} | "
            f"{final_loss(b)} | {a['step_ms_median']:.1f} | {b['step_ms_median']:.1f} |"
        )
    return "\n".join([*lines, "", paired_summary(runs)])


def compare_label_sets(runs: dict, data_dir: str | None, cache_dir: str | None) -> dict:
    """Group label-seeds, label by label: each fp32-estimator set against the bf16 set of
    the same seed (the reproduction's), read from the label cache. Over every label of both
    columns (hindsight and TGDA, 2·10⁶ per seed): mean, p99 and max |Δ log p| (nats), the
    mean |Δ| of the standardised label the models see, Spearman's ρ, and whether the two
    sets' VAEs are byte-identical (they should be: only the estimator differs)."""
    from scipy.stats import spearmanr

    from gcrsl.config import TrainConfig
    from gcrsl.datasets import default_dataset_path
    from gcrsl.labels import LabelCache, dataset_fingerprint, label_key

    cache, out, prints = LabelCache(cache_dir), {}, {}
    dataset, _, _ = PAIRED_GROUPS["label-seeds"]
    for seed in PAIRED_SEEDS:
        run = runs.get(paired_name("gcreinsl-rvs", dataset, seed, "labels"))
        if run is None:
            continue
        fp32_arm = TrainConfig.from_dict(run["config"]).resolved()
        where = (fp32_arm.dataset, fp32_arm.dataset_seed, fp32_arm.transitions)
        if where not in prints:
            path = default_dataset_path(*where, data_dir=Path(data_dir) if data_dir else None)
            prints[where] = dataset_fingerprint(path)
        keys = {
            precision: label_key(
                prints[where],
                dataclasses.replace(fp32_arm.vae, label_precision=precision),
                fp32_arm.vae.label_seed(seed),
            )
            for precision in ("fp32", "bf16")
        }
        if not all(cache.exists(k) for k in keys.values()):
            continue
        sets = {p: cache.load(k) for p, k in keys.items()}
        a, b = (sets[p].log_density.ravel().astype(np.float64) for p in ("fp32", "bf16"))
        delta = np.abs(a - b)
        vaes = [Path(cache.path(k, ".vae.pt")).read_bytes() for k in keys.values()]
        out[str(seed)] = {
            "keys": keys,
            "labels": int(a.size),
            "mean_abs_delta_log_p": float(delta.mean()),
            "mean_delta_log_p": float((a - b).mean()),  # fp32 - bf16: a bias, if any
            "p99_abs_delta_log_p": float(np.percentile(delta, 99)),
            "max_abs_delta_log_p": float(delta.max()),
            "mean_abs_delta_label": float(
                np.abs(sets["fp32"].labels.ravel() - sets["bf16"].labels.ravel()).mean()
            ),
            "spearman": float(spearmanr(a, b).statistic),
            "same_vae_bytes": vaes[0] == vaes[1],
        }
    return out


def label_set_table(comparison: dict) -> str:
    lines = [
        "| seed | labels | mean \\|Δ log p\\| | p99 | max | mean Δ (fp32 − bf16) | "
        "mean \\|Δ label\\| (standardised) | Spearman ρ | same VAE bytes |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for seed, c in sorted(comparison.items()):
        lines.append(
            f"| {seed} | {c['labels']:,} | {c['mean_abs_delta_log_p']:.4f} | "
            f"{c['p99_abs_delta_log_p']:.4f} | {c['max_abs_delta_log_p']:.4f} | "
            f"{c.get('mean_delta_log_p', float('nan')):+.5f} | "
            f"{c['mean_abs_delta_label']:.4f} | {c['spearman']:.6f} | {c['same_vae_bytes']} |"
        )
    return "\n".join(lines)


def flat_params(config: dict) -> dict[str, str]:
    """A run's config as the sweep records log it: `TrainConfig.to_params`, values as the
    strings MLflow stores (None as "None", as `sweeps.tracking` logs it)."""
    from gcrsl.config import TrainConfig

    params = TrainConfig.from_dict(config).to_params()
    return {k: "None" if v is None else str(v) for k, v in params.items()}


def final_loss(run: dict) -> str:
    """The training loss logged at the last evaluation ('—' for runs recorded before it was)."""
    return f"{run['loss_curve'][-1][1]:.4f}" if run.get("loss_curve") else "—"


def curve_mean(curve: list) -> float:
    """Mean success over a run's evaluations (the log-spaced ones and the final): less noisy
    than the final evaluation alone, since a policy's success swings between evaluations."""
    return sum(success for _, success in curve) / len(curve)


def paired_summary(runs: dict) -> str:
    """Markdown for the paired groups: per method and seed, the fp32 arm's final success
    and curve mean against the reproduction's bf16 trial of the same seed, the mean paired
    differences with their 95 % t-intervals over the seeds, and whether each arm's config
    equals its trial's recorded params but for the precision under test."""
    from sweeps.stats import t_interval

    lines = []
    trials_of = {dataset: reproduction_trials(dataset) for dataset in REPRODUCTIONS}
    for group, (dataset, methods, kind) in PAIRED_GROUPS.items():
        trials = trials_of[dataset]
        rows, mismatches = [], []
        for method in methods:
            diffs, curve_diffs = [], []
            for seed in PAIRED_SEEDS:
                fp32 = runs.get(paired_name(method, dataset, seed, kind))
                ref = trials.get((method, seed))
                if fp32 is None or ref is None:
                    continue
                config = flat_params(fp32["config"])
                for key, value in ref["params"].items():
                    if key not in UNDER_TEST[kind] and config.get(key) != value:
                        mismatches.append(f"{method} seed {seed}: {key} {config.get(key)}≠{value}")
                diffs.append(fp32["final_success"] - ref["final_success"])
                curves = [curve_mean(fp32["curve"]), curve_mean(ref["curve"])]
                curve_diffs.append(curves[0] - curves[1])
                rows.append(
                    f"| {method} | {seed} | {ref['final_success']:.3f} | "
                    f"{fp32['final_success']:.3f} | {diffs[-1]:+.3f} | {curves[1]:.3f} | "
                    f"{curves[0]:.3f} | {curve_diffs[-1]:+.3f} |"
                )
            if len(diffs) >= 2:
                cells = []
                for d in (diffs, curve_diffs):
                    lo, hi = t_interval(d, bounds=(-1.0, 1.0))
                    cells.append(f"{sum(d) / len(d):+.3f} [{lo:+.3f}, {hi:+.3f}]")
                rows.append(f"| {method} | mean | | | {cells[0]} | | | {cells[1]} |")
        if not rows:
            continue
        changed = ", ".join(f"`{k}`" for k in UNDER_TEST[kind])
        all_equal = f"each arm equals its trial's recorded params but for {changed}"
        lines += [
            f"group {group} ({dataset}; the fp32 arm changes {changed}):",
            "",
            "| method | seed | bf16 final (sweep) | fp32 final | fp32 − bf16 | bf16 curve mean | "
            "fp32 curve mean | fp32 − bf16 |",
            "|---|---|---|---|---|---|---|---|",
            *rows,
            "",
            f"configs: {'; '.join(mismatches) if mismatches else all_equal}",
            "",
        ]  # fmt: skip
    bf16 = trials_of["pointmaze-umaze"]
    check = runs.get("rvs-umaze-seed0-updates_bf16-cli")
    if check is not None and ("rvs", 0) in bf16:
        same = check["curve"] == bf16[("rvs", 0)]["curve"]
        lines.append(
            f"CLI rerun of the sweep's rvs seed 0 (bf16): final {check['final_success']:.3f} "
            f"against {bf16[('rvs', 0)]['final_success']:.3f}; curves "
            f"{'identical' if same else 'DIFFER'}"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
