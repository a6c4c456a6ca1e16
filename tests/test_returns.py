"""Return conditioning for Table 1: Reinformer's returns-to-go on a known input, the config
keys and their bad values, and DT / Reinformer as configs of the DT-family code."""

import dataclasses

import numpy as np
import pytest
import torch

from gcrsl.algos import build_algorithm
from gcrsl.config import TrainConfig
from gcrsl.datasets import Dataset
from gcrsl.returns import returns_to_go, split_at_rewards, training_returns


def dataset(rewards, lengths, name="antmaze-v2-umaze") -> Dataset:
    n = sum(lengths)
    rng = np.random.default_rng(0)
    ids = np.repeat(np.arange(len(lengths)), lengths)
    steps = np.concatenate([np.arange(k) for k in lengths])
    obs = rng.normal(size=(n, 29)).astype(np.float32)
    return Dataset(
        name=name,
        observations=obs,
        actions=rng.uniform(-1, 1, size=(n, 8)).astype(np.float32),
        next_observations=obs + 0.01,
        desired_goals=np.zeros((n, 2), dtype=np.float32),
        terminals=np.zeros(n, dtype=bool),
        episode_ids=ids,
        steps=steps,
        regions=np.zeros(n, dtype=np.int64),
        rewards=np.asarray(rewards, dtype=np.float32),
    )


def test_returns_to_go_split_at_rewards_and_episode_ends():
    # episode 0: rows 0-5, reward at row 2; episode 1: rows 6-8, no reward
    data = dataset([0, 0, 1, 0, 0, 0, 0, 0, 0], [6, 3])
    pieces = split_at_rewards(data)
    assert list(pieces.episode_lengths) == [3, 3, 3]  # rows 0-2 | 3-5 | 6-8
    # r' = 100 r + 1: piece 0 sums 1 + 1 + 101 = 103 from row 0; the others count steps
    np.testing.assert_array_equal(returns_to_go(data), [103, 102, 101, 3, 2, 1, 3, 2, 1])
    _, standardised, mean, std = training_returns(data)
    np.testing.assert_allclose(standardised * std + mean, returns_to_go(data), rtol=1e-6)


def test_no_rewards_is_an_error():
    data = dataclasses.replace(dataset([0] * 4, [4]), rewards=None)
    with pytest.raises(ValueError, match="has no rewards"):
        returns_to_go(data)


@pytest.mark.parametrize(
    ("keys", "message"),
    [
        ({"algo": "rvs"}, "condition=return applies to dt and gcreinsl-dt, not rvs"),
        ({"dataset": "antmaze-umaze"}, "needs rewards: a D4RL antmaze-v2 dataset"),
        ({"augment": "tgda"}, "condition=return draws no goals"),
        ({"condition": "reward"}, "condition='reward' is not one of goal, return"),
        ({"algo": "gcreinsl-dt", "target_return": 50.0}, "target_return applies to dt"),
    ],
)
def test_bad_condition_keys(keys, message):
    raw = {"algo": "dt", "dataset": "antmaze-v2-umaze", "condition": "return", **keys}
    with pytest.raises(ValueError, match=message):
        TrainConfig.from_dict(raw)


def test_reinformer_and_dt_defaults():
    reinformer = TrainConfig("gcreinsl-dt", "antmaze-v2-medium-play", condition="return")
    cfg = reinformer.resolved()
    assert not cfg.uses_labels and cfg.vae is None  # targets are returns, not Q labels
    assert (cfg.m, cfg.q_condition, cfg.augment, cfg.context) == (0.99, "raw", "none", 3)
    gcreinsl = TrainConfig("gcreinsl-dt", "antmaze-v2-medium-play").resolved()
    assert gcreinsl.uses_labels and gcreinsl.m == 0.99 and gcreinsl.steps == 100_000
    assert TrainConfig("gcreinsl-dt", "antmaze-v2-umaze").resolved().m == 0.9  # table 2
    dt = TrainConfig("dt", "antmaze-v2-umaze", condition="return").resolved()
    assert (dt.m, dt.lr, dt.target_return) == (None, 1e-3, None)


@pytest.mark.parametrize("algo", ["dt", "gcreinsl-dt"])
def test_return_conditioned_models_train_and_act(algo):
    data = dataset(([0] * 9 + [1]) * 6, [20, 20, 20])
    cfg = TrainConfig(
        algo, "antmaze-v2-umaze", condition="return", context=3, batch_size=8
    ).resolved()
    torch.manual_seed(0)
    model = build_algorithm(cfg, data, None)
    batch = model.sample(np.random.default_rng(0))
    assert batch.q.shape == (8, 3) and not batch.goals.any()
    info = model.update(batch)
    assert np.isfinite(info["train/loss"])
    policy = model.policy()
    policy.reset(2)
    with model.evaluating():
        for _ in range(4):
            actions = policy(data.observations[:2], np.zeros((2, 2), dtype=np.float32))
    assert actions.shape == (2, 8) and np.all(np.abs(actions) <= 1)
    if algo == "dt":  # the target falls by one a step: 4 steps taken, the last at R_0 - 3
        m = model
        last = policy.history.q[:, -1] * m.return_std + m.return_mean
        np.testing.assert_allclose(last.numpy(), [float(m.target_return) - 3] * 2, rtol=1e-5)
        assert float(m.target_return) == pytest.approx(float(returns_to_go(data).max()))
