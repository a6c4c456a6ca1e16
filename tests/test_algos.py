"""Unit checks of the four algorithms on a small dataset with small networks."""

import numpy as np
import pytest
import torch

from gcrsl.algos import build_algorithm
from gcrsl.config import TrainConfig
from gcrsl.datasets import load_dataset
from gcrsl.labels import LabelCache, VAEConfig, dataset_fingerprint

SIZES = {"hidden_dim": 64, "embed_dim": 32, "batch_size": 64}
TINY_VAE = VAEConfig(width=16, steps=30, samples=4)


@pytest.fixture(scope="module")
def setup(small_datasets, tmp_path_factory):
    path = small_datasets["pointmaze-umaze"]
    data = load_dataset(path)
    labels = LabelCache(tmp_path_factory.mktemp("labels")).get(
        data, dataset_fingerprint(path), TINY_VAE, seed=0
    )
    return data, labels


def make(setup, algo, **kw):
    data, labels = setup
    config = TrainConfig(algo=algo, dataset="pointmaze-umaze", vae=TINY_VAE, **SIZES, **kw)
    torch.manual_seed(0)
    return build_algorithm(config.resolved(), data, labels)


@pytest.mark.parametrize("algo", ["rvs", "dt", "gcreinsl-rvs", "gcreinsl-dt"])
def test_losses_fall_when_fitting_one_batch(setup, algo):
    model = make(setup, algo, lr=1e-3, warmup_steps=0)
    batch = model.sample(np.random.default_rng(0))
    first = model.update(batch)["train/loss"]
    for _ in range(60):
        last = model.update(batch)["train/loss"]
    assert last < 0.7 * first


@pytest.mark.parametrize("algo", ["rvs", "dt", "gcreinsl-rvs", "gcreinsl-dt"])
def test_policy_gives_bounded_actions_for_a_batch(setup, algo):
    model = make(setup, algo)
    policy = model.policy()
    if hasattr(policy, "reset"):
        policy.reset(7)
    obs = np.random.default_rng(0).normal(size=(7, 4)).astype(np.float32)
    goals = np.random.default_rng(1).normal(size=(7, 2)).astype(np.float32)
    with model.evaluating():
        for _ in range(12):  # longer than the context: the history rolls
            actions = policy(obs, goals)
    assert actions.shape == (7, 2) and np.all(np.abs(actions) <= 1)


def test_gcreinsl_rvs_actor_is_conditioned_on_q(setup):
    model = make(setup, "gcreinsl-rvs")
    obs, goal = torch.randn(5, 4), torch.randn(5, 2)
    with model.evaluating():
        low = model.act_given_q(obs, goal, torch.full((5,), -2.0))
        high = model.act_given_q(obs, goal, torch.full((5,), 2.0))
        assert not torch.allclose(low, high)
        # the policy plugs in v(s, g)
        expected = model.act_given_q(obs, goal, model.predict_q(obs, goal))
        # (.float(): under bf16 autocast the actor's output is bf16; the policy hands out fp32)
        np.testing.assert_allclose(
            model.policy()(obs.numpy(), goal.numpy()), expected.float().numpy()
        )


def test_gcreinsl_dt_is_causal_and_reads_q_at_the_right_tokens(setup):
    model = make(setup, "gcreinsl-dt", context=4)
    b, k = 3, 4
    obs, goal = torch.randn(b, k, 4), torch.randn(b, k, 2)
    q, act = torch.randn(b, k), torch.randn(b, k, 2)
    valid = torch.ones(b, k, dtype=torch.bool)
    with model.evaluating():
        q_hat, a_hat = model.forward_tokens(obs, goal, q, act, valid)
        q2, act2 = q.clone(), act.clone()
        q2[:, -1] += 5.0  # the last step's Q slot ...
        act2[:, -1] += 1.0  # ... and action slot
        q_hat2, a_hat2 = model.forward_tokens(obs, goal, q2, act2, valid)
    # Q_hat_t comes from sg_t: it cannot see Q_t or a_t
    torch.testing.assert_close(q_hat2, q_hat)
    # a_t comes from the Q_t token: it sees Q_t (but not a_t)
    assert not torch.allclose(a_hat2[:, -1], a_hat[:, -1])
    torch.testing.assert_close(a_hat2[:, :-1], a_hat[:, :-1])


def test_left_padding_does_not_leak(setup):
    model = make(setup, "dt", context=4)
    obs, goal, act = torch.randn(2, 4, 4), torch.randn(2, 4, 2), torch.randn(2, 4, 2)
    valid = torch.tensor([[False, False, True, True]] * 2)
    with model.evaluating():
        a = model.predict_actions(obs, goal, act, valid)
        obs2 = obs.clone()
        obs2[:, :2] = 99.0  # change only the padding
        b = model.predict_actions(obs2, goal, act, valid)
    torch.testing.assert_close(a[:, 2:], b[:, 2:])


def test_gcreinsl_dt_policy_writes_predicted_q_into_the_history(setup):
    model = make(setup, "gcreinsl-dt", context=3)
    policy = model.policy()
    policy.reset(2)
    obs = np.zeros((2, 4), np.float32)
    goals = np.ones((2, 2), np.float32)
    with model.evaluating():
        policy(obs, goals)
        h = policy.history
        q_hat, _ = model.forward_tokens(h.obs, h.goal, h.q, h.action, h.valid)
    torch.testing.assert_close(h.q[:, -1], q_hat[:, -1].float())  # bf16 under bf16 autocast
    assert h.valid[:, -1].all() and not h.valid[:, 0].any()


def test_dropout_keeps_the_rate_and_the_mean():
    from gcrsl.nets import FastDropout

    drop = FastDropout(0.1).train()
    x = torch.ones(1_000_000)
    y = drop(x)
    assert abs((y == 0).float().mean().item() - 0.1) < 2e-3
    assert abs(y.mean().item() - 1.0) < 5e-3
    assert torch.equal(drop.eval()(x), x)
