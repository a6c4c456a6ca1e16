"""D4RL's antmaze-v2 protocol: the rows-reversed maps, the frame shift, the start and goal
noise of D4RL's maze_env.py, the evaluation task and score, and the collection."""

import numpy as np
import pytest

from gcrsl.collect import collect
from gcrsl.d4rl import (
    evaluation_goals,
    from_d4rl_xy,
    normalized_score,
    offset,
    sample_goals,
    sample_starts,
    to_d4rl_xy,
)
from gcrsl.datasets import load_dataset
from gcrsl.evaluate import initial_conditions
from gcrsl.mazes import (
    D4RL_MAZES,
    D4RL_TASKS,
    LARGE,
    MEDIUM,
    UMAZE,
    _layout,
    d4rl_layout,
    get_task,
)

GYMNASIUM_MAPS = {"umaze": UMAZE, "medium": MEDIUM, "large": LARGE}


def _d4rl_cell_centre(cell):
    """D4RL's frame: blocks at (col * 4 - torso_x, row * 4 - torso_y), torso at (1, 1)."""
    return np.array([(cell[1] - 1) * 4.0, (cell[0] - 1) * 4.0])


@pytest.mark.parametrize("maze", sorted(D4RL_MAZES))
def test_maps_are_d4rls_drawn_upside_down(maze):
    task = get_task("antmaze-v2-" + ("umaze" if maze == "umaze" else f"{maze}-play"))
    d4rl = np.array(d4rl_layout(maze))
    assert np.array_equal(np.array(_layout(GYMNASIUM_MAPS[maze])), d4rl)  # the same walls
    assert np.array_equal(np.array(task.layout), d4rl[::-1])
    h = len(d4rl)
    for r, c in zip(*np.nonzero(d4rl == 0), strict=True):  # every centre: a constant shift
        ours = task.cell_to_xy((h - 1 - r, c))
        np.testing.assert_allclose(from_d4rl_xy(task, _d4rl_cell_centre((r, c))), ours)
        np.testing.assert_allclose(to_d4rl_xy(task, ours), _d4rl_cell_centre((r, c)))


def test_offsets_and_evaluation_tasks():
    np.testing.assert_allclose(offset(get_task("antmaze-v2-umaze")), [-4.0, -4.0])
    np.testing.assert_allclose(offset(get_task("antmaze-v2-medium-play")), [-10.0, -10.0])
    np.testing.assert_allclose(offset(get_task("antmaze-v2-large-diverse")), [-18.0, -12.0])
    for name, task in D4RL_TASKS.items():
        (pair,) = task.test_pairs
        h = task.shape[0]
        d4rl_goal = D4RL_MAZES[name.split("-")[2]][0]
        assert pair.start == (h - 2, 1) and pair.goal == (h - 1 - d4rl_goal[0], d4rl_goal[1])
        assert task.success_radius == 0.5
        assert task.horizon == (700 if "umaze" in name else 1000)
        with pytest.raises(ValueError, match="no validation pairs"):
            task.pairs("validation")
    assert normalized_score(0.5) == 50.0


def test_collection_rules_per_dataset():
    free = lambda t: set(t.free_cells)  # noqa: E731
    umaze = get_task("antmaze-v2-umaze").regions[0]
    assert (umaze.starts, umaze.goals) == (((3, 1),), ((1, 1),))  # D4RL (1,1) -> (3,1)
    for name in ("antmaze-v2-umaze-diverse", "antmaze-v2-medium-diverse"):
        task = get_task(name)
        assert set(task.regions[0].starts) == set(task.regions[0].goals) == free(task)
    play = get_task("antmaze-v2-large-play")
    goals = set(play.regions[0].goals)
    assert len(goals) == 7 and (1, 9) in goals  # D4RL (7, 9), the evaluation goal
    assert set(play.regions[0].starts) == free(play) - goals


def test_goal_and_start_noise_follow_maze_env():
    rng = np.random.default_rng(0)
    task = get_task("antmaze-v2-medium-play")
    cell = np.array([(3, 4)])  # D4RL (4, 4): centre (12, 12), clear of the clip at 0
    goals = to_d4rl_xy(task, sample_goals(task, np.repeat(cell, 20_000, 0), rng))
    assert goals.min() >= 12 - 1 and goals.max() < 12 + 0.5  # centre - 1 + U[0,1) + U[0,.5)
    np.testing.assert_allclose(goals.mean(0), [12 - 1 + 0.5 + 0.25] * 2, atol=0.02)
    starts = to_d4rl_xy(task, sample_starts(task, np.repeat(cell, 20_000, 0), rng))
    assert starts.min() >= 12 - 0.5 and starts.max() < 12 + 0.5  # centre - 0.5 + U[0, 1)
    # umaze's goal cell is in column 1: x is clipped at D4RL's 0, three times in four
    umaze = get_task("antmaze-v2-umaze")
    g = to_d4rl_xy(umaze, evaluation_goals(umaze, 20_000, rng))
    assert g[:, 0].min() == 0.0 and abs((g[:, 0] == 0).mean() - 0.75) < 0.02
    assert g[:, 1].min() >= 7 and g[:, 1].max() < 8.5


def test_evaluation_starts_at_the_reset_cell_and_redraws_goals():
    task = get_task("antmaze-v2-large-play")
    starts, goals, pair = initial_conditions(task, 50, seed=3)
    centre = task.cell_to_xy(task.test_pairs[0].start)
    assert np.abs(starts - centre).max() <= 0.1 and np.all(pair == 0)
    assert len(np.unique(goals[:, 0])) == 50  # a new goal every episode (v2_resets)
    again = initial_conditions(task, 50, seed=3)
    assert all(np.array_equal(a, b) for a, b in zip((starts, goals, pair), again, strict=True))


def test_collection_is_seeded_and_relabelled_against_one_target(tmp_path):
    a = collect("antmaze-v2-umaze", 1500, seed=4, out=tmp_path / "a.parquet", progress=False)
    b = collect("antmaze-v2-umaze", 1500, seed=4, out=tmp_path / "b.parquet", progress=False)
    assert a.read_bytes() == b.read_bytes()
    data = load_dataset(a)
    assert len(data) >= 1500 and not data.terminals.any()
    assert np.all(data.episode_lengths <= 1000) and data.episode_lengths[0] == 1000
    target = np.array(data.metadata["parameters"]["evaluation_target"])
    reached = np.linalg.norm(data.next_observations[:, :2] - target, axis=1) <= 0.5
    assert np.array_equal(data.rewards > 0, reached)
    task = get_task("antmaze-v2-umaze")
    goal_cells = task.xy_to_cell(data.desired_goals)
    assert {tuple(c) for c in goal_cells} <= set(task.regions[0].goals)  # noise stays inside
