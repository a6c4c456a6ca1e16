"""gcrsl/ant/sac.py: the batched twin critics, the squashed Gaussian's density, that the updates
learn a one-step task, and that a checkpoint resumes the same updates."""

import math

import pytest
import torch
from torch import nn

from gcrsl.ant.policy import ACTION_DIM, INPUT_DIM
from gcrsl.ant.sac import (
    SAC,
    ReplayBuffer,
    SACSettings,
    TwinCritic,
    load_checkpoint,
    save_checkpoint,
)

SMALL = SACSettings(hidden=32, lr=1e-3, batch_size=64, buffer_size=512)


def test_the_twin_critic_is_two_mlps_over_obs_and_action():
    critic = TwinCritic(INPUT_DIM, ACTION_DIM, 16)
    obs, actions = torch.randn(5, INPUT_DIM), torch.rand(5, ACTION_DIM) * 2 - 1
    got = critic(obs, actions)
    assert got.shape == (2, 5)
    for k in range(2):
        layers = []
        for w, b in zip(critic.weights, critic.biases, strict=True):
            linear = nn.Linear(w.shape[1], w.shape[2])
            with torch.no_grad():
                linear.weight.copy_(w[k].T)
                linear.bias.copy_(b[k, 0])
            layers += [linear, nn.ReLU()]
        mlp = nn.Sequential(*layers[:-1])
        expected = mlp(torch.cat([obs, actions], 1)).squeeze(1)
        torch.testing.assert_close(got[k], expected)
    # nn.Linear's initialisation: uniform in +-1/sqrt(fan_in), weights and biases
    for w, b in zip(critic.weights, critic.biases, strict=True):
        bound = 1 / math.sqrt(w.shape[1])
        for p in (w, b):
            assert p.abs().max() <= bound and not torch.equal(p[0], p[1])  # two critics
        assert w.abs().max() > 0.9 * bound


def test_the_log_density_is_the_tanh_squashed_gaussians():
    sac = SAC(SMALL, seed=0)
    obs = torch.randn(256, INPUT_DIM)
    state = sac.generator.get_state()
    actions, log_prob = sac.sample_actions(obs)
    sac.generator.set_state(state)
    noise = torch.randn(256, ACTION_DIM, generator=sac.generator)
    mean, log_std = sac.actor(obs)
    u = mean + log_std.exp() * noise
    gaussian = torch.distributions.Normal(mean, log_std.exp()).log_prob(u).sum(1)
    expected = gaussian - torch.log(1 - torch.tanh(u) ** 2 + 1e-6).sum(1)
    torch.testing.assert_close(actions, torch.tanh(u))
    torch.testing.assert_close(log_prob, expected)


def one_step_batches(n: int, generator: torch.Generator) -> ReplayBuffer:
    """A buffer of one-step episodes: reward -|a - 0.5|^2 summed over the action."""
    buffer = ReplayBuffer(n, INPUT_DIM, ACTION_DIM)
    actions = torch.rand(n, ACTION_DIM, generator=generator) * 2 - 1
    buffer.add(
        obs=torch.randn(n, INPUT_DIM, generator=generator),
        actions=actions,
        rewards=-(actions - 0.5).square().sum(1),
        next_obs=torch.randn(n, INPUT_DIM, generator=generator),
        terminated=torch.ones(n),
    )
    return buffer


def test_the_updates_learn_the_best_action_of_a_one_step_task():
    torch.set_num_threads(1)
    sac = SAC(SMALL, seed=0)
    buffer = one_step_batches(512, torch.Generator().manual_seed(1))
    for _ in range(1500):
        info = sac.update(buffer.sample(SMALL.batch_size, sac.generator))
    mean, _ = sac.actor(torch.randn(64, INPUT_DIM))
    best = torch.tanh(mean).detach()
    # the entropy term keeps it a little off 0.5; a sign error would send it to -1 or 1
    assert (best - 0.5).abs().mean() < 0.15, best.mean(0)
    assert info["alpha"] < 1.0  # the coefficient fell from 1 toward the entropy target


def test_a_checkpoint_resumes_the_same_updates(tmp_path):
    buffer = one_step_batches(512, torch.Generator().manual_seed(1))
    a = SAC(SMALL, seed=3)
    for _ in range(5):
        a.update(buffer.sample(SMALL.batch_size, a.generator))
    save_checkpoint(a.state_dict(), tmp_path / "sac.pt")
    b = SAC(SMALL, seed=99)  # other weights and stream, all replaced by the checkpoint
    b.load_state_dict(load_checkpoint(tmp_path / "sac.pt"))
    for sac in (a, b):
        for _ in range(3):
            sac.update(buffer.sample(SMALL.batch_size, sac.generator))
    for net in ("actor", "critic", "critic_target"):
        for x, y in zip(getattr(a, net).parameters(), getattr(b, net).parameters(), strict=True):
            assert torch.equal(x, y), net
    assert torch.equal(a.log_alpha, b.log_alpha) and a.updates == b.updates == 8


def test_the_replay_buffer_overwrites_the_oldest_and_saves_what_it_holds():
    buffer = ReplayBuffer(5, 2, 1)

    def add(values):
        k = len(values)
        t = torch.tensor(values, dtype=torch.float32)
        buffer.add(obs=t[:, None].expand(k, 2), actions=t[:, None], rewards=t,
                   next_obs=t[:, None].expand(k, 2), terminated=torch.zeros(k))  # fmt: skip

    add([1, 2, 3])
    state = buffer.state_dict()
    assert state["count"] == 3 and len(state["data"]["rewards"]) == 3  # saved short
    add([4, 5, 6, 7])
    assert buffer.count == 5 and buffer.data["rewards"].tolist() == [6, 7, 3, 4, 5]
    again = ReplayBuffer(5, 2, 1)
    again.load_state_dict(buffer.state_dict())
    assert again.data["rewards"].tolist() == [6, 7, 3, 4, 5] and again.next == 2
    sample = again.sample(100, torch.Generator().manual_seed(0))
    assert set(sample["rewards"].tolist()) <= {3, 4, 5, 6, 7}
    # forgetting the newest: short, a wrapped buffer keeps their slots until overwritten
    short = ReplayBuffer(5, 2, 1)
    short.load_state_dict(state)
    short.drop_newest(2)
    assert short.count == 1 and short.next == 1
    again.drop_newest(3)
    assert again.count == 5 and again.next == 4
    buffer = again
    add([8, 9])
    assert buffer.data["rewards"].tolist() == [9, 7, 3, 4, 8]
    with pytest.raises(ValueError, match=r"drop_newest\(6\): the buffer holds 5"):
        buffer.drop_newest(6)


def test_three_updates_match_stable_baselines3s_from_the_same_weights_and_noise(monkeypatch):
    """The claim of gcrsl/ant/sac.py: SB3's SAC. Both start from the same weights, train on one
    batch (some transitions terminated, so the target critics' bootstrap counts) with the
    same noise, three updates each; the networks and the coefficient agree."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import numpy as np
    from gymnasium import spaces
    from stable_baselines3 import SAC as SB3SAC
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    class Idle(gym.Env):
        observation_space = spaces.Box(-np.inf, np.inf, (INPUT_DIM,), np.float32)
        action_space = spaces.Box(-1, 1, (ACTION_DIM,), np.float32)

    torch.set_num_threads(1)
    n = 64
    ours = SAC(SACSettings(hidden=32, batch_size=n), seed=0)
    sb3 = SB3SAC("MlpPolicy", Idle(), policy_kwargs={"net_arch": [32, 32]}, device="cpu",
                 seed=0, batch_size=n)  # fmt: skip
    actor = sb3.policy.actor
    hidden = [m for m in actor.latent_pi if isinstance(m, nn.Linear)]
    mine = [m for m in ours.actor.net if isinstance(m, nn.Linear)]
    with torch.no_grad():
        for dst, src in zip(hidden, mine[:2], strict=True):
            dst.weight.copy_(src.weight)
            dst.bias.copy_(src.bias)
        actor.mu.weight.copy_(mine[2].weight[:ACTION_DIM])
        actor.mu.bias.copy_(mine[2].bias[:ACTION_DIM])
        actor.log_std.weight.copy_(mine[2].weight[ACTION_DIM:])
        actor.log_std.bias.copy_(mine[2].bias[ACTION_DIM:])
        for theirs, twin in ((sb3.critic, ours.critic), (sb3.critic_target, ours.critic_target)):
            for k, q in enumerate(theirs.q_networks):
                layers = [m for m in q if isinstance(m, nn.Linear)]
                for j, layer in enumerate(layers):
                    layer.weight.copy_(twin.weights[j][k].T)
                    layer.bias.copy_(twin.biases[j][k, 0])
    gen = torch.Generator().manual_seed(5)
    batch = {
        "obs": torch.randn(n, INPUT_DIM, generator=gen),
        "actions": torch.rand(n, ACTION_DIM, generator=gen) * 2 - 1,
        "rewards": torch.randn(n, generator=gen),
        "next_obs": torch.randn(n, INPUT_DIM, generator=gen),
        "terminated": (torch.rand(n, generator=gen) < 0.3).float(),
    }
    # SB3 draws its Gaussian noise through Normal.rsample: give it our stream's copy
    noise = torch.Generator()
    noise.set_state(ours.generator.get_state())

    def rsample(self, sample_shape=()):
        return self.loc + torch.randn(self.loc.shape, generator=noise) * self.scale

    monkeypatch.setattr(torch.distributions.Normal, "rsample", rsample)
    samples = ReplayBufferSamples(
        batch["obs"], batch["actions"], batch["next_obs"],
        batch["terminated"][:, None], batch["rewards"][:, None],
    )  # fmt: skip
    monkeypatch.setattr(sb3.replay_buffer, "sample", lambda *args, **kwargs: samples)
    sb3.set_logger(configure(None, []))
    for _ in range(3):
        ours.update(batch)
        sb3.train(gradient_steps=1, batch_size=n)
    obs, actions = batch["obs"], batch["actions"]
    torch.testing.assert_close(ours.log_alpha, sb3.log_ent_coef)
    torch.testing.assert_close(ours.actor(obs)[0], actor.get_action_dist_params(obs)[0])
    critic = torch.cat(sb3.critic(obs, actions), 1).T
    target = torch.cat(sb3.critic_target(obs, actions), 1).T
    torch.testing.assert_close(ours.critic(obs, actions), critic)
    torch.testing.assert_close(ours.critic_target(obs, actions), target)
    # and the updates did move them: the check is not of untouched weights
    assert (ours.critic(obs, actions) - ours.critic_target(obs, actions)).abs().max() > 1e-3
