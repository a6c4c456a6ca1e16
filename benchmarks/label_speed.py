"""Q-label cost and quality against the VAE width.

    python -m benchmarks.label_speed [--widths 128 256 384 512 750] [--threads 2]
                                     [--vae-steps 10000] [--labels 20000]

For each width: labels/s of the importance-sampled estimator at L = 500 (median of 3 timed
chunks), the projected minutes for 10^6 labels, the VAE's update time, and a quality
measure: the mean held-out log p(g | s, a) (L = 500) after `--vae-steps` updates on
pointmaze-medium (higher is better; all widths get the same budget of updates). Also the
cache path end to end at the default width: one `LabelCache.get` of 10^6 labels is *not* run
here (it takes minutes); its time is the projection. Writes benchmarks/results/label_speed.json.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from benchmarks.common import write_result
from gcrsl.datasets import load_dataset
from gcrsl.goals import future_rows
from gcrsl.qvalue import VAEConfig, estimate_log_density, train_vae
from gcrsl.train import ensure_dataset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--widths", type=int, nargs="+", default=[128, 256, 384, 512, 750])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--vae-steps", type=int, default=10_000)
    parser.add_argument("--labels", type=int, default=20_000, help="labels per timed chunk")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    data = load_dataset(ensure_dataset("pointmaze-medium", 1_000_000, 0))
    rng = np.random.default_rng(0)
    held_out = rng.integers(len(data), size=2000)
    held_goal = future_rows(held_out, data.row_episode_end, rng)
    rows = rng.integers(len(data), size=args.labels)
    goals = future_rows(rows, data.row_episode_end, rng)
    results = {}
    for width in args.widths:
        config = VAEConfig(width=width, steps=args.vae_steps, samples=args.samples)
        start = time.perf_counter()
        model, info = train_vae(data, config, seed=0)
        vae_ms = 1e3 * (time.perf_counter() - start) / args.vae_steps
        rates = []
        for repeat in range(3):
            start = time.perf_counter()
            estimate_log_density(model, data, rows, goals, args.samples, seed=repeat)
            rates.append(args.labels / (time.perf_counter() - start))
        rate = statistics.median(rates)
        quality = float(
            estimate_log_density(model, data, held_out, held_goal, args.samples, 7).mean()
        )
        results[str(width)] = {
            "labels_per_second": rate,
            "minutes_per_million": 1e6 / rate / 60,
            "vae_update_ms": vae_ms,
            "held_out_log_density": quality,
            "vae_final": info,
        }
        r = results[str(width)]
        print(
            f"width {width:4d}: {rate:7.0f} labels/s  {r['minutes_per_million']:6.1f} min per 10^6 "
            f"(L={args.samples})  VAE update {vae_ms:5.2f} ms  held-out log p {quality:6.3f}",
            flush=True,
        )
    path = write_result(
        "label_speed",
        {
            "threads": args.threads,
            "samples": args.samples,
            "vae_steps": args.vae_steps,
            "widths": results,
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
