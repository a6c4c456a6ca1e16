"""Time per update of each algorithm at the reference sizes, fp32 and bf16, 2 and 1 threads.

    python -m benchmarks.update_speed [--repeats 60] [--threads 2 1] [--precisions fp32 bf16]

Reference sizes: RvS-family MLPs 2 x 1024, batch 256; DT family 3 blocks x 128, 1 head,
context 5, batch 256, dropout 0.1. For each algorithm it reports the median of
  - the bare model update (forward, backward, clip, optimiser step) on pre-sampled batches,
  - the whole training step (batch sampling, relabelling, augmentation or Q-label lookup,
    then the update), as the training loop runs it,
and the achieved GFLOP/s (FLOPs of one update counted by torch's FlopCounterMode) as a
fraction of this machine's matmul peak in the same precision, measured in the same run
(4096x1024x1024, fp32 and bf16). Precisions are timed alternately per algorithm, so both
see the same machine. Writes benchmarks/results/update_speed.json.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from benchmarks.common import add_per_cpu_flag, write_result
from gcrsl.algos import build_algorithm
from gcrsl.collect import collected_dataset
from gcrsl.compute import FORMATS, torch_dtype
from gcrsl.config import TrainConfig
from gcrsl.labels import LabelCache, VAEConfig
from gcrsl.train import load_labels

CASES = [
    ("rvs", "none"),
    ("rvs", "tgda"),
    ("gcreinsl-rvs", "none"),
    ("dt", "none"),
    ("dt", "tgda"),
    ("gcreinsl-dt", "none"),
]
TINY_VAE = VAEConfig(width=32, steps=50, samples=4)  # labels only need to exist here


def matmul_peak(
    seconds: float = 2.0,
    dtype: torch.dtype = torch.float32,
    shape: tuple[int, int, int] = (4096, 1024, 1024),
) -> float:
    """GFLOP/s of an (m x k) @ (k x n) matmul in `dtype`, best of repeated runs."""
    m, k, n = shape
    a, b = torch.randn(m, k, dtype=dtype), torch.randn(k, n, dtype=dtype)
    for _ in range(3):
        a @ b
    best, start = 0.0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        t = time.perf_counter()
        a @ b
        best = max(best, 2 * m * k * n / (time.perf_counter() - t) / 1e9)
    return best


def update_flops(algo, batch) -> int:
    with FlopCounterMode(display=False) as counter:
        algo.update(batch)
    return counter.get_total_flops()


def time_case(algo, rng, repeats: int) -> tuple[float, float]:
    """Median seconds of the bare update and of the whole step, measured alternately so that
    drift in the machine's speed affects both alike."""
    for _ in range(5):
        algo.update(algo.sample(rng))
    bare, full = [], []
    for _ in range(repeats):
        batch = algo.sample(rng)
        t = time.perf_counter()
        algo.update(batch)
        bare.append(time.perf_counter() - t)
        t = time.perf_counter()
        algo.update(algo.sample(rng))
        full.append(time.perf_counter() - t)
    return statistics.median(bare), statistics.median(full)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=60)
    parser.add_argument("--threads", type=int, nargs="+", default=[2, 1])
    parser.add_argument("--precisions", nargs="+", default=list(FORMATS), choices=FORMATS)
    parser.add_argument("--dataset", default="pointmaze-medium")
    parser.add_argument("--only", nargs="+", help="algorithm names to time, e.g. rvs dt+tgda")
    add_per_cpu_flag(parser)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path, data = collected_dataset(args.dataset, 1_000_000, 0)
        cache = LabelCache(tmp)
        results: dict = {"dataset": args.dataset, "repeats": args.repeats, "threads": {}}
        for threads in args.threads:
            torch.set_num_threads(threads)
            peaks = {p: matmul_peak(dtype=torch_dtype(p)) for p in args.precisions}
            print(
                f"threads {threads}  matmul peak "
                + "  ".join(f"{p} {v:.0f} GFLOP/s" for p, v in peaks.items())
            )
            rows: dict = {}
            for algo_name, augment in CASES:
                name = algo_name if augment == "none" else f"{algo_name}+{augment}"
                if args.only and name not in args.only:
                    continue
                rows[name] = {}
                for precision in args.precisions:
                    r = time_algorithm(
                        algo_name, augment, precision, args.dataset, data, path, cache, args
                    )
                    rows[name][precision] = r
                    print(
                        f"threads {threads}  {name:18} {precision}  "
                        f"update {r['update_ms']:7.2f} ms  "
                        f"step {r['train_step_ms']:7.2f} ms ({r['step_over_update']:.2f}x)",
                        flush=True,
                    )
                if len(rows[name]) == 2:
                    ratio = rows[name]["fp32"]["update_ms"] / rows[name]["bf16"]["update_ms"]
                    rows[name]["fp32_over_bf16"] = ratio
                    print(f"threads {threads}  {name:18} bf16 is {ratio:.2f}x faster")
            results["threads"][str(threads)] = {
                "matmul_peak_gflops": peaks,
                "algorithms": rows,
            }
        for threads, block in results["threads"].items():
            torch.set_num_threads(int(threads))
            for name, by_precision in block["algorithms"].items():
                for precision in args.precisions:
                    r = by_precision[precision]
                    config, labels = r.pop("flops_of")
                    r["gflop_per_update"] = update_flops_of(config, data, labels) / 1e9
                    r["gflops"] = r["gflop_per_update"] / (r["update_ms"] / 1e3)
                    r["fraction_of_peak"] = r["gflops"] / block["matmul_peak_gflops"][precision]
                    print(
                        f"threads {threads}  {name:18} {precision}  "
                        f"{r['gflop_per_update']:6.2f} GFLOP per update, "
                        f"{r['gflops']:6.0f} GFLOP/s = "
                        f"{100 * r['fraction_of_peak']:4.1f}% of the {precision} peak"
                    )
    print(f"wrote {write_result('update_speed', results, args.per_cpu)}")


def time_algorithm(algo_name, augment, precision, dataset, data, path, cache, args) -> dict:
    dt = algo_name in ("dt", "gcreinsl-dt")
    config = TrainConfig(
        algo=algo_name,
        dataset=dataset,
        augment=augment,
        context=5 if dt else None,
        vae=TINY_VAE,
        precision=precision,
        device="cpu",
    ).resolved()
    labels = load_labels(config, data, path, cache)
    torch.manual_seed(0)
    algo = build_algorithm(config, data, labels)
    rng = np.random.default_rng(0)
    bare, full = time_case(algo, rng, args.repeats)
    return {
        "update_ms": 1e3 * bare,
        "train_step_ms": 1e3 * full,
        "step_over_update": full / bare,
        # FLOPs are counted after all timing (main): FlopCounterMode leaves the process
        # that used it measurably slower (about 40 % on the bf16 RvS update) afterwards.
        "flops_of": (config, labels),
    }


def update_flops_of(config: TrainConfig, data, labels) -> int:
    torch.manual_seed(0)
    algo = build_algorithm(config, data, labels)
    return update_flops(algo, algo.sample(np.random.default_rng(0)))


if __name__ == "__main__":
    main()
