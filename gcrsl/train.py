"""The training loop shared by all algorithms: seeding, evaluation, checkpoints, callbacks.

    result = train(TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-medium"), run_dir="runs/a")

With a run directory the loop writes `config.json`, `checkpoint.pt` (after every evaluation),
`metrics.jsonl` (one line per evaluation) and, at the end, `final.json`. Running the same
config on the same run directory again resumes from the last checkpoint and reaches the same
weights and metrics as an uninterrupted run; a finished run returns its stored result. The
library knows nothing of Ray or MLflow: they attach through `callback(step, metrics,
checkpoint_path)`, called after each evaluation.
"""

from __future__ import annotations

import json
import pickle
import random
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from gcrsl.algos import build_algorithm
from gcrsl.collect import (  # noqa: F401 (all but run_dataset: re-exported)
    check_dataset_available,
    collected_dataset,
    ensure_dataset,
    run_dataset,
)
from gcrsl.compute import flush_denormal, resolve_device
from gcrsl.config import TrainConfig
from gcrsl.datasets import Dataset
from gcrsl.evaluate import evaluate
from gcrsl.files import atomic_write, atomic_write_json, atomic_write_lines, set_aside
from gcrsl.labels.cache import LabelCache
from gcrsl.labels.identity import dataset_fingerprint
from gcrsl.labels.labelset import LabelSet
from gcrsl.mazes import get_task

Callback = Callable[[int, dict[str, float], Path | None], None]
CHECKPOINT = "checkpoint.pt"
CHECKPOINT_VERSION = 1
# what torch.load(weights_only=True) raises on a truncated, corrupt or code-carrying file
UNREADABLE_CHECKPOINT = (RuntimeError, EOFError, OSError, pickle.UnpicklingError)


@dataclass
class RunResult:
    config: TrainConfig  # the resolved config
    metrics: dict[str, float]  # the final evaluation's metrics (and the training averages)
    history: list[dict[str, float]] = field(default_factory=list)  # one entry per evaluation
    run_dir: Path | None = None
    resumed_from: int = 0  # the step a resumed run started at (0: fresh)
    device: str = "cpu"  # the torch device it trained on (config.device may say "auto")


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, numpy's legacy global and torch; return the batch-sampling generator."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def load_labels(
    config: TrainConfig,
    data: Dataset,
    dataset_path: Path,
    cache: LabelCache,
    device: torch.device | str = "cpu",
) -> LabelSet | None:
    """The run's label set from the cache (computed on `device` if absent), or None."""
    if not config.uses_labels:
        return None
    return cache.get(
        data,
        dataset_fingerprint(dataset_path),
        config.vae,
        config.vae.label_seed(config.seed),
        progress=sys.stderr.isatty(),
        device=device,
    )


def train(
    config: TrainConfig,
    run_dir: Path | str | None = None,
    callback: Callback | None = None,
    data_dir: Path | str | None = None,
    cache: LabelCache | str | Path | None = None,
    progress: bool = False,
) -> RunResult:
    """Train and periodically evaluate one run; see the module docstring."""
    config = config.resolved()
    run_dir = Path(run_dir).expanduser().resolve() if run_dir else None
    state = None
    if run_dir:  # a run dir holding another config is an error before any compute
        finished = _finished_result(config, run_dir)
        if finished is not None:
            return finished
        state = _load_checkpoint(run_dir, config)
    previous_threads = torch.get_num_threads()
    if config.threads:
        torch.set_num_threads(config.threads)
    try:
        return _train(config, run_dir, state, callback, data_dir, cache, progress)
    finally:
        torch.set_num_threads(previous_threads)


def _train(
    config: TrainConfig,
    run_dir: Path | None,
    state: dict[str, Any] | None,
    callback: Callback | None,
    data_dir: Path | str | None,
    cache: LabelCache | str | Path | None,
    progress: bool,
) -> RunResult:
    device = resolve_device(config.device)
    if not isinstance(cache, LabelCache):
        cache = LabelCache(cache)
    dataset_path, data = run_dataset(config, data_dir)
    labels = load_labels(config, data, dataset_path, cache, device)
    # the updates and evaluations only: a label set's bytes must not depend on who made it
    with flush_denormal(config.flush_denormal):
        return _fit(config, data, labels, device, run_dir, state, callback, progress)


def _fit(
    config: TrainConfig,
    data: Dataset,
    labels: LabelSet | None,
    device: torch.device,
    run_dir: Path | None,
    state: dict[str, Any] | None,
    callback: Callback | None,
    progress: bool,
) -> RunResult:
    """The updates and evaluations of a run (resumed from `state` if given)."""
    rng = seed_everything(config.seed)
    algo = build_algorithm(config, data, labels, device)
    algo.train()
    step, history = 0, []
    if run_dir:
        run_dir.mkdir(parents=True, exist_ok=True)
        atomic_write_json(run_dir / "config.json", config.to_dict())
        if state is not None:
            algo.load_training_state(state["algo"])
            rng.bit_generator.state = state["rng"]["numpy"]
            torch.set_rng_state(state["rng"]["torch"])
            if device.type == "cuda" and state["rng"].get("cuda") is not None:
                torch.cuda.set_rng_state(state["rng"]["cuda"], device)
            random.setstate(_python_rng_state(state["rng"]["python"]))
            step, history = state["step"], state["history"]
    resumed_from = step

    sums: dict[str, float] = defaultdict(float)
    count = 0
    step_times: list[float] = []
    bar = tqdm(
        total=config.steps,
        initial=step,
        desc=f"train {config.algo}",
        disable=not progress,
        mininterval=2,
    )
    evaluate_at = set(config.evaluation_steps())
    pairs = get_task(config.dataset).pairs(config.eval_pairs)
    while step < config.steps:
        start = time.perf_counter()
        info = algo.update(algo.sample(rng))
        step_times.append(time.perf_counter() - start)
        for key, value in info.items():
            sums[key if key.startswith("train/") else f"train/{key}"] += value
        count += 1
        step += 1
        bar.update(1)
        if step in evaluate_at:
            metrics = {k: v / count for k, v in sums.items()}
            metrics["train/lr"] = algo.scheduler.get_last_lr()[0]
            metrics["time/step_ms"] = 1e3 * statistics.median(step_times)
            eval_start = time.perf_counter()
            with algo.evaluating():
                episodes = (
                    config.final_eval_episodes if step == config.steps else config.eval_episodes
                )
                result = evaluate(
                    algo.policy(), config.dataset, episodes, seed=config.eval_seed, pairs=pairs
                )
            metrics.update(result.metrics())
            metrics["eval/episodes_per_pair"] = episodes
            metrics["time/eval_s"] = time.perf_counter() - eval_start
            history.append({"step": step, **metrics})
            checkpoint = None
            if run_dir:
                checkpoint = _save_checkpoint(run_dir, config, step, algo, rng, history)
            if callback is not None:
                callback(step, metrics, checkpoint)
            sums, count, step_times = defaultdict(float), 0, []
    bar.close()
    final = dict(history[-1]) if history else {}
    final.pop("step", None)
    outcome = RunResult(config, final, history, run_dir, resumed_from, str(device))
    if run_dir:
        atomic_write_json(
            run_dir / "final.json",
            {
                "config": config.to_dict(),
                "metrics": final,
                "history": history,
                "device": str(device),
            },
        )
    return outcome


# -- checkpoints ------------------------------------------------------------------------
def _save_checkpoint(
    run_dir: Path, config: TrainConfig, step: int, algo, rng: np.random.Generator, history
) -> Path:
    state = {
        "version": CHECKPOINT_VERSION,
        "config": config.to_dict(),
        "step": step,
        "algo": algo.training_state(),
        "rng": {
            "numpy": rng.bit_generator.state,
            "torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state(algo.device) if algo.device.type == "cuda" else None,
            "python": random.getstate(),
        },
        "history": history,
    }
    path = atomic_write(run_dir / CHECKPOINT, lambda f: torch.save(state, f))
    lines = [json.dumps(h, sort_keys=True) for h in history]
    atomic_write_lines(run_dir / "metrics.jsonl", lines)
    return path


def _load_checkpoint(run_dir: Path, config: TrainConfig) -> dict[str, Any] | None:
    path = run_dir / CHECKPOINT
    if not path.exists():
        return None
    try:
        # weights_only: a checkpoint from shared storage can hold tensors and plain Python
        # values only, never code that runs on load
        state = torch.load(path, map_location="cpu", weights_only=True)
    except UNREADABLE_CHECKPOINT as exc:
        set_aside(path, f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}")
        print("gcrsl: this run starts again from step 0", file=sys.stderr)
        return None
    if state.get("version") != CHECKPOINT_VERSION:
        raise ValueError(
            f"{path}: checkpoint version {state.get('version')}, expected {CHECKPOINT_VERSION}"
        )
    _check_same_config(path, TrainConfig.from_dict(state["config"]), config)
    return state


def check_run_dir(config: TrainConfig, run_dir: Path | str) -> None:
    """Raise ValueError when `run_dir` holds a run of another config (resolved `config`)."""
    config, run_dir = config.resolved(), Path(run_dir).expanduser().resolve()
    if _finished_result(config, run_dir) is None:
        _load_checkpoint(run_dir, config)


def load_trained(
    checkpoint: Path | str,
    data_dir: Path | str | None = None,
    cache: LabelCache | str | Path | None = None,
    device: str = "cpu",
):
    """The trained algorithm of a checkpoint (a run dir's `checkpoint.pt`, or a sweep
    child run's `policy/checkpoint.pt` artifact), in evaluation mode:

        algo = load_trained("runs/a/checkpoint.pt")
        act = algo.policy()            # act(observations (B, 4), goals (B, 2)) -> (B, 2)

    Its config comes from the checkpoint. The dataset (normalisers, and the label range a
    GCReinSL actor is conditioned within) is collected again when missing (deterministic,
    the same bytes) and the label set read from the cache, computed when missing."""
    path = Path(checkpoint).expanduser()
    if path.is_dir():
        path = path / CHECKPOINT
    state = torch.load(path, map_location="cpu", weights_only=True)
    config = TrainConfig.from_dict(state["config"]).resolved()
    dev = resolve_device(device)
    dataset_path, data = run_dataset(config, data_dir)
    cache = cache if isinstance(cache, LabelCache) else LabelCache(cache)
    labels = load_labels(config, data, dataset_path, cache, dev)
    algo = build_algorithm(config, data, labels, dev)
    algo.load_training_state(state["algo"])
    algo.eval()
    return algo


def checkpoint_step(run_dir: Path | str) -> int:
    """The step a run dir's checkpoint holds (0: none, or unreadable; train sets it aside)."""
    path = Path(run_dir) / CHECKPOINT
    try:
        return int(torch.load(path, map_location="cpu", weights_only=True)["step"])
    except (*UNREADABLE_CHECKPOINT, KeyError):
        return 0


def _finished_result(config: TrainConfig, run_dir: Path) -> RunResult | None:
    path = run_dir / "final.json"
    if not path.exists():
        return None
    try:
        stored = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        set_aside(path, str(exc))  # the checkpoint, if readable, finishes the run again
        return None
    _check_same_config(path, TrainConfig.from_dict(stored["config"]), config)
    return RunResult(
        config,
        stored["metrics"],
        stored["history"],
        run_dir,
        resumed_from=config.steps,
        device=stored.get("device", "cpu"),
    )


def _check_same_config(path: Path, stored: TrainConfig, config: TrainConfig) -> None:
    # Where a run computes is not what it is: a checkpoint made on a GPU resumes on a CPU.
    diff = {k: v for k, v in stored.diff(config).items() if k != "device"}
    if diff:
        changes = ", ".join(f"{k}: {a!r} -> {b!r}" for k, (a, b) in diff.items())
        raise ValueError(
            f"{path.parent} holds a run with another config ({changes}); "
            "use a new --run-dir or the same arguments"
        )


def _python_rng_state(state):
    # torch.load turns the tuple of Python's random state into lists; setstate wants tuples.
    version, internal, gauss = state
    return version, tuple(internal), gauss
