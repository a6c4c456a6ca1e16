"""Decision Transformer (OCBC): a goal-conditioned causal transformer over the last K steps.

Tokens per step: sg_t = concat(s_t, g_t) and a_t, each with its own linear embedding; the
action a_t is read from the output at the sg_t token (it has seen sg_t but not a_t). This is
GCReinSL-DT without the Q token, so that the two differ only in the method. Every step of a
training window has the goal of the window's last row (gcrsl.goals); loss is the MSE on
every real (non-padding) step.

Reads config: context, embed_dim, n_blocks, n_heads, dropout, lr, weight_decay (AdamW),
warmup_steps, grad_clip, batch_size, augment, augment_rate, tgda_clusters.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gcrsl.algos.base import Algorithm, WindowHistory, WindowPolicy, input_normalizers
from gcrsl.batches import WindowBatch, WindowSampler
from gcrsl.config import TrainConfig
from gcrsl.datasets import Dataset
from gcrsl.goals import GoalSampler, tgda_features
from gcrsl.losses import mse_loss
from gcrsl.nets import CausalTransformer, init_weights

TOKENS_PER_STEP = 2  # sg, a


class DecisionTransformer(Algorithm):
    def __init__(self, config: TrainConfig, data: Dataset):
        super().__init__(config, data)
        d, k = config.embed_dim, config.context
        self.obs_norm, self.goal_norm = input_normalizers(data)
        self.embed_sg = nn.Linear(data.obs_dim + 2, d)
        self.embed_action = nn.Linear(data.action_dim, d)
        self.transformer = CausalTransformer(
            d, config.n_blocks, config.n_heads, config.dropout, TOKENS_PER_STEP * k
        )
        self.action_head = nn.Linear(d, data.action_dim)
        init_weights(self)
        goals = GoalSampler(
            data,
            config.augment,
            config.augment_rate,
            config.tgda_clusters,
            cluster_features=tgda_features(config.dataset, dt_family=True),
            seed=config.seed,
        )
        self.sampler = WindowSampler(
            data, config.batch_size, goals=goals, context=k, sampling=config.sampling
        )
        self.configure_optimizer(adamw=True)

    def predict_actions(self, obs, goal, action, valid) -> torch.Tensor:
        """obs (B, K, D), goal (B, K, 2), action (B, K, A), valid (B, K) -> (B, K, A)."""
        b, k, _ = obs.shape
        sg = self.embed_sg(torch.cat([self.obs_norm(obs), self.goal_norm(goal)], dim=-1))
        tokens = torch.stack([sg, self.embed_action(action)], dim=2).reshape(b, 2 * k, -1)
        out = self.transformer(tokens, valid.repeat_interleave(TOKENS_PER_STEP, dim=1))
        return torch.tanh(self.action_head(out[:, 0::TOKENS_PER_STEP]))

    def actor_loss(self, batch: WindowBatch) -> tuple[torch.Tensor, dict[str, float]]:
        pred = self.predict_actions(batch.observations, batch.goals, batch.actions, batch.valid)
        loss = mse_loss(batch.actions, pred, batch.valid)
        return loss, {"actor/mse": float(loss.detach())}

    def loss(self, batch: WindowBatch) -> tuple[torch.Tensor, dict[str, float]]:
        return self.actor_loss(batch)

    def sample(self, rng: np.random.Generator) -> WindowBatch:
        return self.sampler.sample(rng)

    def policy(self) -> DTPolicy:
        return DTPolicy(self)


class DTPolicy(WindowPolicy):
    """One forward pass per environment step: the action at the current sg token."""

    def act(self, history: WindowHistory) -> torch.Tensor:
        h = history
        return self.model.predict_actions(h.obs, h.goal, h.action, h.valid)[:, -1]
