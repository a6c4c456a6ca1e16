"""GCReinSL for DT (paper section 4.4.1, algorithm 1, eq. 10-12).

Tokens per step: sg_t = concat(s_t, g_t), Q_t and a_t, each type with its own linear
embedding, in a causal transformer over the last K steps. Q_hat_t is read at the sg_t token
(expectile loss against the VAE's Q label, parameter m), a_t at the Q_t token (MSE), equal
weights. Per-step goals and labels come from the fixed label table. Inference (eq. 12): the
history plus sg_t gives Q_hat_t, which is written into the Q slot; a second pass gives a_t.

condition=return is Reinformer (Zhuang et al. 2024) on D4RL data: the same tokens and heads
with no goal (s_t, R_t, a_t), the expectile head fitted to the standardised return-to-go
(gcrsl.returns) instead of a Q label, and the predicted return written as it is.

Reads config: condition, context, embed_dim, n_blocks, n_heads, dropout, m, lr,
weight_decay (AdamW), warmup_steps, grad_clip, batch_size, label_transform, q_input,
q_condition (on Q_hat_t before it is written into the Q slot), augment_rate (with
`augment`, the label table's augmented columns are drawn at that rate).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gcrsl.algos.base import Algorithm, WindowHistory, WindowPolicy, input_normalizers
from gcrsl.batches import WindowBatch, WindowSampler
from gcrsl.config import TrainConfig
from gcrsl.datasets import Dataset
from gcrsl.labels.labelset import LabelSet, q_input_labels, transform_labels
from gcrsl.losses import expectile_loss, mse_loss
from gcrsl.nets import CausalTransformer, init_weights
from gcrsl.returns import training_returns

TOKENS_PER_STEP = 3  # sg, Q, a


class GCReinSLDT(Algorithm):
    def __init__(self, config: TrainConfig, data: Dataset, labels: LabelSet | None):
        super().__init__(config, data)
        self.on_return = config.condition == "return"
        if self.on_return:  # Reinformer: the targets are the returns-to-go
            pieces, returns, _, _ = training_returns(data)
            self.register_label_range(returns)
            targets = {"returns": returns}
        else:
            labels = q_input_labels(
                transform_labels(labels, config.label_transform), config.q_input
            )
            self.register_label_range(labels.labels)
            pieces, targets = data, {"labels": labels, "augment_rate": config.augment_rate}
        d, k = config.embed_dim, config.context
        self.obs_norm, self.goal_norm = input_normalizers(data)
        self.embed_sg = nn.Linear(data.obs_dim + (0 if self.on_return else 2), d)
        self.embed_q = nn.Linear(1, d)
        self.embed_action = nn.Linear(data.action_dim, d)
        self.transformer = CausalTransformer(
            d, config.n_blocks, config.n_heads, config.dropout, TOKENS_PER_STEP * k
        )
        self.q_head = nn.Linear(d, 1)
        self.action_head = nn.Linear(d, data.action_dim)
        init_weights(self)
        self.sampler = WindowSampler(
            pieces, config.batch_size, context=k, sampling=config.sampling, **targets
        )
        self.configure_optimizer(adamw=True)

    def forward_tokens(self, obs, goal, q, action, valid) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, K, .) inputs -> Q_hat (B, K) from the sg tokens, actions (B, K, A) from the Q
        tokens."""
        b, k, _ = obs.shape
        if self.on_return:
            sg = self.embed_sg(self.obs_norm(obs))
        else:
            sg = self.embed_sg(torch.cat([self.obs_norm(obs), self.goal_norm(goal)], dim=-1))
        tokens = torch.stack([sg, self.embed_q(q.unsqueeze(-1)), self.embed_action(action)], dim=2)
        out = self.transformer(
            tokens.reshape(b, TOKENS_PER_STEP * k, -1),
            valid.repeat_interleave(TOKENS_PER_STEP, dim=1),
        )
        q_hat = self.q_head(out[:, 0::TOKENS_PER_STEP]).squeeze(-1)
        actions = torch.tanh(self.action_head(out[:, 1::TOKENS_PER_STEP]))
        return q_hat, actions

    def loss(self, batch: WindowBatch) -> tuple[torch.Tensor, dict[str, float]]:
        # One pass serves both heads: causality keeps Q_hat_t from seeing Q_t and a_t.
        q_hat, actions = self.forward_tokens(
            batch.observations, batch.goals, batch.q, batch.actions, batch.valid
        )
        q_loss = expectile_loss(batch.q, q_hat, self.config.m, batch.valid)
        a_loss = mse_loss(batch.actions, actions, batch.valid)
        valid = batch.valid
        info = {
            "q/expectile_loss": float(q_loss.detach()),
            "q/pred_mean": float(q_hat.detach()[valid].mean()),
            "q/label_mean": float(batch.q[valid].mean()),
            "actor/mse": float(a_loss.detach()),
        }
        return q_loss + a_loss, info

    def sample(self, rng: np.random.Generator) -> WindowBatch:
        return self.sampler.sample(rng)

    def policy(self) -> GCReinSLDTPolicy:
        return GCReinSLDTPolicy(self)


class GCReinSLDTPolicy(WindowPolicy):
    """Eq. 12: predict Q_hat_t, write it into the Q slot, predict a_t."""

    def act(self, history: WindowHistory) -> torch.Tensor:
        h = history
        q_hat, _ = self.model.forward_tokens(h.obs, h.goal, h.q, h.action, h.valid)
        h.q[:, -1] = self.model.conditioned_q(q_hat[:, -1])
        _, actions = self.model.forward_tokens(h.obs, h.goal, h.q, h.action, h.valid)
        return actions[:, -1]
