"""Collection speed: median transitions/s per dataset on one pinned core.

    python -m benchmarks.collect_speed [--transitions 1000000] [--repeats 3]
    python -m benchmarks.collect_speed --datasets antmaze-umaze [--ant-policy W.pt]

Writes benchmarks/results/collect_speed.json and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import torch

from benchmarks.common import add_per_cpu_flag, results_dir, write_result
from gcrsl.collect import collect
from gcrsl.datasets import COLLECTABLE, load_dataset
from gcrsl.mazes import TASKS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--datasets", nargs="+", choices=list(TASKS), default=list(COLLECTABLE))
    parser.add_argument("--ant-policy", help="antmaze: ant policy weights (default: shipped)")
    add_per_cpu_flag(parser)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    torch.set_num_threads(1)  # the ant policy's forward too: one thread on the one core
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.datasets:
            rates, seconds = [], []
            for r in range(args.repeats):
                out = Path(tmp) / f"{name}-{r}.parquet"
                start = time.perf_counter()
                collect(name, args.transitions, seed=0, out=out, progress=False,
                        ant_weights=args.ant_policy)  # fmt: skip
                elapsed = time.perf_counter() - start
                n = len(load_dataset(out))
                seconds.append(elapsed)
                rates.append(n / elapsed)
            data = load_dataset(out)
            lengths = data.episode_lengths
            rows[name] = {
                "median_transitions_per_s": statistics.median(rates),
                "median_seconds": statistics.median(seconds),
                "repeats": args.repeats,
                "rates": rates,
                "transitions": len(data),
                "episodes": len(lengths),
                "episode_length_mean": float(lengths.mean()),
                "episode_length_std": float(lengths.std()),
                "episode_length_min": int(lengths.min()),
                "episode_length_max": int(lengths.max()),
            }
            print(
                f"{name:18} {rows[name]['median_transitions_per_s']:>10,.0f} tr/s  "
                f"{rows[name]['median_seconds']:6.1f} s  episodes {len(lengths):6d}  "
                f"length {lengths.mean():6.1f} +- {lengths.std():5.1f} "
                f"[{lengths.min()}, {lengths.max()}]"
            )
    # datasets measured before keep their rows (a run for antmaze leaves pointmaze's)
    previous = results_dir(args.per_cpu) / "collect_speed.json"
    kept = json.loads(previous.read_text()).get("datasets", {}) if previous.exists() else {}
    path = write_result(
        "collect_speed",
        {
            "transitions": args.transitions,
            "cores_used": 1,  # each row has its own repeats; the machine is the last run's
            "datasets": {**kept, **rows},
        },
        args.per_cpu,
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
