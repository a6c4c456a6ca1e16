import pytest
import torch

from gcrsl.losses import expectile_loss, mse_loss


def test_expectile_half_is_half_the_mse():
    target, pred = torch.randn(100), torch.randn(100)
    assert torch.allclose(expectile_loss(target, pred, 0.5), 0.5 * mse_loss(target, pred))


def test_expectile_weights_underestimates_by_m():
    target = torch.tensor([1.0, -1.0])
    pred = torch.zeros(2)
    # dQ = +1 (prediction too low) weighs m, dQ = -1 weighs 1 - m
    assert torch.isclose(expectile_loss(target, pred, 0.9), torch.tensor((0.9 + 0.1) / 2))
    assert torch.isclose(expectile_loss(target[:1], pred[:1], 0.9), torch.tensor(0.9))


def _fit_scalar(samples: torch.Tensor, m: float) -> float:
    q = torch.zeros((), requires_grad=True)
    opt = torch.optim.Adam([q], lr=0.05)
    for _ in range(3000):
        loss = expectile_loss(samples, q.expand_as(samples), m)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return q.item()


def test_expectile_tends_to_the_in_distribution_maximum():
    """Theorem 4.1: the m-expectile rises with m towards max Q, never beyond it."""
    samples = torch.tensor([0.0, 0.2, 0.5, 1.0, 3.0])
    fits = [_fit_scalar(samples, m) for m in (0.5, 0.9, 0.99, 0.999)]
    assert abs(fits[0] - samples.mean().item()) < 1e-2
    assert fits == sorted(fits)
    assert fits[-1] <= 3.0 + 1e-3 and fits[-1] > 2.8


def test_masked_losses_ignore_masked_entries():
    target = torch.tensor([[1.0, 100.0]])
    pred = torch.zeros(1, 2)
    mask = torch.tensor([[True, False]])
    assert mse_loss(target, pred, mask).item() == 1.0
    assert expectile_loss(target, pred, 0.7, mask).item() == pytest.approx(0.7)
    # a (B, K) mask on (B, K, 2) values
    values = torch.ones(1, 2, 2)
    values[0, 1] = 50.0
    assert mse_loss(values, torch.zeros_like(values), mask).item() == 1.0
