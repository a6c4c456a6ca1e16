"""Goal relabelling and goal augmentation (docs/algorithms.md, *Goals*, is the reference).

A goal is an (x, y) position that the dataset reached, named by its *goal row* j: the goal is
`next_observations[j, :2]`, where the agent was after row j's action. Hindsight goals are a
later row of the same episode; GCReinSL's segment table gives rows t0..j the goal row j and
starts the next segment at j+1; SGDA swaps in another episode's row, TGDA a row reached
after passing through the goal's k-means cluster; the augmented segment table replaces each
segment's goal by such a draw, so that it gets its own Q label.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from sklearn.cluster import KMeans

from gcrsl.choices import AUGMENTATIONS
from gcrsl.datasets import Dataset
from gcrsl.mazes import D4RL_TASKS, get_task

if TYPE_CHECKING:  # gcrsl.config imports this module
    from gcrsl.config import TrainConfig

TGDA_CLUSTERS = {  # the reference's 20 / 40 / 80 by maze size; for the ant (no reference
    # value) the same per maze: the clusters partition the same cells, 4x larger
    "pointmaze-umaze": 20,
    "pointmaze-medium": 40,
    "pointmaze-large": 80,
    "antmaze-umaze": 20,
    "antmaze-medium": 40,
    "antmaze-large": 80,
}
TGDA_CLUSTERS.update(  # D4RL's antmaze-v2: the same maps, so the same counts
    {name: TGDA_CLUSTERS[f"antmaze-{name.split('-')[2]}"] for name in D4RL_TASKS}
)
KMEANS_FIT_SAMPLES = 200_000  # k-means is fitted on a random subset, then labels every row


def tgda_features(dataset: str, dt_family: bool) -> str:
    """What TGDA's k-means clusters: the reference's full state for the RvS family and xy for
    the DT family, on the point (x, y, vx, vy). On the ant, xy for both: 27 of its 29 numbers
    are pose and velocity (joint speeds of several rad/s), so k-means over the full state
    groups gaits as much as places, and TGDA's premise, that a cluster's states are near
    each other in the maze, is lost (measured in docs/algorithms.md)."""
    if dt_family or get_task(dataset).robot == "ant":
        return "xy"
    return "state"


class GoalSampler:
    """Draws goal rows for batches of dataset rows, with optional augmentation."""

    def __init__(
        self,
        data: Dataset,
        augment: str = "none",
        rate: float = 0.5,
        clusters: int | None = None,
        cluster_features: str = "state",
        seed: int = 0,
    ):
        if augment not in AUGMENTATIONS:
            raise ValueError(f"unknown augmentation {augment!r}; choose one of {AUGMENTATIONS}")
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"augmentation rate must be in [0, 1], got {rate}")
        self.data = data
        self.augment = augment
        self.rate = rate
        self.row_start = data.row_episode_start
        self.row_end = data.row_episode_end
        self.row_episode = data.row_episode
        self.goals = np.ascontiguousarray(data.next_achieved_goals)  # (N, 2) float32
        if augment == "tgda":
            k = clusters or TGDA_CLUSTERS.get(data.name, 40)
            self.labels = cluster_labels(data, k, cluster_features, seed)
            order = np.argsort(self.labels, kind="stable")
            self.members = order
            self.offsets = np.searchsorted(self.labels[order], np.arange(k + 1))

    @classmethod
    def for_run(cls, config: TrainConfig, data: Dataset, dt_family: bool) -> GoalSampler:
        """The sampler a run's batches draw goals with: its augmentation, rate, cluster count
        and seed, clustering what `tgda_features` says for its family."""
        return cls(
            data,
            config.augment,
            config.augment_rate,
            config.tgda_clusters,
            cluster_features=tgda_features(config.dataset, dt_family=dt_family),
            seed=config.seed,
        )

    def hindsight(self, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Goal rows j ~ Uniform{t, ..., end(t)-1} for rows t (B,)."""
        return future_rows(rows, self.row_end, rng)

    def maybe_augment(self, goal_rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Replace each goal row with probability `rate` by an augmented one."""
        if self.augment == "none" or self.rate == 0.0:
            return goal_rows
        swap = rng.random(len(goal_rows)) < self.rate
        if not swap.any():
            return goal_rows
        out = goal_rows.copy()
        if self.augment == "sgda":
            out[swap] = self._other_episode_rows(goal_rows[swap], rng)
        else:
            out[swap] = self._temporal_rows(goal_rows[swap], rng)
        return out

    def _other_episode_rows(self, goal_rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        n = len(self.goals)
        out = rng.integers(n, size=len(goal_rows))
        for _ in range(32):  # redraw the rare picks that landed in the same episode
            same = self.row_episode[out] == self.row_episode[goal_rows]
            if not same.any():
                break
            out[same] = rng.integers(n, size=int(same.sum()))
        return out

    def _temporal_rows(self, goal_rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        cluster = self.labels[goal_rows]
        lo, hi = self.offsets[cluster], self.offsets[cluster + 1]
        via = self.members[lo + (rng.random(len(cluster)) * (hi - lo)).astype(np.int64)]
        return future_rows(via, self.row_end, rng)


def future_rows(rows: np.ndarray, row_end: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """j ~ Uniform{t, ..., end(t)-1} for each t in rows."""
    span = row_end[rows] - rows
    return rows + (rng.random(len(rows)) * span).astype(np.int64)


def window_rows(
    data: Dataset, last_rows: np.ndarray, context: int
) -> tuple[np.ndarray, np.ndarray]:
    """The `context` rows ending at each of last_rows (B,) -> rows (B, K), valid mask (B, K).

    Positions before the episode start are invalid (left padding); their row index repeats
    the last row so that gathers stay in range.
    """
    offsets = np.arange(1 - context, 1)  # -(K-1), ..., 0
    rows = last_rows[:, None] + offsets[None, :]
    valid = rows >= data.row_episode_start[last_rows][:, None]
    rows = np.where(valid, rows, last_rows[:, None])
    return rows, valid


def segment_goal_table(data: Dataset, count: int, seed: int) -> np.ndarray:
    """(count, N) int64 goal rows from `count` independent segment relabellings (see above)."""
    rng = np.random.default_rng(seed)
    table = np.empty((count, len(data)), dtype=np.int64)
    bounds = list(zip(data.episode_starts.tolist(), data.episode_ends.tolist(), strict=True))
    for c in range(count):
        row = table[c]
        for start, end in bounds:
            t0 = start
            while t0 < end:
                j = int(rng.integers(t0, end))
                row[t0 : j + 1] = j
                t0 = j + 1
    return table


def augmented_segment_table(
    data: Dataset,
    table: np.ndarray,
    augment: str,
    clusters: int | None,
    cluster_features: str,
    seed: int,
) -> np.ndarray:
    """(N,) segment goal rows -> (N,) goal rows with each segment's goal augmented (rate 1)."""
    if augment not in ("sgda", "tgda"):
        raise ValueError(f"augmented goals need augment sgda or tgda, got {augment!r}")
    sampler = GoalSampler(data, augment, 1.0, clusters, cluster_features, seed)
    rng = np.random.default_rng(seed + 1)
    starts = np.ones(len(table), dtype=bool)  # a segment starts where the goal changes
    starts[1:] = table[1:] != table[:-1]
    starts[data.episode_starts] = True
    first = np.flatnonzero(starts)
    new_goals = sampler.maybe_augment(table[first], rng)
    lengths = np.diff(np.append(first, len(table)))
    return np.repeat(new_goals, lengths)


def cluster_labels(data: Dataset, clusters: int, features: str, seed: int) -> np.ndarray:
    """(N,) k-means cluster of each goal row's state (features: 'state' = x, y, vx, vy; 'xy')."""
    if features not in ("state", "xy"):
        raise ValueError(f"cluster features must be 'state' or 'xy', got {features!r}")
    points = data.next_observations if features == "state" else data.next_observations[:, :2]
    points = np.ascontiguousarray(points, dtype=np.float32)
    rng = np.random.default_rng(seed)
    fit = points
    if len(points) > KMEANS_FIT_SAMPLES:
        fit = points[rng.choice(len(points), KMEANS_FIT_SAMPLES, replace=False)]
    km = KMeans(n_clusters=clusters, n_init=1, random_state=seed).fit(fit)
    return km.predict(points).astype(np.int64)
