"""Every test and validation pair needs stitching: no collected episode joins a pair's start
and goal cells.

Pointmaze: on full-size (10^6-transition) datasets, the ones the benchmark uses. Antmaze: on
short collections with the shipped ant policy (an ant step costs about 100x a point step);
the property comes from the regions, which a short collection samples like a long one.
"""

import numpy as np
import pytest

from gcrsl.collect import collect
from gcrsl.datasets import COLLECTABLE, load_dataset
from gcrsl.mazes import STITCHING_TASKS, get_task

ANTMAZES = [name for name, task in STITCHING_TASKS.items() if task.robot == "ant"]
ANT_TRANSITIONS = 2_000  # 5-30 complete episodes per antmaze (a few seconds each)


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
    assert len(data) >= 1_000_000
    assert_no_episode_joins_a_test_pair(data, name, require_coverage=True)


@pytest.fixture(scope="module")
def short_antmazes(data_dir):
    return {
        name: load_dataset(
            collect(
                name, ANT_TRANSITIONS, seed=0, out=data_dir / f"{name}-ant.parquet", progress=False
            )
        )
        for name in ANTMAZES
    }


@pytest.mark.parametrize("name", ANTMAZES)
def test_no_ant_episode_joins_a_test_pair(short_antmazes, name):
    """The shipped ant policy's episodes, like the point's, never join a test pair; too few
    episodes to visit every pair's cells, so coverage is not asked of them."""
    data = short_antmazes[name]
    assert len(data) >= ANT_TRANSITIONS and len(data.episode_starts) >= 5
    assert_no_episode_joins_a_test_pair(data, name, require_coverage=False)


def assert_no_episode_joins_a_test_pair(data, name: str, require_coverage: bool) -> None:
    task = get_task(name)
    h, w = task.shape
    start_cell = task.cell_index(task.xy_to_cell(data.observations[data.episode_starts, :2]))
    # every cell an episode touches, before or after any of its steps
    visited = np.zeros((len(data.episode_starts), h * w), dtype=bool)
    for xy in (data.observations[:, :2], data.next_observations[:, :2]):
        cells = task.cell_index(task.xy_to_cell(xy))
        visited[data.row_episode, cells] = True
    obs_cell = task.cell_index(task.xy_to_cell(data.observations[:, :2]))
    next_cell = task.cell_index(task.xy_to_cell(data.next_observations[:, :2]))
    # a positive control: episode 0's own first and last cells are joined by episode 0
    control = (int(obs_cell[0]), int(next_cell[data.episode_ends[0] - 1]))
    for s, g, label in [*((p.start[0] * w + p.start[1], p.goal[0] * w + p.goal[1], p.label)
                          for p in task.test_pairs + task.validation_pairs),
                      (*control, "control")]:  # fmt: skip
        joined = (start_cell == s) & visited[:, g]
        if label == "control":
            assert joined[0] and _passes_through(data, obs_cell, next_cell, s, g)[0]
            continue
        assert not joined.any(), f"{name}: {joined.sum()} episodes join {label}"
        # nor passes through the start cell anywhere and reaches the goal cell later on
        through = _passes_through(data, obs_cell, next_cell, s, g)
        assert not through.any(), (
            f"{name}: {through.sum()} episodes pass through {label}'s start and reach "
            "its goal later"
        )
        if require_coverage:  # the pair's cells are in the data (a stitching task, not unseen)
            assert visited[:, s].any() and visited[:, g].any()


def _passes_through(data, obs_cell, next_cell, s: int, g: int) -> np.ndarray:
    """(E,) bool: the episode is in cell s at some step and in cell g at that step or later."""
    episodes = len(data.episode_starts)
    first_in_start = np.full(episodes, np.iinfo(np.int64).max)
    rows = np.flatnonzero(obs_cell == s)
    np.minimum.at(first_in_start, data.row_episode[rows], data.steps[rows].astype(np.int64))
    last_in_goal = np.full(episodes, -1)
    rows = np.flatnonzero(next_cell == g)
    np.maximum.at(last_in_goal, data.row_episode[rows], data.steps[rows].astype(np.int64))
    return first_in_start <= last_in_goal
