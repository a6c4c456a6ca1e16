"""What the four algorithms share: input statistics, the optimiser step, eval mode."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch
from torch import nn

from gcrsl.compute import autocast
from gcrsl.config import TrainConfig
from gcrsl.datasets import Dataset
from gcrsl.nets import Normalizer


def input_normalizers(data: Dataset) -> tuple[Normalizer, Normalizer]:
    """Standardisers for observations (D) and goals (2), from the dataset."""
    goals = data.next_achieved_goals
    return (
        Normalizer(data.observations.mean(0), data.observations.std(0)),
        Normalizer(goals.mean(0), goals.std(0)),
    )


# The fused CPU kernels (torch >= 2.4) take a third of the time of the per-tensor loop
# (about 2 ms of a 10 ms RvS update).
_FAST_OPTIMIZER = {"fused": True}


class Algorithm(nn.Module):
    """A model plus its optimiser. Subclasses define `loss(batch) -> (loss, info)`,
    `sample(rng)`, and `policy()` (a batched callable for gcrsl.evaluate)."""

    def __init__(self, config: TrainConfig, data: Dataset):
        super().__init__()
        self.config = config
        self.obs_dim, self.action_dim = data.obs_dim, data.action_dim  # D, A of the robot
        self.device = torch.device("cpu")
        self.optimizer: torch.optim.Optimizer | None = None
        self.scheduler: torch.optim.lr_scheduler.LRScheduler | None = None

    def configure_optimizer(self, adamw: bool) -> None:
        """Adam (RvS family) or AdamW with decay on Linear weights only (DT family), with
        a linear warm-up of `warmup_steps`."""
        cfg = self.config
        if adamw:
            decay, no_decay = [], []
            for module in self.modules():
                for name, p in module.named_parameters(recurse=False):
                    is_weight = isinstance(module, nn.Linear) and name == "weight"
                    (decay if is_weight else no_decay).append(p)
            groups = [
                {"params": decay, "weight_decay": cfg.weight_decay},
                {"params": no_decay, "weight_decay": 0.0},
            ]
            self.optimizer = torch.optim.AdamW(groups, lr=cfg.lr, **_FAST_OPTIMIZER)
        else:
            self.optimizer = torch.optim.Adam(self.parameters(), lr=cfg.lr, **_FAST_OPTIMIZER)
        warmup = cfg.warmup_steps or 0
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer, lambda step: min(1.0, (step + 1) / warmup) if warmup else 1.0
        )

    def move_to(self, device: torch.device) -> Algorithm:
        """Put the weights, and the batches the sampler makes from now on, on `device`.
        Parameters are moved in place, so the optimiser built in __init__ still holds them."""
        self.to(device)
        self.device = device
        sampler = getattr(self, "sampler", None)
        if sampler is not None:
            sampler.device = device
        return self

    def autocast(self) -> contextlib.AbstractContextManager:
        """The config's precision for forward passes (training and evaluation)."""
        return autocast(self.device, self.config.precision)

    def as_tensor(self, x: np.ndarray) -> torch.Tensor:
        """float32 array -> tensor on the model's device."""
        return to_tensor(x).to(self.device)

    def register_label_range(self, values: np.ndarray) -> None:
        """Keep the training targets' range (Q labels, or returns) with the weights (for
        `condition_q`)."""
        self.register_buffer("label_low", torch.tensor(float(values.min())))
        self.register_buffer("label_high", torch.tensor(float(values.max())))

    def conditioned_q(self, q: torch.Tensor) -> torch.Tensor:
        return condition_q(q, self.config.q_condition, self.label_low, self.label_high)

    def loss(self, batch) -> tuple[torch.Tensor, dict[str, float]]:
        raise NotImplementedError

    def update(self, batch) -> dict[str, float]:
        """One gradient step on `batch`; returns the loss terms and the gradient norm.
        The forward pass runs in the config's precision; the loss, the gradients and the
        optimiser state stay fp32 (fp32 master weights)."""
        with self.autocast():
            loss, info = self.loss(batch)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(
            self.parameters(), self.config.grad_clip, foreach=True
        )
        self.optimizer.step()
        self.scheduler.step()
        info["train/grad_norm"] = float(grad_norm)
        info["train/loss"] = float(loss.detach())
        return info

    @contextlib.contextmanager
    def evaluating(self) -> Iterator[None]:
        """Eval mode (no dropout) and no autograd, restored afterwards."""
        was_training = self.training
        self.eval()
        try:
            with torch.inference_mode(), self.autocast():
                yield
        finally:
            self.train(was_training)

    def training_state(self) -> dict:
        return {
            "model": self.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
        }

    def load_training_state(self, state: dict) -> None:
        self.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])


def condition_q(q: torch.Tensor, mode: str, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """The Q a GCReinSL actor is conditioned on at inference, from the predicted one:
    raw = as predicted; clamp = clamped to the training labels' range [low, high], so the
    actor never sees a Q it was not trained on; max = the largest training label, whatever
    v predicts (condition on the best outcome seen, as return-conditioned policies do)."""
    if mode == "raw":
        return q
    if mode == "clamp":
        return torch.minimum(torch.maximum(q, low.to(q.dtype)), high.to(q.dtype))
    if mode == "max":
        return torch.full_like(q, float(high))
    raise ValueError(f"q_condition={mode!r} is not one of raw, clamp, max")


def to_tensor(x: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float32))


def to_numpy(x: torch.Tensor) -> np.ndarray:
    """Any device, fp32 or bf16 -> float32 numpy."""
    return x.detach().float().cpu().numpy()


class WindowHistory:
    """The last K steps of each of B evaluation episodes, for the DT family's policies.

    `push(obs, goal)` shifts every buffer one step left and writes the new step at the end,
    with zero Q and action slots that the policy then fills in.
    """

    def __init__(
        self,
        batch: int,
        context: int,
        obs_dim: int,
        action_dim: int,
        device: torch.device | None = None,
    ):
        self.obs = torch.zeros(batch, context, obs_dim, device=device)
        self.goal = torch.zeros(batch, context, 2, device=device)
        self.q = torch.zeros(batch, context, device=device)
        self.action = torch.zeros(batch, context, action_dim, device=device)
        self.valid = torch.zeros(batch, context, dtype=torch.bool, device=device)

    def push(self, obs: torch.Tensor, goal: torch.Tensor) -> None:
        for buf in (self.obs, self.goal, self.q, self.action, self.valid):
            buf[:, :-1] = buf[:, 1:].clone()
        self.obs[:, -1] = obs
        self.goal[:, -1] = goal
        self.q[:, -1] = 0.0
        self.action[:, -1] = 0.0
        self.valid[:, -1] = True


class WindowPolicy:
    """A DT-family policy: keeps each episode's last K steps and asks `act(history)` for the
    current step's actions (B, A), which it writes into the history's last action slot."""

    def __init__(self, model: Algorithm):
        self.model = model
        self.history: WindowHistory | None = None

    def reset(self, batch_size: int) -> None:
        m = self.model
        self.history = WindowHistory(
            batch_size, m.config.context, m.obs_dim, m.action_dim, m.device
        )

    def act(self, history: WindowHistory) -> torch.Tensor:
        raise NotImplementedError

    def __call__(self, observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
        if self.history is None or len(self.history.obs) != len(observations):
            self.reset(len(observations))
        self.history.push(self.model.as_tensor(observations), self.model.as_tensor(goals))
        actions = self.act(self.history)
        self.history.action[:, -1] = actions
        return to_numpy(actions)
