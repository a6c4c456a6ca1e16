"""Network building blocks: input normalisation, MLPs, and a pre-LN causal transformer."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


class Normalizer(nn.Module):
    """x -> (x - mean) / std with fixed dataset statistics, stored with the weights."""

    def __init__(self, mean: np.ndarray, std: np.ndarray, min_std: float = 1e-3):
        super().__init__()
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(np.maximum(std, min_std), dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


def mlp(in_dim: int, hidden: int, layers: int, out_dim: int) -> nn.Sequential:
    """in_dim -> [hidden, ReLU] * layers -> out_dim (linear output)."""
    modules: list[nn.Module] = []
    width = in_dim
    for _ in range(layers):
        modules += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    modules.append(nn.Linear(width, out_dim))
    return nn.Sequential(*modules)


class FastDropout(nn.Module):
    """Inverted dropout with a cheaper mask: torch's CPU dropout spends about 6 ns per element
    drawing Bernoulli samples, which made it a quarter of a DT update. Here each 64-bit
    random draw gives four 16-bit uniforms, compared with round(p * 2^16): the drop
    probability is p to within 2^-17."""

    def __init__(self, p: float):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {p}")
        self.p = p
        self.threshold = -(2**15) + round(p * 2**16)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        n = x.numel()
        bits = torch.randint(-(2**63), 2**63 - 1, ((n + 3) // 4,), dtype=torch.int64)
        uniform16 = bits.view(torch.int16)[:n].view(x.shape)
        mask = (uniform16 >= self.threshold).to(x.dtype).mul_(1.0 / (1.0 - self.p))
        return x * mask


class Block(nn.Module):
    """Pre-LN transformer block: x + attn(LN x), then x + MLP(LN x) with a 4x GELU MLP."""

    def __init__(self, dim: int, heads: int, dropout: float):
        super().__init__()
        if dim % heads:
            raise ValueError(f"embedding dim {dim} is not divisible by {heads} heads")
        self.heads = heads
        self.dropout = dropout
        self.ln1 = nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.ln2 = nn.LayerNorm(dim)
        self.fc1 = nn.Linear(dim, 4 * dim)
        self.fc2 = nn.Linear(4 * dim, dim)
        self.drop = FastDropout(dropout)
        self.attn_drop = FastDropout(dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """x: (B, T, D); mask: (B, 1, T, T) bool, True where attending is allowed, or None
        for a plain causal mask."""
        b, t, d = x.shape
        qkv = self.qkv(self.ln1(x)).view(b, t, 3, self.heads, d // self.heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)  # each (B, H, T, D/H), views
        if self.training and self.dropout > 0:
            # SDPA's CPU kernels cannot drop attention weights and fall back to a slow path;
            # written out, the attention dropout costs half as much.
            scores = (q @ k.transpose(-1, -2)) * (q.shape[-1] ** -0.5)
            allowed = mask if mask is not None else _causal(t, x.device)
            weights = self.attn_drop(scores.masked_fill(~allowed, float("-inf")).softmax(-1))
            attn = weights @ v
        else:
            attn = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, is_causal=mask is None)
        x = x + self.drop(self.proj(attn.transpose(1, 2).reshape(b, t, d)))
        return x + self.drop(self.fc2(F.gelu(self.fc1(self.ln2(x)))))


class CausalTransformer(nn.Module):
    """Token embeddings (B, T, D) -> contextual outputs (B, T, D).

    Learned position embeddings over the T tokens of a window (no absolute timestep: in goal
    reaching the time since the episode began carries no information, and evaluation runs
    longer than any training episode), LayerNorm on the embedded sequence as in Reinformer,
    pre-LN blocks, a final LayerNorm.
    """

    def __init__(self, dim: int, blocks: int, heads: int, dropout: float, max_tokens: int):
        super().__init__()
        self.position = nn.Parameter(torch.zeros(1, max_tokens, dim))
        nn.init.normal_(self.position, std=0.02)
        self.embed_ln = nn.LayerNorm(dim)
        self.drop = FastDropout(dropout)
        self.blocks = nn.ModuleList(Block(dim, heads, dropout) for _ in range(blocks))
        self.ln_f = nn.LayerNorm(dim)

    def forward(self, tokens: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        """tokens: (B, T, D); valid: (B, T) bool, False on left padding, or None."""
        t = tokens.shape[1]
        x = self.drop(self.embed_ln(tokens + self.position[:, :t]))
        mask = None if valid is None or bool(valid.all()) else attention_mask(valid)
        for block in self.blocks:
            x = block(x, mask)
        return self.ln_f(x)


def _causal(t: int, device: torch.device) -> torch.Tensor:
    return torch.ones(t, t, dtype=torch.bool, device=device).tril()


def attention_mask(valid: torch.Tensor) -> torch.Tensor:
    """(B, T) valid tokens -> (B, 1, T, T) causal mask over valid keys.

    Every token may attend to itself, so padded queries never see an empty row (which would
    give NaN); their outputs are ignored by the losses.
    """
    t = valid.shape[1]
    causal = _causal(t, valid.device)
    eye = torch.eye(t, dtype=torch.bool, device=valid.device)
    return ((causal & valid[:, None, :]) | eye)[:, None]


def init_weights(module: nn.Module) -> None:
    """GPT-style init: N(0, 0.02) linear weights, zero biases, unit LayerNorms."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
