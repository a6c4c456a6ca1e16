import itertools

import numpy as np
import pytest

from gcrsl.mazes import STITCHING_TASKS, TASKS, get_task
from gcrsl.planner import next_cell_table, shortest_path, value_iteration
from gcrsl.sim import make_point_maze_env


@pytest.mark.parametrize("name", sorted(TASKS))
def test_cell_xy_round_trip(name):
    task = get_task(name)
    cells = np.array(task.free_cells)
    xy = task.cell_to_xy(cells)
    assert np.array_equal(task.xy_to_cell(xy), cells)
    # any point inside a cell maps back to it
    jitter = np.random.default_rng(0).uniform(-0.49, 0.49, size=xy.shape) * task.scale
    assert np.array_equal(task.xy_to_cell(xy + jitter), cells)


@pytest.mark.parametrize("name", ["pointmaze-umaze", "pointmaze-medium", "pointmaze-large"])
def test_cell_centres_match_gymnasium_robotics(name):
    task = get_task(name)
    env = make_point_maze_env(task)
    maze = env.maze
    for cell in task.free_cells:
        np.testing.assert_allclose(task.cell_to_xy(cell), maze.cell_rowcol_to_xy(np.array(cell)))
    env.close()


def test_known_centres_point_and_ant():
    # umaze is 5x5: cell (1, 1) sits one cell left of and above the centre.
    np.testing.assert_allclose(get_task("pointmaze-umaze").cell_to_xy((1, 1)), [-1.0, 1.0])
    np.testing.assert_allclose(get_task("antmaze-umaze").cell_to_xy((1, 1)), [-4.0, 4.0])
    np.testing.assert_allclose(get_task("pointmaze-large").cell_to_xy((7, 10)), [4.5, -3.0])


@pytest.mark.parametrize("name", sorted(STITCHING_TASKS))
def test_regions_and_pairs_are_free_cells(name):
    task = get_task(name)
    task.validate()
    assert task.regions and task.test_pairs
    counts = {
        "pointmaze-umaze": (4, 2),
        "pointmaze-medium": (5, 6),
        "pointmaze-large": (3, 7),
        "antmaze-umaze": (4, 2),
        "antmaze-medium": (8, 6),
        "antmaze-large": (2, 6),
    }
    assert (len(task.regions), len(task.test_pairs)) == counts[name]


@pytest.mark.parametrize("name", sorted(STITCHING_TASKS))
def test_no_region_holds_a_test_pair(name):
    task = get_task(name)
    for pair in task.test_pairs:
        for region in task.regions:
            assert not (pair.start in region.starts and pair.goal in region.goals), (pair, region)


def test_unknown_dataset_names_the_choices():
    with pytest.raises(ValueError, match=r"unknown dataset 'nope'.*pointmaze-medium"):
        get_task("nope")


def _bfs(task, start, goal):
    from collections import deque

    dist = {start: 0}
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for nb in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if task.is_free(nb) and nb not in dist:
                dist[nb] = dist[(r, c)] + 1
                queue.append(nb)
    return dist[goal]


@pytest.mark.parametrize("name", ["pointmaze-umaze", "pointmaze-medium", "pointmaze-large"])
def test_planner_paths_are_shortest(name):
    task = get_task(name)
    rng = np.random.default_rng(0)
    cells = task.free_cells
    for _ in range(40):
        a, b = (cells[i] for i in rng.integers(len(cells), size=2))
        path = shortest_path(task, a, b)
        assert path[0] == a and path[-1] == b
        assert len(path) - 1 == _bfs(task, a, b)
        for (r1, c1), (r2, c2) in itertools.pairwise(path):
            assert abs(r1 - r2) + abs(c1 - c2) == 1 and task.is_free((r2, c2))


def test_value_iteration_values_decay_with_distance():
    task = get_task("pointmaze-medium")
    values = value_iteration(task, (6, 1))
    assert values[6, 2] == pytest.approx(1.0)  # one move into the goal: reward 1
    assert values[6, 3] == pytest.approx(0.99)
    assert np.isneginf(values[0, 0])  # wall
    table = next_cell_table(task)
    assert table.shape == (64, 64)
