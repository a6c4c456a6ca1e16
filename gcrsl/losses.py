"""Losses shared by the algorithms. Each reduces over the entries `mask` keeps."""

from __future__ import annotations

import torch


def _masked_mean(values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    if mask is None:
        return values.mean()
    mask = mask.to(values.dtype)
    while mask.dim() < values.dim():
        mask = mask.unsqueeze(-1)
    mask = mask.expand_as(values)
    return (values * mask).sum() / mask.sum().clamp_min(1.0)


def expectile_loss(
    target: torch.Tensor, prediction: torch.Tensor, m: float, mask: torch.Tensor | None = None
) -> torch.Tensor:
    """E[|m - 1(dQ < 0)| dQ^2] with dQ = target - prediction (paper eq. 9/11).

    m = 0.5 is half the MSE; m -> 1 pushes the prediction to the largest target seen.
    """
    diff = target - prediction
    weight = torch.where(diff < 0, 1.0 - m, m)
    return _masked_mean(weight * diff.square(), mask)


def mse_loss(
    target: torch.Tensor, prediction: torch.Tensor, mask: torch.Tensor | None = None
) -> torch.Tensor:
    """Mean squared error over all kept entries."""
    return _masked_mean((target - prediction).square(), mask)
