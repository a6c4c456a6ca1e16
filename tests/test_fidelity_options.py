"""The options the fidelity work compares: evaluation schedule and size, trajectory-first
sampling, the inference-time Q condition and the label transform."""

import numpy as np
import pytest
import torch

from gcrsl.algos.base import condition_q
from gcrsl.batches import TransitionSampler
from gcrsl.config import TrainConfig
from gcrsl.datasets import load_dataset
from gcrsl.goals import GoalSampler
from gcrsl.labels import LabelSet, transform_labels
from gcrsl.train import train


def _cfg(**kw) -> TrainConfig:
    return TrainConfig(algo="rvs", dataset="pointmaze-umaze", **kw).resolved()


def test_evaluation_schedules():
    assert _cfg(steps=1000, eval_every=250).evaluation_steps() == [250, 500, 750, 1000]
    assert _cfg(steps=1000, eval_every=300).evaluation_steps() == [300, 600, 900, 1000]
    log = _cfg(steps=18_000, eval_schedule="log").evaluation_steps()  # 10 evaluations
    assert log[0] == 100 and log[-1] == 18_000 and len(log) == 10
    ratios = np.diff(np.log(log))
    assert np.allclose(ratios, ratios[0], rtol=0.01)  # evenly spaced in log(updates)
    assert _cfg(steps=30, eval_every=10, eval_schedule="log").evaluation_steps() == [30]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"eval_schedule": "cosine"}, "eval_schedule='cosine' is not one of linear, log"),
        ({"sampling": "episode"}, "sampling='episode' is not one of row, trajectory"),
        ({"q_condition": "clip"}, "q_condition='clip' is not one of raw, clamp, max"),
        ({"label_transform": "exp"}, "label_transform='exp' is not one of log, density"),
        ({"final_eval_episodes": 0}, "final_eval_episodes must be an integer > 0, got 0"),
    ],
)
def test_bad_option_values(kwargs, message):
    with pytest.raises(ValueError) as err:
        TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-umaze", **kwargs)
    assert message in str(err.value)


def test_the_last_evaluation_uses_the_final_episode_count(data_dir, tmp_path):
    config = TrainConfig(
        algo="rvs",
        dataset="pointmaze-umaze",
        steps=20,
        eval_every=10,
        eval_episodes=2,
        final_eval_episodes=50,
        transitions=20_000,
        hidden_dim=32,
        batch_size=32,
        threads=1,
    )
    result = train(config, data_dir=data_dir, cache=tmp_path)
    assert [h["eval/episodes_per_pair"] for h in result.history] == [2, 50]
    # 50 episodes per pair: success fractions are multiples of 1/50 per pair
    per_pair = [v for k, v in result.metrics.items() if k.startswith("eval/success/")]
    assert all(abs(v * 50 - round(v * 50)) < 1e-9 for v in per_pair)


def test_trajectory_first_sampling_weighs_episodes_equally(small_datasets):
    data = load_dataset(small_datasets["pointmaze-medium"])
    goals = GoalSampler(data)
    counts = {}
    for sampling in ("row", "trajectory"):
        sampler = TransitionSampler(data, 64, goals=goals, sampling=sampling)
        rows = sampler.draw_rows(np.random.default_rng(0), 200_000)
        assert ((rows >= 0) & (rows < len(data))).all()
        counts[sampling] = np.bincount(data.row_episode[rows], minlength=len(data.episode_starts))
    lengths = data.episode_ends - data.episode_starts
    short = lengths < np.median(lengths)
    share = {k: v[short].sum() / v.sum() for k, v in counts.items()}
    assert share["trajectory"] == pytest.approx(short.mean(), abs=0.01)  # by episode count
    assert share["row"] == pytest.approx(lengths[short].sum() / lengths.sum(), abs=0.01)
    assert share["trajectory"] > share["row"] + 0.1


def test_q_condition_modes():
    q = torch.tensor([-3.0, 0.0, 5.0])
    low, high = torch.tensor(-1.0), torch.tensor(2.0)
    assert torch.equal(condition_q(q, "raw", low, high), q)
    assert condition_q(q, "clamp", low, high).tolist() == [-1.0, 0.0, 2.0]
    assert condition_q(q, "max", low, high).tolist() == [2.0, 2.0, 2.0]


def test_density_labels_are_bounded_and_keep_the_order():
    rng = np.random.default_rng(0)
    log_p = rng.normal(-2.0, 2.0, size=(1, 5000)).astype(np.float32)
    labels = LabelSet(np.zeros((1, 5000), dtype=np.int64), log_p, (log_p - log_p.mean()), {})
    assert transform_labels(labels, "log") is labels
    dens = transform_labels(labels, "density").labels
    assert dens.min() >= 0.0 and dens.max() == 1.0
    assert (dens == 1.0).mean() == pytest.approx(0.01, abs=0.002)  # the top 1 %
    order = np.argsort(log_p[0])
    assert (np.diff(dens[0][order]) >= 0).all()  # monotone in log p
