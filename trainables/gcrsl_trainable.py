"""Ray Tune trainables: one gcrsl training run per trial, and the label-precomputation task.

A trial's config is a `trainables.payload.TrialParams` as a dict (built by
sweeps/tuner.py): its run, the sweep's paths, and what a searcher sampled. The trainable trains
with `gcrsl.train.train`, reports the metrics of every evaluation with
`ray.tune.report(..., checkpoint=...)`, and resumes from `ray.tune.get_checkpoint()`, which
gcrsl's checkpoints make exact. Torch threads follow the CPUs Ray gave the trial.
"""

from __future__ import annotations

import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

import ray
import torch
from ray import tune

from gcrsl.collect import run_dataset
from gcrsl.compute import resolve_device
from gcrsl.config import TrainConfig
from gcrsl.datasets import default_dataset_path
from gcrsl.files import atomic_write_json
from gcrsl.labels import LabelCache, dataset_fingerprint
from gcrsl.train import CHECKPOINT, checkpoint_step, train
from trainables.payload import SweepPaths, TrialParams


def _cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _assigned_cpus() -> int:
    cpus = ray.get_runtime_context().get_assigned_resources().get("CPU", 1)
    return max(1, int(cpus))


def train_gcrsl(trial_config: dict) -> None:
    """Function trainable: `trial_config` is a TrialParams dict."""
    trial = TrialParams.from_tune(trial_config)
    config = TrainConfig.from_dict({**trial.train_config(), "threads": _assigned_cpus()})
    paths = trial.paths
    # reaches `ray job logs` through the driver (log_to_driver when it joined a cluster)
    print(
        f"gcrsl trial {trial.run.name}: {config.threads} CPU(s) on node "
        f"{ray.get_runtime_context().get_node_id()[:12]}",
        flush=True,
    )
    cpu0, wall0 = _cpu_seconds(), time.time()
    run_dir = Path(tempfile.mkdtemp(prefix="gcrsl-trial-"))
    checkpoint = tune.get_checkpoint()
    resumed_from = 0
    if checkpoint is not None:
        with checkpoint.as_directory() as folder:
            shutil.copy(Path(folder) / CHECKPOINT, run_dir / CHECKPOINT)
        resumed_from = checkpoint_step(run_dir)
    status_file = None
    if paths.status_dir:  # for tests and benchmarks: where each trial's process is
        status_file = Path(paths.status_dir) / f"{tune.get_context().get_trial_id()}.json"
        status_file.parent.mkdir(parents=True, exist_ok=True)

    fail_at = trial.run.fail_at_step  # testing only: a trial that fails
    dataset: dict[str, str] = {}  # the dataset's identity, sent with the first result

    def report(step: int, metrics: dict, checkpoint_path: Path | None) -> None:
        if fail_at is not None and step >= fail_at:
            raise RuntimeError(f"injected failure at step {step}")
        if not dataset:  # the file exists by the first evaluation
            path = default_dataset_path(
                config.dataset,
                config.dataset_seed,
                config.transitions,
                Path(paths.data_dir) if paths.data_dir else None,
            )
            dataset.update(
                {"trial/dataset_path": str(path), "trial/dataset_sha256": dataset_fingerprint(path)}
            )
        usage = {
            "trial/cpu_seconds": _cpu_seconds() - cpu0,
            "trial/wall_seconds": time.time() - wall0,
            "trial/resumed_from_step": resumed_from,
        }
        with tempfile.TemporaryDirectory() as folder:
            shutil.copy(checkpoint_path, Path(folder) / CHECKPOINT)
            tune.report(
                {"step": step, **metrics, **usage, **dataset},
                checkpoint=tune.Checkpoint.from_directory(folder),
            )
        if status_file is not None:
            node = ray.get_runtime_context().get_node_id()
            status = {"pid": os.getpid(), "node_id": node, "step": step, **usage}
            atomic_write_json(status_file, status, None)

    try:
        train(
            config,
            run_dir=run_dir,
            callback=report,
            data_dir=paths.data_dir or None,
            cache=paths.label_cache,
        )
    finally:
        shutil.rmtree(run_dir, ignore_errors=True)


@ray.remote
def compute_labels(train: dict, paths: dict, threads: int) -> dict:
    """Fill the label cache for one run config (`train`, a TrainConfig dict; `paths`, a
    SweepPaths dict), a no-op when present. Returns the key and the CPU usage."""
    paths = SweepPaths(**paths)
    torch.set_num_threads(threads)
    cpu0, wall0 = _cpu_seconds(), time.time()
    config = TrainConfig.from_dict(train).resolved()
    path, data = run_dataset(config, paths.data_dir or None)
    cache = LabelCache(paths.label_cache)
    labels = cache.get(
        data,
        dataset_fingerprint(path),
        config.vae,
        config.vae.label_seed(config.seed),
        device=resolve_device(config.device),
    )
    return {
        "key": labels.meta["key"],
        "cpu_seconds": _cpu_seconds() - cpu0,
        "wall_seconds": time.time() - wall0,
        "threads": threads,
    }
