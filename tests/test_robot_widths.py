"""Every consumer takes the observation and action widths from the data: an ant-wide dataset
(29-wide observations, 8-wide actions) loads, gets Q labels, and trains all four algorithms.

The data is synthetic (random walks in antmaze-umaze's free cells, random joint states):
it checks shapes and the file format, not behaviour, which needs the real ant data."""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from gcrsl.algos import build_algorithm
from gcrsl.config import TrainConfig
from gcrsl.datasets import (
    FORMAT_VERSION,
    METADATA_KEY,
    DatasetError,
    dataset_table,
    load_dataset,
    write_dataset,
)
from gcrsl.labels import LabelCache, VAEConfig, dataset_fingerprint
from gcrsl.mazes import get_task

SIZES = {"hidden_dim": 32, "embed_dim": 16, "batch_size": 32}
TINY_VAE = VAEConfig(width=16, steps=20, samples=4)


def ant_shaped_table(name: str = "antmaze-umaze", episodes: int = 30, length: int = 40, **meta):
    task = get_task(name)
    rng = np.random.default_rng(0)
    d, a = task.obs_dim, task.action_dim
    free = np.asarray(task.free_cells)
    obs, nxt, acts, goals, ids, steps = [], [], [], [], [], []
    for e in range(episodes):
        start = task.cell_to_xy(free[rng.integers(len(free))])
        xy = start + np.cumsum(rng.normal(scale=0.1, size=(length + 1, 2)), axis=0)
        rest = rng.normal(size=(length + 1, d - 2))
        states = np.concatenate([xy, rest], axis=1)
        obs.append(states[:-1])
        nxt.append(states[1:])
        acts.append(rng.uniform(-1, 1, size=(length, a)))
        goals.append(np.repeat(xy[-1:], length, axis=0))
        ids.append(np.full(length, e))
        steps.append(np.arange(length))
    n = episodes * length
    metadata = {
        "format_version": FORMAT_VERSION,
        "dataset": name,
        "generator_version": 0,
        "seed": 0,
        "transitions": n,
        "parameters": {"synthetic": True},
        **meta,
    }
    return dataset_table(
        np.concatenate(ids),
        np.concatenate(steps),
        np.concatenate(obs),
        np.concatenate(acts),
        np.concatenate(nxt),
        np.concatenate(goals),
        np.zeros(n, dtype=bool),
        np.zeros(n, dtype=np.int64),
        metadata,
    )


@pytest.fixture(scope="module")
def ant_data(tmp_path_factory):
    path = write_dataset(ant_shaped_table(), tmp_path_factory.mktemp("ant") / "ant.parquet")
    data = load_dataset(path)
    return path, data


def test_an_ant_dataset_loads_with_its_own_widths(ant_data):
    _, data = ant_data
    assert (data.obs_dim, data.action_dim) == (29, 8)
    assert data.observations.shape == (1200, 29) and data.actions.shape == (1200, 8)
    np.testing.assert_array_equal(data.achieved_goals, data.observations[:, :2])


def test_widths_that_do_not_match_the_robot_are_refused(tmp_path):
    # a point dataset with ant-wide rows: the loader names the column and both widths
    table = ant_shaped_table()
    meta = json.loads(table.schema.metadata[METADATA_KEY])
    wrong = table.replace_schema_metadata(
        {METADATA_KEY: json.dumps({**meta, "dataset": "pointmaze-umaze"}).encode()}
    )
    pq.write_table(wrong, tmp_path / "wrong.parquet")
    with pytest.raises(DatasetError, match=r"'observation'.*\[29\].*\[4\] for pointmaze-umaze"):
        load_dataset(tmp_path / "wrong.parquet")
    # a format-1 file can only hold point data
    old = table.replace_schema_metadata(
        {METADATA_KEY: json.dumps({**meta, "format_version": 1}).encode()}
    )
    pq.write_table(old, tmp_path / "old.parquet")
    with pytest.raises(DatasetError, match="format_version 1 holds point data"):
        load_dataset(tmp_path / "old.parquet")
    future = table.replace_schema_metadata(
        {METADATA_KEY: json.dumps({**meta, "format_version": 99}).encode()}
    )
    pq.write_table(future, tmp_path / "future.parquet")
    with pytest.raises(DatasetError, match="format_version 99, this gcrsl reads 1, 2"):
        load_dataset(tmp_path / "future.parquet")


def test_a_format_1_point_file_still_loads(small_datasets, tmp_path):
    """Files written before the widths followed the robot are version-2 point files."""
    table = pq.read_table(small_datasets["pointmaze-umaze"])
    meta = json.loads(table.schema.metadata[METADATA_KEY])
    assert meta["format_version"] == FORMAT_VERSION == 2
    old = table.replace_schema_metadata(
        {METADATA_KEY: json.dumps({**meta, "format_version": 1}).encode()}
    )
    pq.write_table(old, tmp_path / "v1.parquet")
    data = load_dataset(tmp_path / "v1.parquet")
    assert (data.obs_dim, data.action_dim) == (4, 2)
    assert isinstance(old.schema.field("observation").type, pa.FixedSizeListType)


@pytest.mark.parametrize("algo", ["rvs", "dt", "gcreinsl-rvs", "gcreinsl-dt"])
def test_every_algorithm_trains_and_acts_at_the_ant_widths(ant_data, tmp_path, algo):
    path, data = ant_data
    context = {"context": 4} if algo.endswith("dt") else {}
    config = TrainConfig(
        algo=algo, dataset="antmaze-umaze", vae=TINY_VAE, augment="tgda", **SIZES, **context
    ).resolved()
    labels = None
    if config.uses_labels:
        labels = LabelCache(tmp_path).get(data, dataset_fingerprint(path), config.vae, seed=0)
        assert labels.goal_rows.shape == (2, len(data))  # a hindsight and a TGDA column
    torch.manual_seed(0)
    model = build_algorithm(config, data, labels)
    info = model.update(model.sample(np.random.default_rng(0)))
    assert np.isfinite(info["train/loss"])
    policy = model.policy()
    obs = data.observations[:5].copy()
    goals = data.next_achieved_goals[-5:].copy()
    with model.evaluating():
        actions = policy(obs, goals)
        actions = policy(obs, goals)  # a second step: the DT history rolls at width 29
    assert actions.shape == (5, 8) and np.all(np.abs(actions) <= 1)


def test_training_on_antmaze_needs_its_data_or_the_ant_policy(tmp_path, monkeypatch):
    """Checked before compute: without a dataset file, antmaze data must be collectable,
    which needs the ant policy's weights."""
    import gcrsl.collect
    from gcrsl.collect import check_dataset_available
    from gcrsl.datasets import default_dataset_path

    monkeypatch.setattr(gcrsl.collect, "SHIPPED_WEIGHTS", tmp_path / "none.pt")
    config = TrainConfig(algo="rvs", dataset="antmaze-umaze", transitions=1200)
    with pytest.raises(ValueError, match="cannot collect 'antmaze-umaze': no ant policy weights"):
        check_dataset_available(config, tmp_path)
    path = default_dataset_path("antmaze-umaze", 0, 1200, tmp_path)
    write_dataset(ant_shaped_table(), path)
    check_dataset_available(config, tmp_path)  # a user's own file: no weights needed
    check_dataset_available(TrainConfig(algo="rvs", dataset="pointmaze-umaze"), tmp_path)
