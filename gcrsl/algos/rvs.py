"""RvS (OCBC): an MLP policy pi(s, g) -> a trained by MSE on hindsight goals.

Reads config: hidden_dim, hidden_layers, lr (Adam), grad_clip, batch_size, augment,
augment_rate, tgda_clusters. Goals are fresh hindsight goals each batch, optionally
augmented by SGDA or TGDA (gcrsl.goals).
"""

from __future__ import annotations

import numpy as np
import torch

from gcrsl.algos.base import Algorithm, input_normalizers, to_numpy
from gcrsl.batches import TransitionBatch, TransitionSampler
from gcrsl.config import TrainConfig
from gcrsl.datasets import Dataset
from gcrsl.goals import GoalSampler
from gcrsl.losses import mse_loss
from gcrsl.nets import mlp


class RvS(Algorithm):
    def __init__(self, config: TrainConfig, data: Dataset):
        super().__init__(config, data)
        self.obs_norm, self.goal_norm = input_normalizers(data)
        self.actor = mlp(data.obs_dim + 2, config.hidden_dim, config.hidden_layers, data.action_dim)
        goals = GoalSampler.for_run(config, data, dt_family=False)
        self.sampler = TransitionSampler(
            data, config.batch_size, goals=goals, sampling=config.sampling
        )
        self.configure_optimizer(adamw=False)

    def act_tensor(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """(B, D), (B, 2) -> actions (B, A) in [-1, 1]."""
        x = torch.cat([self.obs_norm(obs), self.goal_norm(goal)], dim=-1)
        return torch.tanh(self.actor(x))

    def actor_loss(self, batch: TransitionBatch) -> tuple[torch.Tensor, dict[str, float]]:
        pred = self.act_tensor(batch.observations, batch.goals)
        loss = mse_loss(batch.actions, pred)
        return loss, {"actor/mse": float(loss.detach())}

    def loss(self, batch: TransitionBatch) -> tuple[torch.Tensor, dict[str, float]]:
        return self.actor_loss(batch)

    def sample(self, rng: np.random.Generator) -> TransitionBatch:
        return self.sampler.sample(rng)

    def policy(self):
        def act(observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
            return to_numpy(self.act_tensor(self.as_tensor(observations), self.as_tensor(goals)))

        return act
