import hashlib
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from gcrsl import collect as collect_mod
from gcrsl.collect import check_dataset_available, collect, collected_dataset, sample_episode_task
from gcrsl.config import TrainConfig
from gcrsl.control import ANT_LOOKAHEAD
from gcrsl.datasets import COLLECTABLE, default_dataset_path, load_dataset, task_schema
from gcrsl.mazes import SUCCESS_RADIUS, get_task


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    a = collect("pointmaze-umaze", 5000, seed=7, out=tmp_path / "a.parquet", progress=False)
    b = collect("pointmaze-umaze", 5000, seed=7, out=tmp_path / "b.parquet", progress=False)
    c = collect("pointmaze-umaze", 5000, seed=8, out=tmp_path / "c.parquet", progress=False)
    assert _digest(a) == _digest(b)
    assert _digest(a) != _digest(c)


@pytest.mark.parametrize("name", COLLECTABLE)
def test_collected_episodes_follow_the_protocol(small_datasets, name):
    data = load_dataset(small_datasets[name])
    task = get_task(name)
    assert data.name == name
    assert len(data) >= 20_000
    assert len(data) - data.episode_lengths[-1] < 20_000  # the last episode crossed the target
    assert pq.read_schema(small_datasets[name]).remove_metadata().equals(task_schema(name))
    # every episode ends on its first step within 0.45 m of its goal, and only there
    starts, ends = data.episode_starts, data.episode_ends
    assert data.terminals.sum() == len(starts)
    assert data.terminals[ends - 1].all()
    final = np.linalg.norm(
        data.next_observations[ends - 1, :2] - data.desired_goals[ends - 1], axis=1
    )
    assert np.all(final <= SUCCESS_RADIUS)
    before = np.linalg.norm(data.next_observations[:, :2] - data.desired_goals, axis=1)
    assert np.all(before[~data.terminals] > SUCCESS_RADIUS)
    # consecutive rows chain: next_observation is the following observation
    inner = np.setdiff1d(np.arange(len(data) - 1), ends - 1)
    np.testing.assert_array_equal(data.next_observations[inner], data.observations[inner + 1])
    # episode n uses region n mod R, starting and ending in that region's cells
    episode_region = data.regions[starts]
    assert np.array_equal(episode_region, np.arange(len(starts)) % len(task.regions))
    start_cells = task.xy_to_cell(data.observations[starts, :2])
    goal_cells = task.xy_to_cell(data.desired_goals[starts])
    for r, s, g in zip(episode_region, start_cells, goal_cells, strict=True):
        region = task.regions[r]
        assert tuple(s) in region.starts and tuple(g) in region.goals and tuple(s) != tuple(g)
    # actions are in range and noisy (not the noiseless PD output)
    assert np.abs(data.actions).max() <= 1.0
    assert data.actions.std() > 0.3


def test_collection_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="cannot collect 'antmaze-medium': no ant policy"):
        collect("antmaze-medium", 100, out=tmp_path / "x.parquet", ant_weights=tmp_path / "no.pt")
    with pytest.raises(ValueError, match="cannot collect 'pointmaze-huge'"):
        collect("pointmaze-huge", 100, out=tmp_path / "x.parquet")
    with pytest.raises(ValueError, match="transitions must be > 0, got 0"):
        collect("pointmaze-umaze", 0, out=tmp_path / "x.parquet")
    assert not list(tmp_path.iterdir())


def test_interrupted_collection_leaves_nothing(tmp_path, monkeypatch):
    def write_then_die(table, where, **kwargs):
        where.write(b"PAR1 half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(collect_mod.write_dataset.__globals__["pq"], "write_table", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        collect("pointmaze-umaze", 500, out=tmp_path / "d.parquet", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_ant_collection_is_byte_reproducible_at_the_ant_widths(tmp_path):
    """The ant path end to end with an untrained policy and short episodes: the episodes
    are cut short or fall (its sampled torques flail), never reaching their goals, so they
    end with terminal False."""
    import torch

    from gcrsl.ant.policy import AntPolicy

    torch.manual_seed(0)
    weights = AntPolicy().save(tmp_path / "w.pt")
    kw = {"progress": False, "ant_weights": weights, "ant_max_episode_steps": 40}
    a = collect("antmaze-umaze", 200, seed=1, out=tmp_path / "a.parquet", **kw)
    b = collect("antmaze-umaze", 200, seed=1, out=tmp_path / "b.parquet", **kw)
    assert _digest(a) == _digest(b)
    data = load_dataset(a)
    assert (data.obs_dim, data.action_dim) == (29, 8) and 200 <= len(data) < 240
    assert not data.terminals.any() and max(data.episode_lengths) == 40
    task = get_task("antmaze-umaze")
    starts = data.observations[data.episode_starts, :2]
    cells = [tuple(c) for c in task.xy_to_cell(starts)]
    regions = data.regions[data.episode_starts]
    assert all(c in task.regions[r].starts for c, r in zip(cells, regions, strict=True))
    controller = data.metadata["parameters"]["controller"]
    assert controller["ant_policy_sha256"] == _digest(weights)
    assert controller["max_episode_steps"] == 40
    assert controller["lookahead"] == ANT_LOOKAHEAD
    # another path rule is another dataset, and the record says which
    c = collect("antmaze-umaze", 200, seed=1, out=tmp_path / "c.parquet", ant_lookahead=3.0, **kw)
    assert _digest(c) != _digest(a)
    assert load_dataset(c).metadata["parameters"]["controller"]["lookahead"] == 3.0
    # at a default data path, another walker's file is refused before training on it
    config = TrainConfig(algo="rvs", dataset="antmaze-umaze", transitions=200, dataset_seed=1)
    default = default_dataset_path("antmaze-umaze", 1, 200, tmp_path / "data")
    default.parent.mkdir(parents=True)
    shutil.copy(a, default)
    stale = f"{default} was collected by another ant walker .* move it away"
    with pytest.raises(ValueError, match=stale):
        check_dataset_available(config, tmp_path / "data")
    with pytest.raises(ValueError, match=stale):
        collected_dataset("antmaze-umaze", 200, 1, tmp_path / "data")


def test_an_ant_episode_that_reaches_its_goal_ends_terminal(tmp_path, monkeypatch):
    """With goals on the starts, every episode ends at its first step, reached."""
    import torch

    import gcrsl.collect as collect_module
    from gcrsl.ant.policy import AntPolicy

    def goal_on_start(task, episode, rng):
        start, _ = sample_episode_task(task, episode, rng)
        return start, start

    monkeypatch.setattr(collect_module, "sample_episode_task", goal_on_start)
    torch.manual_seed(0)
    weights = AntPolicy().save(tmp_path / "w.pt")
    path = collect("antmaze-medium", 10, seed=0, out=tmp_path / "a.parquet", progress=False,
                   ant_weights=weights)  # fmt: skip
    data = load_dataset(path)
    assert data.terminals.all() and set(data.episode_lengths) == {1}
    with pytest.raises(ValueError, match="ant_max_episode_steps must be >= 1, got 0"):
        collect("antmaze-medium", 10, out=tmp_path / "b.parquet", ant_weights=weights,
                ant_max_episode_steps=0)  # fmt: skip
    bad = r"ant_lookahead must be >= 0 metres \(0: waypoints\), got -2.0"
    with pytest.raises(ValueError, match=bad):
        collect("antmaze-medium", 10, out=tmp_path / "b.parquet", ant_weights=weights,
                ant_lookahead=-2.0)  # fmt: skip
    assert not (tmp_path / "b.parquet").exists()
