"""The conditional VAE of future goals that the Q labels are estimated with, and its training.

By Theorem 3.1 of the paper, Q(s, a, g) is the density of g under the (discounted) future
state distribution given (s, a). We fit p(g | s, a) with a CVAE (encoder q(z | s, a, g),
decoder p(g | s, a, z), prior N(0, I); SPOT's sizes and loss). The decoder is Gaussian with
variance beta * d_g / (2 * d_z) in standardised goal units: the variance that SPOT's
mean-reduced loss (MSE + beta * KL) is the ELBO of. Inputs and densities are in metres
(gcrsl.labels.estimate turns the model into labels; docs/algorithms.md).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from gcrsl.compute import autocast, native_bf16, torch_dtype
from gcrsl.datasets import Dataset
from gcrsl.goals import future_rows
from gcrsl.labels.vae_config import VAEConfig
from gcrsl.nets import Normalizer, mlp

LOG_STD_MIN, LOG_STD_MAX = -4.0, 15.0  # SPOT's clamp of the encoder's log std
FUSED_ONE_HOT_ELEMENTS = 1 << 25  # bound on the fused bf16 decoder's one-hot block (64 MiB)


class ConditionalVAE(nn.Module):
    """q(z | s, a, g) and p(g | s, a, z). Inputs in metres; standardised inside. The
    condition (s, a) is C = D + A wide (6 for the point, 37 for the ant), the goal xy 2."""

    def __init__(self, config: VAEConfig, stats: dict[str, np.ndarray]):
        super().__init__()
        self.config = config
        w, dz, c = config.width, config.latent_dim, len(stats["cond_mean"])
        self.cond_norm = Normalizer(stats["cond_mean"], stats["cond_std"])
        self.goal_norm = Normalizer(stats["goal_mean"], stats["goal_std"])
        self.encoder = nn.Sequential(mlp(c + 2, w, 2, w), nn.ReLU())
        self.enc_mean = nn.Linear(w, dz)
        self.enc_log_std = nn.Linear(w, dz)
        # The decoder's first layer is split so that its (s, a) part is computed once per
        # label rather than once per importance sample.
        self.dec_cond = nn.Linear(c, w)
        self.dec_latent = nn.Linear(dz, w, bias=False)
        self.dec_hidden = nn.Linear(w, w)
        self.dec_out = nn.Linear(w, 2)

    def encode(self, cond: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Standardised cond (B, C), goal (B, 2) -> posterior mean and std (B, dz)."""
        h = self.encoder(torch.cat([cond, goal], dim=-1))
        # fp32 from here on, also under bf16 autocast: the KL and the importance weights
        # are sums of logs, which bf16's 8 bits of mantissa would blur.
        log_std = self.enc_log_std(h).float().clamp(LOG_STD_MIN, LOG_STD_MAX)
        return self.enc_mean(h).float(), log_std.exp()

    def decode(self, cond_features: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """cond_features (..., W) from dec_cond, z (..., dz) -> standardised goal mean (..., 2)."""
        h = torch.relu(cond_features + self.dec_latent(z))
        return self.dec_out(torch.relu(self.dec_hidden(h)))

    def _decode_in_place(
        self, cond_features: torch.Tensor, z: torch.Tensor, dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """`decode` for inference, without temporaries: (B, W), (L, B, dz) -> (L, B, 2) fp32.

        `dtype` is the format of the hidden activations and matmuls (float32 or bfloat16);
        the output comes back as float32. bf16 on a CPU takes `_decode_fused_bf16`."""
        if dtype == torch.bfloat16 and z.device.type == "cpu" and _FUSED_LINEAR is not None:
            return self._decode_fused_bf16(cond_features, z)
        samples, batch, dz = z.shape
        w_latent, w_hidden, w_out = (
            layer.weight.t().to(dtype) for layer in (self.dec_latent, self.dec_hidden, self.dec_out)
        )
        h = torch.mm(z.reshape(-1, dz).to(dtype), w_latent).view(samples, batch, -1)
        h += cond_features.to(dtype)
        h.relu_()
        h = torch.addmm(self.dec_hidden.bias.to(dtype), h.view(samples * batch, -1), w_hidden)
        h.relu_()
        out = torch.addmm(self.dec_out.bias.to(dtype), h, w_out)
        return out.view(samples, batch, -1).float()

    def _decode_fused_bf16(self, cond_features: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """The bf16 decoder as two oneDNN matmuls with the ReLU fused in, (B, W), (L, B, dz)
        -> (L, B, 2) fp32.

        Once AMX does the matmuls, the element-wise passes over the (L x B x W) activations
        (the broadcast add of each label's (s, a) features, the ReLUs) cost more than the
        matmuls. So the first layer takes [z, one-hot(label)] against [W_latent, features^T]:
        the one-hot column picks the row's own (s, a) features inside the matmul, which
        accumulates in fp32 and rounds once; the ReLU runs in the matmul's epilogue.
        About 1.8x the labels/s of `_decode_in_place` at width 256, one thread
        (docs/benchmarks.md)."""
        samples, batch, dz = z.shape
        # the one-hot block is (L, B, B): labels go through in groups small enough that it
        # stays under FUSED_ONE_HOT_ELEMENTS (the estimator's passes, B = ROWS_PER_PASS / L
        # of gcrsl.labels.estimate, fit in one group for every L >= 8; a direct call with
        # many labels is split)
        group = max(1, math.isqrt(FUSED_ONE_HOT_ELEMENTS // samples))
        if batch > group:
            parts = [
                self._decode_fused_bf16(cond_features[lo : lo + group], z[:, lo : lo + group])
                for lo in range(0, batch, group)
            ]
            return torch.cat(parts, dim=1)
        onehot = _one_hot(batch, z.device).expand(samples, batch, batch)
        x = torch.cat([z.to(torch.bfloat16), onehot], dim=-1).view(samples * batch, dz + batch)
        w_first = torch.cat([self.dec_latent.weight, cond_features.t()], dim=1)  # (W, dz + B)
        h = _FUSED_LINEAR(x, w_first.to(torch.bfloat16), None, "relu", [], "")
        hidden = self.dec_hidden
        h = _FUSED_LINEAR(
            h, hidden.weight.to(torch.bfloat16), hidden.bias.to(torch.bfloat16), "relu", [], ""
        )
        out = torch.addmm(
            self.dec_out.bias.to(torch.bfloat16), h, self.dec_out.weight.t().to(torch.bfloat16)
        )
        return out.view(samples, batch, -1).float()

    def loss(self, cond: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """SPOT's loss: mean squared reconstruction + beta * mean KL. Inputs in metres."""
        cond, goal = self.cond_norm(cond), self.goal_norm(goal)
        mean, std = self.encode(cond, goal)
        z = mean + std * torch.randn_like(std)
        recon = self.decode(self.dec_cond(cond), z)
        recon_loss = (recon - goal).square().mean()
        kl = -0.5 * (1 + 2 * std.log() - mean.square() - std.square()).mean()
        loss = recon_loss + self.config.beta * kl
        # detached tensors, not floats: reading them every step would sync a GPU each update
        return loss, {
            "vae/loss": loss.detach(),
            "vae/recon": recon_loss.detach(),
            "vae/kl": kl.detach(),
        }

    @torch.inference_mode()
    def log_prob(
        self, cond: torch.Tensor, goal: torch.Tensor, samples: int, generator: torch.Generator
    ) -> torch.Tensor:
        """Importance-sampled log p(g | s, a) in log(1/m^2). cond (B, C), goal (B, 2) -> (B,)."""
        cond, goal = self.cond_norm(cond), self.goal_norm(goal)
        mean, std = self.encode(cond, goal)
        eps = torch.randn((samples, *mean.shape), generator=generator, device=mean.device)
        z = mean + std * eps  # (L, B, dz)
        dtype = torch_dtype(self.config.label_precision, mean.device)
        recon = self._decode_in_place(self.dec_cond(cond), z, dtype)  # (L, B, 2)
        var = self.config.decoder_variance
        log_lik = -0.5 * (goal - recon).square().sum(-1) / var - math.log(2 * math.pi * var)
        # log p(z) - log q(z | .) with z = mean + std * eps; the 2*pi terms cancel
        log_ratio = -0.5 * z.square().sum(-1) + 0.5 * eps.square().sum(-1) + std.log().sum(-1)
        log_p = torch.logsumexp(log_lik + log_ratio, dim=0) - math.log(samples)
        return log_p - self.goal_norm.std.log().sum()


# oneDNN's matmul with a fused element-wise epilogue (what inductor's CPU fusion calls);
# None where this torch has no oneDNN, or where the CPU has no native bf16 (oneDNN has no
# bf16 primitive there: "could not create a primitive descriptor"), and the plain path runs
_FUSED_LINEAR = getattr(torch.ops.mkldnn, "_linear_pointwise", None)
if not torch.backends.mkldnn.is_available() or not native_bf16(torch.device("cpu")):
    _FUSED_LINEAR = None


@functools.cache
def _one_hot(batch: int, device: torch.device) -> torch.Tensor:
    return torch.eye(batch, dtype=torch.bfloat16, device=device)


def vae_stats(data: Dataset) -> dict[str, np.ndarray]:
    cond = np.concatenate([data.observations, data.actions], axis=1)
    goals = data.next_achieved_goals
    return {
        "cond_mean": cond.mean(0),
        "cond_std": cond.std(0),
        "goal_mean": goals.mean(0),
        "goal_std": goals.std(0),
    }


def train_vae(
    data: Dataset,
    config: VAEConfig,
    seed: int,
    progress: bool = False,
    device: torch.device | str = "cpu",
    on_update: Callable[[int, ConditionalVAE], None] | None = None,
) -> tuple[ConditionalVAE, dict[str, float]]:
    """Fit the CVAE on (s, a, future goal) triples; returns the model and final loss terms.

    Uses its own torch RNG stream: the caller's global torch RNG state is left untouched.
    `on_update(step, model)`, if given, is called after every update (benchmarks use it to
    measure the model part-way through).
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return _train_vae(data, config, seed, progress, torch.device(device), on_update)


def _train_vae(
    data: Dataset,
    config: VAEConfig,
    seed: int,
    progress: bool,
    device: torch.device,
    on_update: Callable[[int, ConditionalVAE], None] | None = None,
) -> tuple[ConditionalVAE, dict[str, float]]:
    rng = np.random.default_rng(seed)
    model = ConditionalVAE(config, vae_stats(data)).to(device)
    # fused: one kernel for all parameters instead of a loop of small ops per tensor
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, fused=True)
    cond_all = torch.from_numpy(np.concatenate([data.observations, data.actions], axis=1))
    goals_all = torch.from_numpy(np.ascontiguousarray(data.next_achieved_goals))
    cond_all, goals_all = cond_all.to(device), goals_all.to(device)
    row_end = data.row_episode_end
    recent: list[dict[str, torch.Tensor]] = []
    for step in tqdm(range(config.steps), desc="train VAE", disable=not progress, mininterval=2):
        rows = rng.integers(len(data), size=config.batch_size)
        if config.goal_discount is None:
            goal_rows = future_rows(rows, row_end, rng)
        else:
            offsets = rng.geometric(1.0 - config.goal_discount, size=len(rows)) - 1
            goal_rows = np.minimum(rows + offsets, row_end[rows] - 1)
        rows_t = torch.from_numpy(rows).to(device)
        goal_rows_t = torch.from_numpy(goal_rows).to(device)
        with autocast(device, config.precision):
            loss, info = model.loss(cond_all[rows_t], goals_all[goal_rows_t])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        recent = [*recent[-99:], info]
        if on_update is not None:
            on_update(step + 1, model)
    final = {k: float(torch.stack([r[k] for r in recent]).mean()) for k in recent[-1]}
    model.eval()
    return model, final
