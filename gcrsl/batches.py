"""Training batches: single transitions (RvS family) and K-step windows (DT family).

The baselines draw fresh hindsight goals (and augmentations) for every batch; the GCReinSL
algorithms read goals and Q labels from the fixed label table (`gcrsl.labels.LabelSet`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gcrsl.datasets import Dataset
from gcrsl.goals import GoalSampler, window_rows
from gcrsl.labels.labelset import LabelSet


@dataclass
class TransitionBatch:
    observations: torch.Tensor  # (B, D) x, y, then the rest of the robot state
    goals: torch.Tensor  # (B, 2) x, y
    actions: torch.Tensor  # (B, A)
    q: torch.Tensor | None = None  # (B,) standardised log-density labels


@dataclass
class WindowBatch:
    observations: torch.Tensor  # (B, K, D)
    goals: torch.Tensor  # (B, K, 2) per-step goals
    actions: torch.Tensor  # (B, K, A)
    valid: torch.Tensor  # (B, K) bool, False on left padding
    q: torch.Tensor | None = None  # (B, K): Q labels, or standardised returns-to-go


class _Sampler:
    def __init__(
        self,
        data: Dataset,
        batch_size: int,
        goals: GoalSampler | None = None,
        labels: LabelSet | None = None,
        augment_rate: float = 0.0,
        sampling: str = "row",
        returns: np.ndarray | None = None,
    ):
        if sum(x is not None for x in (goals, labels, returns)) != 1:
            raise ValueError("a sampler takes one of a goal sampler, a label set, returns")
        self.returns = returns  # (N,) float32 per-row returns-to-go (gcrsl.returns), or None
        if labels is not None and labels.goal_rows.shape[1] != len(data):
            raise ValueError(
                f"label table has {labels.goal_rows.shape[1]} rows, dataset has {len(data)}"
            )
        self.data = data
        self.batch_size = batch_size
        self.device = torch.device("cpu")  # where batches go; Algorithm.move_to sets it
        self.goal_sampler = goals
        self.labels = labels
        self.augment_rate = augment_rate  # label sets: how often an augmented column is drawn
        if sampling not in ("row", "trajectory"):
            raise ValueError(f"sampling={sampling!r} is not one of row, trajectory")
        self.sampling = sampling
        self.episode_starts = data.episode_starts
        self.episode_lengths = data.episode_ends - data.episode_starts
        self.observations = np.ascontiguousarray(data.observations)
        self.actions = np.ascontiguousarray(data.actions)
        self.goal_xy = np.ascontiguousarray(data.next_achieved_goals)

    def draw_rows(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n,) dataset rows: uniform over rows ("row"), or an episode uniformly and then a
        step of it uniformly ("trajectory", as the reference baselines sample), which weighs
        short episodes as much as long ones."""
        if self.sampling == "row":
            return rng.integers(len(self.data), size=n)
        episode = rng.integers(len(self.episode_starts), size=n)
        offset = (rng.random(n) * self.episode_lengths[episode]).astype(np.int64)
        return self.episode_starts[episode] + offset

    def label_columns(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n,) label-table columns: an augmented one with probability `augment_rate` (when
        the set has augmented columns), else a hindsight one, uniformly within each kind."""
        hindsight = self.labels.hindsight_columns
        augmented = self.labels.augmented_columns
        column = rng.integers(hindsight, size=n)
        if augmented and self.augment_rate > 0:
            pick = rng.random(n) < self.augment_rate
            column = np.where(pick, hindsight + rng.integers(augmented, size=n), column)
        return column

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(array).to(self.device)


class TransitionSampler(_Sampler):
    def sample(self, rng: np.random.Generator) -> TransitionBatch:
        rows = self.draw_rows(rng, self.batch_size)
        q = None
        if self.labels is not None:
            column = self.label_columns(rng, self.batch_size)
            goal_rows = self.labels.goal_rows[column, rows]
            q = torch.from_numpy(self.labels.labels[column, rows])
        else:
            goal_rows = self.goal_sampler.hindsight(rows, rng)
            goal_rows = self.goal_sampler.maybe_augment(goal_rows, rng)
        return TransitionBatch(
            observations=self._tensor(self.observations[rows]),
            goals=self._tensor(self.goal_xy[goal_rows]),
            actions=self._tensor(self.actions[rows]),
            q=None if q is None else q.to(self.device),
        )


class WindowSampler(_Sampler):
    def __init__(self, *args, context: int, **kwargs):
        super().__init__(*args, **kwargs)
        self.context = context

    def sample(self, rng: np.random.Generator) -> WindowBatch:
        last = self.draw_rows(rng, self.batch_size)
        rows, valid = window_rows(self.data, last, self.context)
        q = None
        if self.returns is not None:  # conditioned on the return: no goals
            return WindowBatch(
                observations=self._tensor(self.observations[rows]),
                goals=self._tensor(np.zeros((*rows.shape, 2), dtype=np.float32)),
                actions=self._tensor(self.actions[rows]),
                valid=self._tensor(valid),
                q=self._tensor(np.ascontiguousarray(self.returns[rows])),
            )
        if self.labels is not None:
            column = self.label_columns(rng, self.batch_size)
            goal_rows = self.labels.goal_rows[column[:, None], rows]
            q = torch.from_numpy(self.labels.labels[column[:, None], rows])
        else:
            goal = self.goal_sampler.hindsight(last, rng)
            goal = self.goal_sampler.maybe_augment(goal, rng)
            goal_rows = np.broadcast_to(goal[:, None], rows.shape)
        return WindowBatch(
            observations=self._tensor(self.observations[rows]),
            goals=self._tensor(self.goal_xy[goal_rows]),
            actions=self._tensor(self.actions[rows]),
            valid=self._tensor(valid),
            q=None if q is None else q.to(self.device),
        )
