"""Where an update's time goes: torch.profiler over repeated updates of one algorithm at the
reference sizes (benchmarks/update_speed.py), self CPU time grouped by what the op is part of
(matmuls, layer norms, softmax and attention, GELU, dropout, the optimiser, copies, ...).

    python -m benchmarks.update_profile --algo dt [--threads 1] [--updates 30]

Shares are of the profiled wall time; the matmul share against update_speed's fraction of
peak says how much the rest bounds the update. Writes benchmarks/results/update_profile_<algo>.json.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch
from torch.profiler import ProfilerActivity, profile

from benchmarks.common import add_per_cpu_flag, write_result
from benchmarks.update_speed import TINY_VAE
from gcrsl.algos import build_algorithm
from gcrsl.config import TrainConfig
from gcrsl.labels import LabelCache
from gcrsl.train import collected_dataset, load_labels

# op-name substrings -> the part of the update they belong to (first match wins)
GROUPS = [
    ("matmul", ("addmm", "mm", "bmm", "matmul", "linear")),
    ("attention", ("scaled_dot_product", "_flash_attention", "softmax", "masked_fill")),
    ("layer_norm", ("layer_norm",)),
    ("gelu", ("gelu",)),
    ("dropout", ("randint", "ge", "mul", "bernoulli", "dropout")),
    ("optimizer", ("_fused_adam", "adamw", "_foreach", "clip_grad", "norm", "lerp")),
    ("copy_layout", ("copy_", "clone", "contiguous", "cat", "stack", "repeat", "index")),
    ("loss_tanh", ("tanh", "mse", "sub", "pow", "mean", "sum")),
]


def group_of(name: str) -> str:
    lowered = name.lower()
    for group, keys in GROUPS:
        if any(k in lowered for k in keys):
            return group
    return "other"


def reference_inputs(algo_name: str, dataset: str) -> tuple[TrainConfig, object, object]:
    """(config, dataset, labels) of an algorithm at update_speed's reference sizes, fp32."""
    dt = algo_name in ("dt", "gcreinsl-dt")
    config = TrainConfig(
        algo=algo_name,
        dataset=dataset,
        context=5 if dt else None,
        vae=TINY_VAE,
        precision="fp32",
        device="cpu",
    ).resolved()
    path, data = collected_dataset(dataset, 1_000_000, 0)
    with tempfile.TemporaryDirectory() as tmp:
        labels = load_labels(config, data, path, LabelCache(tmp))
    return config, data, labels


def profile_updates(algo_name: str, updates: int, dataset: str) -> dict:
    config, data, labels = reference_inputs(algo_name, dataset)
    torch.manual_seed(0)
    algo = build_algorithm(config, data, labels)
    rng = np.random.default_rng(0)
    batches = [algo.sample(rng) for _ in range(updates + 5)]
    for b in batches[:5]:
        algo.update(b)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        start = time.perf_counter()
        for b in batches[5:]:
            algo.update(b)
        wall = time.perf_counter() - start
    ops: dict[str, float] = {}
    for event in prof.key_averages():
        ops[event.key] = ops.get(event.key, 0.0) + event.self_cpu_time_total / 1e6
    groups: dict[str, float] = {}
    for name, seconds in ops.items():
        groups[group_of(name)] = groups.get(group_of(name), 0.0) + seconds
    total = sum(groups.values())
    top = sorted(ops.items(), key=lambda kv: -kv[1])[:20]
    return {
        "algo": algo_name,
        "updates": updates,
        "update_ms": 1e3 * wall / updates,
        "share_of_self_time": {
            g: s / total for g, s in sorted(groups.items(), key=lambda kv: -kv[1])
        },
        "top_ops_ms_per_update": {k: 1e3 * v / updates for k, v in top},
    }


def dt_matmul_shapes(
    batch: int = 256, context: int = 5, dim: int = 128
) -> list[tuple[int, int, int]]:
    """(m, k, n) of every matmul of one DT block's forward and backward at the reference
    sizes: rows = batch x 2 tokens x context; qkv, proj, fc1, fc2 and their two gradients."""
    rows = batch * 2 * context
    shapes = []
    for k, n in [(dim, 3 * dim), (dim, dim), (dim, 4 * dim), (4 * dim, dim)]:
        shapes += [(rows, k, n), (rows, n, k), (k, rows, n)]  # forward, dX, dW
    return shapes


def shape_efficiency(shapes: list[tuple[int, int, int]], seconds: float = 0.5) -> dict:
    """fp32 GFLOP/s of each matmul shape alone, best of repeated runs, and the FLOP-weighted
    mean: what the matmuls could reach if nothing else took time."""
    out, flops, time_total = {}, 0.0, 0.0
    for m, k, n in shapes:
        a, b = torch.randn(m, k), torch.randn(k, n)
        for _ in range(3):
            a @ b
        best, start = float("inf"), time.perf_counter()
        while time.perf_counter() - start < seconds:
            t = time.perf_counter()
            a @ b
            best = min(best, time.perf_counter() - t)
        f = 2.0 * m * k * n
        out[f"{m}x{k}x{n}"] = f / best / 1e9
        flops, time_total = flops + f, time_total + best
    return {"gflops_by_shape": out, "weighted_gflops": flops / time_total / 1e9}


def compile_comparison(algo_name: str, updates: int, dataset: str) -> dict:
    """Median update time, eager against each transformer block compiled by inductor
    (dynamic=False), timed alternately on the same batches from the same initial weights."""
    import statistics

    config, data, labels = reference_inputs(algo_name, dataset)
    torch.manual_seed(0)
    eager = build_algorithm(config, data, labels)
    torch.manual_seed(0)
    compiled = build_algorithm(config, data, labels)
    for block in compiled.transformer.blocks:
        block.forward = torch.compile(block.forward, dynamic=False)
    rng = np.random.default_rng(0)
    batches = [eager.sample(rng) for _ in range(updates + 3)]
    start = time.perf_counter()
    compiled.update(batches[0])
    compiled.update(batches[1])
    compile_s = time.perf_counter() - start
    for b in batches[:3]:
        eager.update(b)
    times: dict[str, list[float]] = {"eager": [], "compiled": []}
    for b in batches[3:]:
        for name, algo in (("eager", eager), ("compiled", compiled)):
            t = time.perf_counter()
            algo.update(b)
            times[name].append(time.perf_counter() - t)
    eager_ms, compiled_ms = (1e3 * statistics.median(times[k]) for k in ("eager", "compiled"))
    return {
        "compile_seconds": compile_s,
        "eager_ms": eager_ms,
        "compiled_ms": compiled_ms,
        "speedup": eager_ms / compiled_ms,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--algo", default="dt", choices=["rvs", "gcreinsl-rvs", "dt", "gcreinsl-dt"]
    )
    parser.add_argument("--updates", type=int, default=30)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--dataset", default="pointmaze-medium")
    parser.add_argument(
        "--compile",
        action="store_true",
        help="DT family: also time updates with each transformer block under torch.compile",
    )
    add_per_cpu_flag(parser)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    from benchmarks.update_speed import matmul_peak

    peak = matmul_peak()
    result = profile_updates(args.algo, args.updates, args.dataset)
    result["threads"] = args.threads
    result["matmul_peak_gflops_fp32"] = peak
    if args.algo in ("dt", "gcreinsl-dt"):
        shapes = shape_efficiency(dt_matmul_shapes())
        shapes["fraction_of_peak"] = shapes["weighted_gflops"] / peak
        result["dt_matmul_shapes"] = shapes
        print(
            f"DT's matmul shapes alone: {shapes['weighted_gflops']:.0f} GFLOP/s = "
            f"{100 * shapes['fraction_of_peak']:.0f} % of the {peak:.0f} GFLOP/s fp32 peak"
        )
    print(
        f"{args.algo}: {result['update_ms']:.1f} ms per update (profiled), {args.threads} thread(s)"
    )
    for group, share in result["share_of_self_time"].items():
        print(f"  {group:12} {100 * share:5.1f} %")
    for name, ms in list(result["top_ops_ms_per_update"].items())[:12]:
        print(f"    {name:40} {ms:7.2f} ms")
    if args.compile and args.algo in ("dt", "gcreinsl-dt"):
        result["compile"] = compile_comparison(args.algo, args.updates, args.dataset)
        c = result["compile"]
        print(
            f"torch.compile per block: {c['compiled_ms']:.1f} ms against eager "
            f"{c['eager_ms']:.1f} ms ({c['speedup']:.2f}x; "
            f"compiled in {c['compile_seconds']:.1f} s)"
        )
    name = f"update_profile_{args.algo}_{args.threads}t"
    print(f"wrote {write_result(name, result, args.per_cpu)}")


if __name__ == "__main__":
    main()
