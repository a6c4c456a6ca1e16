"""Soft actor-critic (Haarnoja et al. 2018, learned entropy coefficient) for the ant walker
of gcrsl.ant.training: torch only, no stable-baselines3.

stable-baselines3's SAC as the walker used it (the same losses, order of updates,
initialisation and defaults), with fewer CPU operations per update: one batched network for
the twin critics (`TwinCritic`), fused Adam, a foreach lerp for the target update and a
preallocated replay buffer (about 5.5 ms against SB3's 8.5 ms per update on a 2-core machine,
docs/datasets.md). The actor is an AntPolicy (gcrsl.ant.policy), the shipped format.

Shapes: observations (n, obs_dim), actions (n, act_dim) in [-1, 1], rewards (n,) per step.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from gcrsl.ant.policy import ACTION_DIM, INPUT_DIM, AntPolicy
from gcrsl.files import atomic_write


@dataclass(frozen=True)
class SACSettings:
    """What the updates need (SB3's SAC defaults where it has them)."""

    hidden: int = 256  # units in each of the actor's and critics' 2 hidden layers
    lr: float = 3e-4  # Adam, actor, critics and entropy coefficient
    batch_size: int = 256  # transitions per update
    buffer_size: int = 1_000_000  # replay transitions kept (the oldest are overwritten)
    gamma: float = 0.99  # discount per step
    tau: float = 0.005  # Polyak weight of the online critics in each target update


class TwinCritic(nn.Module):
    """Two Q networks [obs, action] -> hidden -> hidden -> 1 (ReLU) as stacked weights:
    (n, obs_dim) and (n, act_dim) -> (2, n), both critics' values. Each layer is
    initialised as nn.Linear initialises it (uniform in +-1/sqrt(fan_in))."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int) -> None:
        super().__init__()
        widths = [obs_dim + act_dim, hidden, hidden, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(widths):
            bound = 1.0 / math.sqrt(fan_in)
            weight = torch.empty(2, fan_in, fan_out).uniform_(-bound, bound)
            self.weights.append(nn.Parameter(weight))
            self.biases.append(nn.Parameter(torch.empty(2, 1, fan_out).uniform_(-bound, bound)))

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, actions], dim=-1).expand(2, -1, -1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b, x, w)
            if i < last:
                x = F.relu(x)
        return x.squeeze(-1)


class ReplayBuffer:
    """The last `size` transitions as preallocated float32 tensors, sampled uniformly.
    `terminated` is 1 only where the episode ended by failing (a timeout bootstraps)."""

    def __init__(self, size: int, obs_dim: int, act_dim: int) -> None:
        self.size, self.count, self.next = size, 0, 0
        self.data = {
            "obs": torch.zeros(size, obs_dim),
            "actions": torch.zeros(size, act_dim),
            "rewards": torch.zeros(size),
            "next_obs": torch.zeros(size, obs_dim),
            "terminated": torch.zeros(size),
        }

    def add(self, **batch: torch.Tensor) -> None:
        """Each value (k, ...) for k transitions; names as in `data`."""
        k = len(batch["rewards"])
        slots = (self.next + torch.arange(k)) % self.size
        for key, value in batch.items():
            self.data[key][slots] = value.to(torch.float32)
        self.next = (self.next + k) % self.size
        self.count = min(self.count + k, self.size)

    def drop_newest(self, k: int) -> None:
        """Forget the last `k` transitions added: the next `add` writes where they began.
        Once the buffer has wrapped, the slots they took keep them until overwritten, since
        the older transitions they replaced are gone."""
        if not 0 <= k <= self.count:
            raise ValueError(f"drop_newest({k}): the buffer holds {self.count} transitions")
        self.next = (self.next - k) % self.size
        if self.count < self.size:
            self.count -= k

    def sample(self, n: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        idx = torch.randint(0, self.count, (n,), generator=generator)
        return {key: value[idx] for key, value in self.data.items()}

    def state_dict(self) -> dict:
        """The filled part only (a buffer that has not wrapped is saved short)."""
        return {
            "size": self.size,
            "count": self.count,
            "next": self.next,
            "data": {key: value[: self.count].clone() for key, value in self.data.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        if state["size"] != self.size:
            raise ValueError(f"the saved buffer holds {state['size']} transitions, not {self.size}")
        self.count, self.next = state["count"], state["next"]
        for key, value in state["data"].items():
            self.data[key][: self.count] = value


class SAC:
    """The actor (AntPolicy), twin critics and their targets, the entropy coefficient and
    their optimisers. `act` samples training actions; `update` makes one gradient step of
    each and returns its (detached) losses."""

    def __init__(self, settings: SACSettings, seed: int) -> None:
        self.settings = settings
        self.generator = torch.Generator().manual_seed(seed)  # minibatches and action noise
        with torch.random.fork_rng():  # the initialisation, without reseeding the caller's
            torch.manual_seed(seed)
            self.actor = AntPolicy(hidden=settings.hidden).train()
            self.critic = TwinCritic(INPUT_DIM, ACTION_DIM, settings.hidden)
            self.critic_target = TwinCritic(INPUT_DIM, ACTION_DIM, settings.hidden)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = torch.zeros(1, requires_grad=True)  # entropy coefficient 1 at first
        self.target_entropy = -float(ACTION_DIM)
        adam = {"lr": settings.lr, "fused": True}
        self.actor_optim = torch.optim.Adam(self.actor.parameters(), **adam)
        self.critic_optim = torch.optim.Adam(self.critic.parameters(), **adam)
        self.alpha_optim = torch.optim.Adam([self.log_alpha], **adam)
        self.updates = 0

    def sample_actions(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(n, obs_dim) -> tanh-squashed Gaussian actions (n, act_dim) and their log
        densities (n,), with the change-of-variables term SB3 uses (1e-6 inside the log)."""
        mean, log_std = self.actor(obs)
        std = log_std.exp()
        noise = torch.randn(mean.shape, generator=self.generator)
        actions = torch.tanh(mean + std * noise)
        gaussian = -0.5 * noise.square() - log_std - 0.5 * math.log(2 * math.pi)
        log_prob = gaussian.sum(-1) - torch.log(1 - actions.square() + 1e-6).sum(-1)
        return actions, log_prob

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """Training actions (n, act_dim) for policy inputs (n, obs_dim): sampled."""
        return self.sample_actions(obs)[0]

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One update from a ReplayBuffer sample; SB3's order: entropy coefficient, critics
        (to the targets' soft values), actor (against the updated critics), targets."""
        s = self.settings
        actions_pi, log_prob = self.sample_actions(batch["obs"])
        alpha = self.log_alpha.detach().exp()  # this update's coefficient, before its step
        alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
        self.alpha_optim.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_optim.step()

        with torch.no_grad():
            next_actions, next_log_prob = self.sample_actions(batch["next_obs"])
            next_q = self.critic_target(batch["next_obs"], next_actions).min(0).values
            soft = next_q - alpha * next_log_prob
            target = batch["rewards"] + (1 - batch["terminated"]) * s.gamma * soft
        q = self.critic(batch["obs"], batch["actions"])
        critic_loss = 0.5 * (q - target).square().mean(1).sum()  # SB3: half the summed MSEs
        self.critic_optim.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optim.step()

        # the actor's gradient passes through the critics; their own weight gradients, which
        # SB3 computes here and then discards, are skipped
        self.critic.requires_grad_(False)
        q_pi = self.critic(batch["obs"], actions_pi).min(0).values
        actor_loss = (alpha * log_prob - q_pi).mean()
        self.actor_optim.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optim.step()
        self.critic.requires_grad_(True)

        with torch.no_grad():
            target_params = list(self.critic_target.parameters())
            torch._foreach_lerp_(target_params, list(self.critic.parameters()), s.tau)
        self.updates += 1
        return {
            "critic_loss": critic_loss.detach(),
            "actor_loss": actor_loss.detach(),
            "alpha": alpha,
        }

    def state_dict(self) -> dict:
        """Everything an update depends on, for a checkpoint."""
        return {
            "settings": self.settings.__dict__,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_optim": self.actor_optim.state_dict(),
            "critic_optim": self.critic_optim.state_dict(),
            "alpha_optim": self.alpha_optim.state_dict(),
            "generator": self.generator.get_state(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict, resume: bool = True) -> None:
        """A checkpoint's networks, entropy coefficient and Adam states (at this run's lr);
        with `resume`, also its random stream and update count (not for a new run from it)."""
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_optim.load_state_dict(state["actor_optim"])
        self.critic_optim.load_state_dict(state["critic_optim"])
        self.alpha_optim.load_state_dict(state["alpha_optim"])
        for optim in (self.actor_optim, self.critic_optim, self.alpha_optim):
            for group in optim.param_groups:  # this run's lr, not the checkpoint's
                group["lr"] = self.settings.lr
        if resume:
            self.generator.set_state(state["generator"])
            self.updates = state["updates"]


def save_checkpoint(state: dict, path: Path) -> None:
    """torch.save, atomically (a crash mid-write leaves the last checkpoint)."""
    atomic_write(path, lambda f: torch.save(state, f))


def load_checkpoint(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)
