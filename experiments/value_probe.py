"""Where a trained gcreinsl-rvs value model sits against its labels, on and off the data.

    python -m experiments.value_probe RUN_DIR [RUN_DIR ...]

RUN_DIR is a finished or checkpointed `gcrsl train --algo gcreinsl-rvs --run-dir` directory.
For each it prints one JSON object: the range of the standardised Q labels the model was
trained on (percentiles), v(s, g) on 10k dataset rows with their own table goals (in
distribution), and v(s, g) at each test pair, from its start cell's centre at rest to its goal
cell's centre (the stitching queries). Values are in label units (standardised log density).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from gcrsl.algos import build_algorithm
from gcrsl.collect import collected_dataset
from gcrsl.config import TrainConfig
from gcrsl.labels import LabelCache
from gcrsl.mazes import get_task
from gcrsl.train import CHECKPOINT, load_labels

PERCENTILES = (0, 1, 50, 99, 100)


def probe(run_dir: Path, rows: int = 10_000, seed: int = 0) -> dict:
    """The label range and v(s, g) in and out of distribution for one run directory."""
    config = TrainConfig.from_dict(json.loads((run_dir / "config.json").read_text()))
    if config.algo != "gcreinsl-rvs":
        raise SystemExit(f"{run_dir}: algo {config.algo!r}; this probe reads gcreinsl-rvs runs")
    path, data = collected_dataset(config.dataset, config.transitions, config.dataset_seed)
    labels = load_labels(config, data, path, LabelCache())
    algo = build_algorithm(config, data, labels)
    state = torch.load(run_dir / CHECKPOINT, map_location="cpu", weights_only=False)
    algo.load_training_state(state["algo"])
    algo.eval()

    pick = np.random.default_rng(seed).choice(len(data), size=rows, replace=False)
    goals = data.next_observations[labels.goal_rows[0, pick], :2]
    task = get_task(config.dataset)
    starts = np.array([[*task.cell_to_xy(p.start), 0.0, 0.0] for p in task.test_pairs])
    targets = np.array([task.cell_to_xy(p.goal) for p in task.test_pairs])
    with torch.no_grad():
        v_data = algo.predict_q(
            torch.as_tensor(data.observations[pick]), torch.as_tensor(goals)
        ).numpy()
        v_pairs = algo.predict_q(
            torch.as_tensor(starts, dtype=torch.float32),
            torch.as_tensor(targets, dtype=torch.float32),
        ).numpy()
    return {
        "run_dir": str(run_dir),
        "dataset": config.dataset,
        "step": state["step"],
        "label_percentiles": _percentiles(labels.labels[0]),
        "v_dataset_percentiles": _percentiles(v_data),
        "v_test_pairs": {
            p.label: round(float(v), 3) for p, v in zip(task.test_pairs, v_pairs, strict=True)
        },
    }


def _percentiles(values: np.ndarray) -> dict[str, float]:
    return {f"p{q}": round(float(np.percentile(values, q)), 3) for q in PERCENTILES}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", type=Path, nargs="+")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for run_dir in args.run_dirs:
        print(json.dumps(probe(run_dir.resolve())))


if __name__ == "__main__":
    main()
