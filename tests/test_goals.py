import numpy as np
import pytest

from gcrsl.datasets import load_dataset
from gcrsl.goals import GoalSampler, cluster_labels, segment_goal_table, window_rows


@pytest.fixture(scope="module")
def data(small_datasets):
    return load_dataset(small_datasets["pointmaze-medium"])


def test_hindsight_goals_are_ahead_in_the_same_episode(data):
    sampler = GoalSampler(data)
    rng = np.random.default_rng(0)
    rows = rng.integers(len(data), size=20_000)
    goals = sampler.hindsight(rows, rng)
    assert np.all(goals >= rows)
    assert np.all(goals < data.row_episode_end[rows])
    # uniform over the remaining steps: the last row of an episode is reachable too
    last = data.episode_ends[:50] - 1
    assert np.array_equal(sampler.hindsight(last, rng), last)


def test_window_rows_pad_left_at_episode_start(data):
    start = int(data.episode_starts[3])
    rows, valid = window_rows(data, np.array([start + 1, start + 10]), context=5)
    assert valid[0].tolist() == [False, False, False, True, True]
    assert rows[0, 3:].tolist() == [start, start + 1]
    assert valid[1].all() and rows[1].tolist() == list(range(start + 6, start + 11))


def test_segment_table_goals_are_ahead_and_piecewise_constant(data):
    table = segment_goal_table(data, count=2, seed=0)
    assert table.shape == (2, len(data))
    rows = np.arange(len(data))
    for goals in table:
        assert np.all(goals >= rows) and np.all(goals < data.row_episode_end)
        # a row whose goal is itself ends its segment; the next row starts a new one
        ends = goals == rows
        assert np.all(ends[data.episode_ends - 1])
        changes = np.flatnonzero(np.diff(goals) != 0)
        assert np.all(ends[changes])
    assert not np.array_equal(table[0], table[1])
    assert np.array_equal(table, segment_goal_table(data, count=2, seed=0))


def test_sgda_swaps_in_goals_from_other_episodes(data):
    sampler = GoalSampler(data, augment="sgda", rate=1.0)
    rng = np.random.default_rng(1)
    rows = rng.integers(len(data), size=5000)
    goals = sampler.maybe_augment(sampler.hindsight(rows, rng), rng)
    assert np.all(data.row_episode[goals] != data.row_episode[rows])


def test_augmentation_rate_is_respected(data):
    sampler = GoalSampler(data, augment="sgda", rate=0.5)
    rng = np.random.default_rng(2)
    rows = rng.integers(len(data), size=20_000)
    original = sampler.hindsight(rows, rng)
    swapped = sampler.maybe_augment(original, rng) != original
    assert 0.47 < swapped.mean() < 0.53


def test_tgda_goal_follows_a_visit_to_the_original_goals_cluster(data):
    sampler = GoalSampler(data, augment="tgda", rate=1.0, clusters=40, seed=0)
    rng = np.random.default_rng(3)
    rows = rng.integers(len(data), size=3000)
    original = sampler.hindsight(rows, rng)
    new = sampler.maybe_augment(original, rng)
    # some row j' of the new goal's episode, at or before it, shares the original's cluster
    for g0, g1 in zip(original[:300], new[:300], strict=True):
        start = data.row_episode_start[g1]
        assert sampler.labels[g0] in sampler.labels[start : g1 + 1]
    assert np.mean(data.row_episode[new] != data.row_episode[rows]) > 0.5  # it stitches


def test_cluster_labels_are_seeded(data):
    a = cluster_labels(data, 20, "xy", seed=0)
    b = cluster_labels(data, 20, "xy", seed=0)
    assert np.array_equal(a, b) and a.max() == 19


def test_bad_augmentation_arguments(data):
    with pytest.raises(ValueError, match="unknown augmentation 'mix'"):
        GoalSampler(data, augment="mix")
    with pytest.raises(ValueError, match=r"rate must be in \[0, 1\], got 1.5"):
        GoalSampler(data, augment="sgda", rate=1.5)


def test_augmented_segment_table_keeps_one_goal_per_segment(small_datasets):
    from gcrsl.goals import augmented_segment_table

    data = load_dataset(small_datasets["pointmaze-medium"])
    table = segment_goal_table(data, 1, seed=0)[0]
    for augment in ("sgda", "tgda"):
        aug = augmented_segment_table(data, table, augment, 10, "state", seed=0)
        # wherever the hindsight goal stays the same inside an episode, so does the new one
        same = (table[1:] == table[:-1]) & (data.row_episode[1:] == data.row_episode[:-1])
        assert (aug[1:][same] == aug[:-1][same]).all()
        assert (aug != table).mean() > 0.9
    sgda = augmented_segment_table(data, table, "sgda", None, "state", seed=0)
    assert (data.row_episode[sgda] != data.row_episode).all()


def test_label_columns_follow_the_augmentation_rate():
    from types import SimpleNamespace

    from gcrsl.batches import TransitionSampler

    labels = SimpleNamespace(hindsight_columns=2, augmented_columns=1)
    sampler = TransitionSampler.__new__(TransitionSampler)
    sampler.labels, sampler.augment_rate = labels, 0.5
    cols = sampler.label_columns(np.random.default_rng(0), 20_000)
    assert abs((cols == 2).mean() - 0.5) < 0.02
    assert abs((cols == 0).mean() - 0.25) < 0.02
    sampler.augment_rate = 0.0
    assert (sampler.label_columns(np.random.default_rng(0), 1000) < 2).all()


def test_tgda_clusters_places_on_the_ant_and_the_reference_features_on_the_point():
    from gcrsl.config import TrainConfig
    from gcrsl.goals import tgda_features

    assert tgda_features("pointmaze-medium", dt_family=False) == "state"
    assert tgda_features("pointmaze-medium", dt_family=True) == "xy"
    assert tgda_features("antmaze-medium", dt_family=False) == "xy"
    ant = TrainConfig(algo="gcreinsl-rvs", dataset="antmaze-umaze", augment="tgda").resolved()
    point = TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-umaze", augment="tgda").resolved()
    assert (ant.vae.tgda_features, point.vae.tgda_features) == ("xy", "state")
