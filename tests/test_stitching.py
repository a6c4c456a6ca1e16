"""Every test pair needs stitching: no collected episode joins a pair's start and goal cells.

Runs on full-size (10^6-transition) datasets, the ones the benchmark uses.
"""

import numpy as np
import pytest

from gcrsl.collect import collect
from gcrsl.datasets import COLLECTABLE, load_dataset
from gcrsl.mazes import get_task


@pytest.fixture(scope="module")
def full_datasets(data_dir):
    return {
        name: load_dataset(
            collect(name, seed=0, out=data_dir / f"{name}-full.parquet", progress=False)
        )
        for name in COLLECTABLE
    }


@pytest.mark.slow
@pytest.mark.parametrize("name", COLLECTABLE)
def test_no_episode_joins_a_test_pair(full_datasets, name):
    data = full_datasets[name]
    task = get_task(name)
    assert len(data) >= 1_000_000
    h, w = task.shape
    start_cell = task.cell_index(task.xy_to_cell(data.observations[data.episode_starts, :2]))
    # every cell an episode touches, before or after any of its steps
    visited = np.zeros((len(data.episode_starts), h * w), dtype=bool)
    for xy in (data.observations[:, :2], data.next_observations[:, :2]):
        cells = task.cell_index(task.xy_to_cell(xy))
        visited[data.row_episode, cells] = True
    for pair in task.test_pairs:
        s = pair.start[0] * w + pair.start[1]
        g = pair.goal[0] * w + pair.goal[1]
        joined = (start_cell == s) & visited[:, g]
        assert not joined.any(), f"{name}: {joined.sum()} episodes join {pair.label}"
        # and the pair's cells are in the data at all (it is a stitching task, not an unseen one)
        assert visited[:, s].any() and visited[:, g].any()
