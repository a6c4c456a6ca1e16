"""GCReinSL for RvS (paper section 4.4.2, algorithm 2).

A value model v(s, g) -> Q_hat trained with the expectile loss (parameter m) on the VAE's Q
labels, and an actor pi(s, g, Q) -> a trained by MSE with the dataset's Q label as input;
the two losses have equal weight. Inference: a = pi(s, g, v(s, g)), with v(s, g) passed
through `q_condition` (raw, clamped to the label range, or the largest label).

Reads config: hidden_dim, hidden_layers (both networks), m, lr (Adam), grad_clip,
label_transform, q_input, q_condition,
batch_size, augment_rate. Goals and labels come from the fixed label table
(gcrsl.labels.LabelSet); with `augment`, its augmented columns are drawn at augment_rate.
"""

from __future__ import annotations

import numpy as np
import torch

from gcrsl.algos.base import Algorithm, input_normalizers, to_numpy
from gcrsl.batches import TransitionBatch, TransitionSampler
from gcrsl.config import TrainConfig
from gcrsl.datasets import Dataset
from gcrsl.labels.labelset import LabelSet, q_input_labels, transform_labels
from gcrsl.losses import expectile_loss, mse_loss
from gcrsl.nets import mlp


class GCReinSLRvS(Algorithm):
    def __init__(self, config: TrainConfig, data: Dataset, labels: LabelSet):
        super().__init__(config, data)
        labels = q_input_labels(transform_labels(labels, config.label_transform), config.q_input)
        self.register_label_range(labels.labels)
        self.obs_norm, self.goal_norm = input_normalizers(data)
        self.value = mlp(data.obs_dim + 2, config.hidden_dim, config.hidden_layers, 1)
        self.actor = mlp(
            data.obs_dim + 2 + 1, config.hidden_dim, config.hidden_layers, data.action_dim
        )
        self.sampler = TransitionSampler(
            data,
            config.batch_size,
            labels=labels,
            augment_rate=config.augment_rate,
            sampling=config.sampling,
        )
        self.configure_optimizer(adamw=False)

    def _state_goal(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.obs_norm(obs), self.goal_norm(goal)], dim=-1)

    def predict_q(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """v(s, g): (B, D), (B, 2) -> (B,) in label units."""
        return self.value(self._state_goal(obs, goal)).squeeze(-1)

    def act_given_q(self, obs: torch.Tensor, goal: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """pi(s, g, Q): -> (B, A) in [-1, 1]."""
        x = torch.cat([self._state_goal(obs, goal), q.unsqueeze(-1)], dim=-1)
        return torch.tanh(self.actor(x))

    def value_loss(self, batch: TransitionBatch) -> tuple[torch.Tensor, dict[str, float]]:
        pred = self.predict_q(batch.observations, batch.goals)
        loss = expectile_loss(batch.q, pred, self.config.m)
        return loss, {
            "q/expectile_loss": float(loss.detach()),
            "q/pred_mean": float(pred.detach().mean()),
            "q/label_mean": float(batch.q.mean()),
        }

    def actor_loss(self, batch: TransitionBatch) -> tuple[torch.Tensor, dict[str, float]]:
        pred = self.act_given_q(batch.observations, batch.goals, batch.q)
        loss = mse_loss(batch.actions, pred)
        return loss, {"actor/mse": float(loss.detach())}

    def loss(self, batch: TransitionBatch) -> tuple[torch.Tensor, dict[str, float]]:
        q_loss, q_info = self.value_loss(batch)
        a_loss, a_info = self.actor_loss(batch)
        return q_loss + a_loss, {**q_info, **a_info}

    def sample(self, rng: np.random.Generator) -> TransitionBatch:
        return self.sampler.sample(rng)

    def policy(self):
        def act(observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
            obs, goal = self.as_tensor(observations), self.as_tensor(goals)
            q = self.conditioned_q(self.predict_q(obs, goal))
            return to_numpy(self.act_given_q(obs, goal, q))

        return act
