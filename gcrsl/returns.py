"""Returns-to-go for the return-conditioned DT family on D4RL's antmaze-v2 (Table 1):
DT conditioned on the return, and Reinformer (GCReinSL-DT's expectile head on the return).

Reinformer's protocol (`data/d4rl_trajectory_dataset.py`, `eval.py`): the reward becomes
r' = 100 r + 1; trajectories are split at D4RL's terminals (in antmaze-v2 the rows its
sparse reward marks) or timeouts; the return-to-go is the undiscounted sum of r' to the end
of its piece (scale 1 for antmaze). An evaluation episode ends at the goal, so each step of
it before then has r' = 1, and a return-conditioned policy lowers its target by 1 a step.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gcrsl.datasets import Dataset

REWARD_SCALE, REWARD_BIAS = 100.0, 1.0  # r' = 100 r + 1 (Reinformer's antmaze rewards)


def check_has_rewards(data: Dataset) -> None:
    if data.rewards is None:
        raise ValueError(
            f"{data.name} has no rewards; return conditioning needs a D4RL antmaze-v2 dataset"
        )


def split_at_rewards(data: Dataset) -> Dataset:
    """The same rows cut into Reinformer's pieces: a piece ends at a rewarded row or at its
    episode's end. Windows of K steps then never cross a reward."""
    check_has_rewards(data)
    n = len(data)
    last = data.rewards > 0
    last[data.episode_ends - 1] = True
    starts = np.flatnonzero(np.append(True, last[:-1]))
    ids = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, n)))
    steps = np.arange(n) - starts[ids]
    return dataclasses.replace(data, episode_ids=ids.astype(np.int64), steps=steps.astype(np.int64))


def returns_to_go(data: Dataset) -> np.ndarray:
    """(N,) float32: the sum of r' from each row to the end of its piece (split_at_rewards)."""
    check_has_rewards(data)
    pieces = split_at_rewards(data)
    shaped = REWARD_SCALE * data.rewards.astype(np.float64) + REWARD_BIAS
    total = np.cumsum(shaped[::-1])[::-1]  # from each row to the end of the data
    after = np.append(total, 0.0)[pieces.episode_ends]  # what follows each piece
    return (total - after[pieces.row_episode]).astype(np.float32)


def training_returns(data: Dataset) -> tuple[Dataset, np.ndarray, float, float]:
    """What a return-conditioned model trains on: the data cut into pieces, and its
    returns-to-go standardised by their mean and std over the rows, which it also returns
    (the expectile loss and the actor then see O(1) values, as with GCReinSL's labels; a
    fixed affine map moves an expectile with it, so Reinformer's optimum is unchanged)."""
    rtg = returns_to_go(data)
    mean, std = float(rtg.mean()), float(rtg.std()) or 1.0
    return split_at_rewards(data), ((rtg - mean) / std).astype(np.float32), mean, std
