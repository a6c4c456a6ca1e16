"""CPU use of the smoke m-ablation: is the machine busy training?

    python -m benchmarks.sweep_cpu [--address 127.0.0.1:6379] [--precisions fp32 bf16]
                                   [-- extra sweep options]

Runs `sweeps/m_ablation.py --preset smoke` on fresh storage and a fresh MLflow store in a
temporary folder (so the label sets are computed, as on a first run) and reports
  - the sweep's own account, `sweep/cpu_busy_fraction`: CPU seconds of the trial processes
    and label tasks over (CPUs x the sweep's wall time, driver start to report), and
  - the machine's: the busy share of /proc/stat over the same run, everything included
    (Ray's own processes, the driver, MLflow),
plus the wall time, the sweep's own printed estimate (sweeps.budget) and the ablation
table, once per precision (`--precision fp32`, then `bf16`), with the matmul peaks of both.
Run it on an otherwise idle machine.
Writes benchmarks/results/sweep_cpu.json.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import torch

from benchmarks.common import write_result
from benchmarks.update_speed import matmul_peak
from gcrsl.compute import FORMATS, torch_dtype

ROOT = Path(__file__).resolve().parent.parent


def cpu_times() -> tuple[float, float]:
    """(busy, total) jiffies of all CPUs from /proc/stat."""
    fields = [float(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle + iowait
    return sum(fields) - idle, sum(fields)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--address", help="run on this Ray cluster instead of a local Ray")
    parser.add_argument("--precisions", nargs="+", default=["fp32", "bf16"], choices=FORMATS)
    parser.add_argument("extra", nargs="*", help="more sweep options, after --")
    args = parser.parse_args()
    torch.set_num_threads(2)
    peaks = {p: matmul_peak(dtype=torch_dtype(p)) for p in FORMATS}
    print("matmul peak " + "  ".join(f"{p} {v:.0f} GFLOP/s" for p, v in peaks.items()))
    results = {}
    for precision in args.precisions:
        results[precision] = run_smoke_sweep(args, ["--precision", precision])
    if len(results) == 2:
        ratio = results["fp32"]["sweep_wall_seconds"] / results["bf16"]["sweep_wall_seconds"]
        print(f"the bf16 sweep took {1 / ratio:.2f}x the fp32 sweep's wall time")
    payload = {"matmul_peak_gflops": peaks, "precisions": results}
    print(f"wrote {write_result('sweep_cpu', payload)}")


def run_smoke_sweep(args: argparse.Namespace, options: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cmd = [
            sys.executable,
            str(ROOT / "sweeps" / "m_ablation.py"),
            "--preset",
            "smoke",
            "--storage",
            str(tmp / "ray"),
            "--tracking-uri",
            f"sqlite:///{tmp / 'mlflow.db'}",
            *(["--address", args.address] if args.address else []),
            *options,
            *args.extra,
        ]
        env = {**os.environ, "RAY_AUTH_MODE": os.environ.get("RAY_AUTH_MODE", "token")}
        samples: list[tuple[float, float, float]] = []
        done = threading.Event()

        def sample() -> None:
            while not done.is_set():
                samples.append((time.time(), *cpu_times()))
                done.wait(0.5)

        thread = threading.Thread(target=sample, daemon=True)
        thread.start()
        start = time.time()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        wall = time.time() - start
        done.set()
        thread.join()
        if proc.returncode != 0:
            sys.exit(f"the sweep failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
        from mlflow import MlflowClient

        client = MlflowClient(f"sqlite:///{tmp / 'mlflow.db'}")
        runs = client.search_runs(
            [e.experiment_id for e in client.search_experiments()], "tags.`gcrsl.role` = 'sweep'"
        )
        parent = runs[0]
        metrics = parent.data.metrics
        table = Path(client.download_artifacts(parent.info.run_id, "report/ablation.md", str(tmp)))
        markdown = table.read_text()
        estimate = next(
            (line for line in proc.stdout.splitlines() if "expected wall" in line), None
        )
    busy = samples[-1][1] - samples[0][1]
    total = samples[-1][2] - samples[0][2]
    result = {
        "command": " ".join(cmd[1:]).replace(str(tmp), "<tmp>"),
        "process_wall_seconds": wall,
        "sweep_wall_seconds": metrics["sweep/wall_seconds"],
        "trials": metrics["sweep/trials"],
        "cluster_cpus": metrics["sweep/cluster_cpus"],
        "sweep_cpu_busy_fraction": metrics["sweep/cpu_busy_fraction"],
        "trial_cpu_seconds": metrics["sweep/trial_cpu_seconds"],
        "label_cpu_seconds": metrics["sweep/label_cpu_seconds"],
        "label_sets": metrics["sweep/label_sets"],
        "machine_cpu_busy_fraction": busy / total if total else 0.0,
        "estimate_printed": estimate,
        "ablation_table": markdown,
    }
    print(
        f"[{' '.join(options)}] sweep wall {result['sweep_wall_seconds']:.0f} s "
        f"(process {wall:.0f} s), {result['trials']:.0f} trials on "
        f"{result['cluster_cpus']:.0f} CPUs\n"
        f"busy with training (trial + label CPU / CPUs x wall): "
        f"{100 * result['sweep_cpu_busy_fraction']:.1f}%\n"
        f"machine busy (/proc/stat, everything): "
        f"{100 * result['machine_cpu_busy_fraction']:.1f}%\n"
        f"its own estimate: {estimate}\n\n{markdown}",
        flush=True,
    )
    return result


if __name__ == "__main__":
    main()
