"""Decision Transformer (OCBC): a goal-conditioned causal transformer over the last K steps.

Tokens per step: sg_t = concat(s_t, g_t) and a_t, each with its own linear embedding; the
action a_t is read from the output at the sg_t token (it has seen sg_t but not a_t). This is
GCReinSL-DT without the Q token, so that the two differ only in the method. Every step of a
training window has the goal of the window's last row (gcrsl.goals); loss is the MSE on
every real (non-padding) step.

condition=return (Table 1's DT, on D4RL data): tokens R_t, s_t, a_t as in Chen et al., the
action read at s_t, R_t the standardised return-to-go (gcrsl.returns); no goal. At
inference R_0 is `target_return` (default: the largest in the data) and falls by r' = 1 a
step, the reward of every step before the goal (where the episode ends).

Reads config: context, embed_dim, n_blocks, n_heads, dropout, lr, weight_decay (AdamW),
warmup_steps, grad_clip, batch_size, augment, augment_rate, tgda_clusters, condition,
target_return.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gcrsl.algos.base import Algorithm, WindowHistory, WindowPolicy, input_normalizers
from gcrsl.batches import WindowBatch, WindowSampler
from gcrsl.config import TrainConfig
from gcrsl.datasets import Dataset
from gcrsl.goals import GoalSampler
from gcrsl.losses import mse_loss
from gcrsl.nets import CausalTransformer, init_weights
from gcrsl.returns import REWARD_BIAS, training_returns

TOKENS_PER_STEP = 2  # sg, a


class DecisionTransformer(Algorithm):
    def __init__(self, config: TrainConfig, data: Dataset):
        super().__init__(config, data)
        d, k = config.embed_dim, config.context
        self.obs_norm, self.goal_norm = input_normalizers(data)
        self.on_return = config.condition == "return"
        self.tokens_per_step = TOKENS_PER_STEP + self.on_return  # R, s, a
        self.embed_sg = nn.Linear(data.obs_dim + (0 if self.on_return else 2), d)
        self.embed_action = nn.Linear(data.action_dim, d)
        self.embed_return = nn.Linear(1, d) if self.on_return else None
        self.transformer = CausalTransformer(
            d, config.n_blocks, config.n_heads, config.dropout, self.tokens_per_step * k
        )
        self.action_head = nn.Linear(d, data.action_dim)
        init_weights(self)
        if self.on_return:
            pieces, returns, mean, std = training_returns(data)
            target = config.target_return
            self.register_buffer("return_mean", torch.tensor(mean))
            self.register_buffer("return_std", torch.tensor(std))
            self.register_buffer(  # in r' units: the largest return-to-go in the data
                "target_return", torch.tensor(float(target or returns.max() * std + mean))
            )
            self.sampler = WindowSampler(
                pieces, config.batch_size, returns=returns, context=k, sampling=config.sampling
            )
        else:
            goals = GoalSampler.for_run(config, data, dt_family=True)
            self.sampler = WindowSampler(
                data, config.batch_size, goals=goals, context=k, sampling=config.sampling
            )
        self.configure_optimizer(adamw=True)

    def predict_actions(self, obs, goal, action, valid, returns=None) -> torch.Tensor:
        """obs (B, K, D), goal (B, K, 2), action (B, K, A), valid (B, K), and with
        condition=return the standardised returns-to-go (B, K) -> actions (B, K, A)."""
        b, k, _ = obs.shape
        if self.on_return:
            s = self.embed_sg(self.obs_norm(obs))
            r = self.embed_return(returns.unsqueeze(-1))
            steps = [r, s, self.embed_action(action)]
        else:
            sg = self.embed_sg(torch.cat([self.obs_norm(obs), self.goal_norm(goal)], dim=-1))
            steps = [sg, self.embed_action(action)]
        n = self.tokens_per_step
        tokens = torch.stack(steps, dim=2).reshape(b, n * k, -1)
        out = self.transformer(tokens, valid.repeat_interleave(n, dim=1))
        return torch.tanh(self.action_head(out[:, n - 2 :: n]))  # at the s (or sg) token

    def actor_loss(self, batch: WindowBatch) -> tuple[torch.Tensor, dict[str, float]]:
        pred = self.predict_actions(
            batch.observations, batch.goals, batch.actions, batch.valid, batch.q
        )
        loss = mse_loss(batch.actions, pred, batch.valid)
        return loss, {"actor/mse": float(loss.detach())}

    def loss(self, batch: WindowBatch) -> tuple[torch.Tensor, dict[str, float]]:
        return self.actor_loss(batch)

    def sample(self, rng: np.random.Generator) -> WindowBatch:
        return self.sampler.sample(rng)

    def policy(self) -> DTPolicy:
        return DTPolicy(self)


class DTPolicy(WindowPolicy):
    """One forward pass per environment step: the action at the current sg (or s) token.
    Conditioned on the return, step t's is target_return - t (standardised), in the Q slot."""

    def reset(self, batch_size: int) -> None:
        super().reset(batch_size)
        self.steps_taken = 0

    def act(self, history: WindowHistory) -> torch.Tensor:
        h, m = history, self.model
        if m.on_return:
            target = m.target_return - REWARD_BIAS * self.steps_taken
            h.q[:, -1] = (target - m.return_mean) / m.return_std
            self.steps_taken += 1
        return m.predict_actions(h.obs, h.goal, h.action, h.valid, h.q)[:, -1]
