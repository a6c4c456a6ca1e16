"""Q-label cost and quality: VAE width, VAE updates, and fp32 against bf16.

    python -m benchmarks.label_speed [--cases 256:fp32 256:bf16 512:bf16 750:bf16]
        [--milestones 10000 30000 100000] [--threads 2] [--labels 10000]

A case is WIDTH:PRECISION, the VAE's layer width and the precision it is trained in
(`vae.precision`). For each case, on pointmaze-medium (10^6 transitions, seed 0), L = 500:

- the held-out log p(g | s, a) (2,000 (row, future goal) pairs that training samples as
  well, nats in log(1/m^2); higher is better) after each milestone of VAE updates, with the
  fp32 estimator: the curve the default width and number of updates are chosen from;
- the VAE's time per update;
- at the last milestone, the estimator in both precisions (`vae.label_precision`) on the
  same `--labels` pairs with the same noise: labels/s of each (median of 3 timed passes),
  minutes per 10^6 labels, and what bf16 does to the numbers: mean and 99th percentile of
  |log p_bf16 - log p_fp32|, and the Spearman rank correlation;
- the matmul peaks of both precisions at the decoder's shape (16384 x 256 x 256).

Writes benchmarks/results/<prefix>_<width>_<precision>.json, one file per case (`--prefix
label_cost` for a short quiet timing run, e.g. `--milestones 2000 --prefix label_cost`).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import numpy as np
import torch
from scipy.stats import spearmanr

from benchmarks.common import add_per_cpu_flag, write_result
from benchmarks.update_speed import matmul_peak
from gcrsl.collect import collected_dataset
from gcrsl.compute import FORMATS, torch_dtype
from gcrsl.goals import future_rows
from gcrsl.labels import VAEConfig, estimate_log_density, train_vae


def decoder_peak(dtype: torch.dtype, seconds: float = 1.5) -> float:
    """GFLOP/s of the decoder's hidden matmul shape (16384 x 256 x 256), best of repeats."""
    return matmul_peak(seconds, dtype, shape=(16384, 256, 256))


def parse_case(text: str) -> tuple[int, str]:
    width, _, precision = text.partition(":")
    if not width.isdigit() or precision not in FORMATS:
        raise SystemExit(f"label_speed: error: case {text!r} is not WIDTH:fp32 or WIDTH:bf16")
    return int(width), precision


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--cases", nargs="+", default=["256:fp32", "256:bf16", "512:bf16", "750:bf16"]
    )
    parser.add_argument("--milestones", type=int, nargs="+", default=[10_000, 30_000, 100_000])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--labels", type=int, default=10_000, help="pairs for speed and Δ")
    parser.add_argument("--held-out", type=int, default=2_000)
    parser.add_argument(
        "--prefix",
        default="label_speed",
        help="result file prefix: label_speed (the quality curve) or label_cost (a quiet, "
        "short timing run that sweeps.budget prefers for its costs)",
    )
    add_per_cpu_flag(parser)
    args = parser.parse_args()
    cases = [parse_case(c) for c in args.cases]
    torch.set_num_threads(args.threads)
    peaks = {p: decoder_peak(torch_dtype(p)) for p in FORMATS}
    print(
        "decoder-shape matmul peak: " + "  ".join(f"{p} {v:.0f} GFLOP/s" for p, v in peaks.items())
    )
    _, data = collected_dataset("pointmaze-medium", 1_000_000, 0)
    rng = np.random.default_rng(0)
    held_rows = rng.integers(len(data), size=args.held_out)
    held_goals = future_rows(held_rows, data.row_episode_end, rng)
    rows = rng.integers(len(data), size=args.labels)
    goals = future_rows(rows, data.row_episode_end, rng)
    milestones = sorted(args.milestones)
    for width, precision in cases:
        result = measure_case(
            data, width, precision, milestones, (held_rows, held_goals), (rows, goals), args
        )
        result["decoder_matmul_peak_gflops"] = peaks
        path = write_result(f"{args.prefix}_{width}_{precision}", result, args.per_cpu)
        print(f"wrote {path}", flush=True)


def measure_case(data, width, precision, milestones, held_out, pairs, args) -> dict:
    """Train one VAE to the last milestone, measuring the curve on the way; then time and
    compare the two estimator precisions on `pairs`."""
    config = VAEConfig(width=width, steps=milestones[-1], samples=args.samples, precision=precision)
    curve: dict[str, float] = {}
    timer = {"training": 0.0, "since": time.perf_counter()}

    def on_update(step: int, model) -> None:
        if step not in milestones:
            return
        timer["training"] += time.perf_counter() - timer["since"]
        model.eval()
        log_p = estimate_log_density(model, data, *held_out, args.samples, 7)
        model.train()
        curve[str(step)] = float(log_p.mean())
        print(
            f"width {width} {precision}: after {step:6d} updates held-out log p "
            f"{curve[str(step)]:.3f}",
            flush=True,
        )
        timer["since"] = time.perf_counter()

    model, info = train_vae(data, config, seed=0, on_update=on_update)
    estimates, rates = {}, {}
    for label_precision in FORMATS:
        model.config = dataclasses.replace(model.config, label_precision=label_precision)
        passes = []
        for _ in range(3):
            start = time.perf_counter()
            estimates[label_precision] = estimate_log_density(
                model, data, *pairs, args.samples, seed=1
            )
            passes.append(len(pairs[0]) / (time.perf_counter() - start))
        rates[label_precision] = statistics.median(passes)
    delta = np.abs(estimates["bf16"] - estimates["fp32"])
    result = {
        "width": width,
        "vae_precision": precision,
        "samples": args.samples,
        "threads": args.threads,
        "vae_update_ms": 1e3 * timer["training"] / milestones[-1],
        "held_out_log_density": curve,
        "vae_final": info,
        "labels_per_second": rates,
        "minutes_per_million": {p: 1e6 / r / 60 for p, r in rates.items()},
        "bf16_vs_fp32": {
            "labels": len(pairs[0]),
            "mean_abs_delta": float(delta.mean()),
            "p99_abs_delta": float(np.percentile(delta, 99)),
            "max_abs_delta": float(delta.max()),
            "spearman": float(spearmanr(estimates["bf16"], estimates["fp32"]).statistic),
            "fp32_log_density_std": float(estimates["fp32"].std()),
        },
    }
    d = result["bf16_vs_fp32"]
    print(
        f"width {width} {precision}: VAE update {result['vae_update_ms']:.2f} ms; labels/s "
        f"fp32 {rates['fp32']:.0f} ({result['minutes_per_million']['fp32']:.1f} min per 10^6), "
        f"bf16 {rates['bf16']:.0f} ({result['minutes_per_million']['bf16']:.1f} min); "
        f"|Δ log p| mean {d['mean_abs_delta']:.4f} p99 {d['p99_abs_delta']:.4f}, "
        f"Spearman {d['spearman']:.5f}",
        flush=True,
    )
    return result


if __name__ == "__main__":
    main()
