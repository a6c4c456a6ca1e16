"""Batched evaluation on a dataset's test pairs, and the two reference policies.

A policy is a callable `policy(observations (B, D), goals (B, 2)) -> actions (B, A)` (D, A:
4, 2 for the point, 29, 8 for the ant); if it
has `reset(batch_size)`, that is called before the first step. All episodes of an
evaluation advance together, so the policy is called once per step for the whole batch;
finished episodes stay frozen (their rows are still passed, their actions are ignored).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Protocol

import numpy as np

from gcrsl.control import (
    ANT_LOOKAHEAD,
    ANT_ORACLE_ACTIONS,
    AntWaypointController,
    ControllerConfig,
    WaypointController,
    check_ant_actions,
    check_ant_lookahead,
)
from gcrsl.mazes import POSITION_NOISE, TASKS, MazeTask, TestPair, get_task
from gcrsl.sim import make_maze_batch

REFERENCE_POLICIES = ("oracle", "random")


class Policy(Protocol):
    def __call__(self, observations: np.ndarray, goals: np.ndarray) -> np.ndarray: ...


@dataclass
class EvalResult:
    """Success per test pair (fraction of its episodes), overall (mean over pairs), lengths."""

    dataset: str
    episodes_per_pair: int
    seed: int
    horizon: int
    success: float
    success_per_pair: dict[str, float]
    mean_length_per_pair: dict[str, float]
    episode_success: list[bool] = field(repr=False)
    episode_lengths: list[int] = field(repr=False)  # steps until success, else the horizon

    def metrics(self, prefix: str = "eval/") -> dict[str, float]:
        """Flat metric dict: `eval/success` and `eval/success/<pair>` (stable names)."""
        out = {f"{prefix}success": self.success}
        out.update({f"{prefix}success/{k}": v for k, v in self.success_per_pair.items()})
        out[f"{prefix}mean_length"] = float(np.mean(self.episode_lengths))
        return out

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)


def initial_conditions(
    task: MazeTask, episodes_per_pair: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start xy, goal xy (B, 2) and pair index (B,) for B = pairs * episodes_per_pair.
    Stitching tasks: cell centres with uniform +-POSITION_NOISE cells on both. D4RL tasks:
    the reset cell's centre moved by the reset noise's U(-0.1, 0.1) m, and D4RL's goal
    sampler at the goal cell (gcrsl.d4rl); `reset_noise` draws the rest of that noise."""
    rng = np.random.default_rng(seed)
    if task.protocol == "d4rl":
        return _d4rl_conditions(task, episodes_per_pair, rng)
    pair_index = np.repeat(np.arange(len(task.test_pairs)), episodes_per_pair)
    starts = np.array([task.test_pairs[p].start for p in pair_index])
    goals = np.array([task.test_pairs[p].goal for p in pair_index])
    noise = rng.uniform(-POSITION_NOISE, POSITION_NOISE, size=(2, len(pair_index), 2))
    return (
        task.cell_to_xy(starts) + noise[0] * task.scale,
        task.cell_to_xy(goals) + noise[1] * task.scale,
        pair_index,
    )


def _d4rl_conditions(
    task: MazeTask, episodes: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from gcrsl.d4rl import RESET_NOISE, evaluation_goals

    starts = task.cell_to_xy(task.test_pairs[0].start) + rng.uniform(
        -RESET_NOISE, RESET_NOISE, size=(episodes, 2)
    )
    return starts, evaluation_goals(task, episodes, rng), np.zeros(episodes, dtype=np.int64)


def evaluate(
    policy: Policy,
    dataset: str,
    episodes_per_pair: int = 10,
    seed: int = 0,
    horizon: int | None = None,
    pairs: Sequence[TestPair] | None = None,
) -> EvalResult:
    """Roll out `policy` on every test pair of `dataset`. Seeded: same seed, same episodes.

    `pairs` replaces the test pairs, e.g. with pairs the data does demonstrate: a control
    that tells a policy that cannot stitch from one that cannot reach goals at all."""
    if dataset not in TASKS:
        raise ValueError(f"cannot evaluate on {dataset!r}; choose one of {', '.join(TASKS)}")
    if episodes_per_pair <= 0:
        raise ValueError(f"episodes per pair must be > 0, got {episodes_per_pair}")
    task = get_task(dataset)
    if pairs is not None:
        task = dataclasses.replace(task, test_pairs=tuple(pairs))
    horizon = task.horizon if horizon is None else horizon
    starts, goals, pair_index = initial_conditions(task, episodes_per_pair, seed)
    n = len(pair_index)
    sims = make_maze_batch(task, n)
    a = task.action_dim
    if task.protocol == "d4rl":  # D4RL's reset noise on the pose and velocities, seeded apart
        from gcrsl.d4rl import reset_noise

        noise_rng = np.random.default_rng([seed, 1])
        sims.reset(np.arange(n), starts, noise=reset_noise(n, *sims.dims, noise_rng))
    else:
        sims.reset(np.arange(n), starts)
    radius = task.success_radius
    if hasattr(policy, "reset"):
        policy.reset(n)
    done = np.linalg.norm(sims.obs[:, :2] - goals, axis=-1) <= radius
    lengths = np.full(n, horizon, dtype=np.int64)
    lengths[done] = 0
    goals32 = goals.astype(np.float32)
    for t in range(horizon):
        if done.all():
            break
        actions = np.asarray(policy(sims.obs.astype(np.float32), goals32), dtype=np.float64)
        if actions.shape != (n, a) or not np.all(np.isfinite(actions)):
            raise ValueError(f"policy returned actions of shape {actions.shape}, need ({n}, {a})")
        active = ~done
        obs = sims.step(actions, active)
        reached = active & (np.linalg.norm(obs[:, :2] - goals, axis=-1) <= radius)
        lengths[reached] = t + 1
        done |= reached
    sims.close()

    labels = [p.label for p in task.test_pairs]
    per_pair = {lab: float(done[pair_index == i].mean()) for i, lab in enumerate(labels)}
    per_pair_len = {lab: float(lengths[pair_index == i].mean()) for i, lab in enumerate(labels)}
    return EvalResult(
        dataset=dataset,
        episodes_per_pair=episodes_per_pair,
        seed=seed,
        horizon=horizon,
        success=float(np.mean(list(per_pair.values()))),
        success_per_pair=per_pair,
        mean_length_per_pair=per_pair_len,
        episode_success=done.tolist(),
        episode_lengths=lengths.tolist(),
    )


class OraclePolicy:
    """The collection controller without action noise: the planner, then the waypoint PD
    (point) or the goal-reaching ant policy (ant; `ant_weights`, default the shipped ones,
    heading `ant_lookahead` metres ahead on the path, 0: the reference's waypoints; acting
    with `ant_actions`, its mean action by default, `sampled` as the collection does)."""

    def __init__(
        self,
        task: MazeTask,
        ant_weights=None,
        seed: int = 0,
        ant_lookahead: float = ANT_LOOKAHEAD,
        ant_actions: str = ANT_ORACLE_ACTIONS,
    ):
        check_ant_lookahead(ant_lookahead)  # here, not when the controller is built
        check_ant_actions(ant_actions)
        self.task = task
        self.seed = seed  # sampled ant actions restart from it at each reset
        self.ant_lookahead = ant_lookahead
        self.ant_actions = ant_actions
        self._ant = None
        if task.robot == "ant":
            from gcrsl.ant.policy import SHIPPED_WEIGHTS, AntPolicy

            self._ant = AntPolicy.load(ant_weights or SHIPPED_WEIGHTS)
        self._controller: WaypointController | AntWaypointController | None = None
        self._goals: np.ndarray | None = None

    def reset(self, batch_size: int) -> None:
        if self._ant is not None:
            sampled = self.ant_actions == "sampled"
            rng = np.random.default_rng(self.seed) if sampled else None  # None: the mean
            self._controller = AntWaypointController(
                self.task, batch_size, self._ant, rng, lookahead=self.ant_lookahead
            )
        else:
            config = ControllerConfig(action_noise=0.0)
            self._controller = WaypointController(self.task, batch_size, config)
        self._goals = None

    def __call__(self, observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
        if self._controller is None or len(observations) != len(self._controller.planner.goal_xy):
            self.reset(len(observations))
        if self._goals is None or not np.array_equal(goals, self._goals):
            self._controller.reset(np.arange(len(goals)), np.asarray(goals, dtype=np.float64))
            self._goals = np.array(goals, copy=True)
        return self._controller(np.asarray(observations, dtype=np.float64))


class RandomPolicy:
    """Uniform random actions in [-1, 1]^A, seeded."""

    def __init__(self, seed: int = 0, action_dim: int = 2):
        self.rng = np.random.default_rng(seed)
        self.action_dim = action_dim

    def __call__(self, observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=(len(observations), self.action_dim))


def reference_policy(
    name: str,
    dataset: str,
    seed: int = 0,
    ant_weights=None,
    ant_lookahead: float = ANT_LOOKAHEAD,
    ant_actions: str = ANT_ORACLE_ACTIONS,
) -> Policy:
    """`oracle` or `random` for a dataset (the ant options: see OraclePolicy)."""
    if name == "oracle":
        return OraclePolicy(get_task(dataset), ant_weights, seed, ant_lookahead, ant_actions)
    if name == "random":
        return RandomPolicy(seed, get_task(dataset).action_dim)
    raise ValueError(f"unknown policy {name!r}; choose one of {', '.join(REFERENCE_POLICIES)}")
