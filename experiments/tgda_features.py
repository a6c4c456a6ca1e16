"""What TGDA's k-means groups on the ant: places (xy) or gaits (the full 29-number state)?

    python -m experiments.tgda_features --ant-policy W [--transitions 100000] [--seed 0]

Collects antmaze-umaze with the ant policy W (default: the shipped one), clusters the goal
rows with gcrsl.goals.cluster_labels on each feature set, at the dataset's TGDA cluster
count, and reports for each: the median over clusters of the xy spread of its states
(metres, the root mean square distance to the cluster's xy centroid) and of the number of
maze cells its states fall in. TGDA swaps a goal for a state reached from the goal's
cluster, which is a stitch only when a cluster is a place. Writes
experiments/results/tgda_features.json.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from gcrsl.collect import collect
from gcrsl.datasets import load_dataset
from gcrsl.files import atomic_write_json
from gcrsl.goals import TGDA_CLUSTERS, cluster_labels
from gcrsl.mazes import get_task

RESULT = Path(__file__).resolve().parent / "results" / "tgda_features.json"
DATASET = "antmaze-umaze"


def cluster_spread(xy: np.ndarray, cells: np.ndarray, labels: np.ndarray) -> dict:
    """Median over clusters of the xy spread (m) and of the cells (count) a cluster covers."""
    spread, covered = [], []
    for k in np.unique(labels):
        pts = xy[labels == k]
        spread.append(float(np.sqrt(np.square(pts - pts.mean(axis=0)).sum(axis=1).mean())))
        covered.append(len(np.unique(cells[labels == k])))
    return {
        "clusters": len(spread),
        "median_xy_spread_m": float(np.median(spread)),
        "median_cells_per_cluster": float(np.median(covered)),
        "max_cells_per_cluster": int(max(covered)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ant-policy", type=Path, help="weights (default: the shipped ones)")
    parser.add_argument("--transitions", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    task = get_task(DATASET)
    with tempfile.TemporaryDirectory() as tmp:
        path = collect(DATASET, args.transitions, seed=args.seed, out=Path(tmp) / "d.parquet",
                       progress=False, ant_weights=args.ant_policy)  # fmt: skip
        data = load_dataset(path)
    xy = data.next_observations[:, :2]
    cells = task.cell_index(task.xy_to_cell(xy))
    k = TGDA_CLUSTERS[DATASET]
    result = {
        "dataset": DATASET,
        "transitions": len(data),
        "seed": args.seed,
        "ant_policy": str(args.ant_policy or "shipped"),
        "free_cells": len(task.free_cells),
        "tgda_clusters": k,
    }
    for features in ("state", "xy"):
        result[features] = cluster_spread(xy, cells, cluster_labels(data, k, features, args.seed))
        print(features, result[features], flush=True)
    atomic_write_json(RESULT, result)
    print(f"wrote {RESULT}")


if __name__ == "__main__":
    main()
