"""Collect one of D4RL's antmaze-v2 datasets by its protocol, with our walker and planner.

D4RL (`scripts/generation/generate_ant_maze_datasets.py`, `relabel_antmaze_rewards.py`):
episodes of 1000 steps that do not end at the goal; a new episode when time runs out or the
ant's torso leaves z in [0.2, 1.0]; each episode draws its start and goal by the dataset's
rule (gcrsl.mazes._d4rl_task, gcrsl.d4rl for the noise) and walks to the goal along the
planner's path, staying there once reached; actions are the walker's own Gaussian plus
N(0, 0.2^2), clipped to [-1, 1]. Rewards are relabelled against one evaluation target, drawn
once per dataset by the evaluation's goal sampler: 1 where the next xy is within 0.5 m.

Ours differs from D4RL's in the walker (our goal-reaching policy, gcrsl/ant, not D4RL's SAC
checkpoint), the planner's target (a pursuit point `lookahead` metres along the path, not
the next cell's noisy corner) and the simulator (gymnasium-robotics' ant: 50 ms steps at
gear 150, where D4RL's takes 100 ms steps at +-30); docs/datasets.md measures what follows.

Episodes run in lockstep in rounds of BATCH, or of as many as the transitions still wanted
need were none to fall (so a short collection is quick, and is not the prefix of a longer
one). The file holds the rounds' episodes in order, the fewest whose lengths sum to at least
the requested transitions. Same seed and size, same bytes.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gcrsl.ant.policy import SHIPPED_WEIGHTS, AntPolicy
from gcrsl.control import ANT_LOOKAHEAD, AntWaypointController
from gcrsl.d4rl import (
    RESET_NOISE,
    check_d4rl_task,
    evaluation_goals,
    reset_noise,
    sample_goals,
    sample_starts,
)
from gcrsl.mazes import MazeTask
from gcrsl.sim import make_maze_batch

GENERATOR_VERSION = 1
BATCH = 64  # episodes simulated together; part of the generator (changes the bytes)
EPISODE_STEPS = 1000  # D4RL's max_episode_steps, in our 50 ms steps (docs/datasets.md)
ACTION_NOISE = 0.2  # std of D4RL's Gaussian action noise (--noisy)
HEALTHY_Z = (0.2, 1.0)  # D4RL's AntEnv: an episode ends when the torso leaves this band


def episode_tasks(
    task: MazeTask, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal xy (n, 2) of n episodes by the dataset's rule. The umaze dataset
    starts at the reset cell's centre (moved by the reset noise), as D4RL's fixed reset
    does; the others at D4RL's reset location in a cell drawn from the region's starts."""
    (region,) = task.regions
    start_cells = np.array(region.starts)[rng.integers(len(region.starts), size=n)]
    goal_cells = np.array(region.goals)[rng.integers(len(region.goals), size=n)]
    if task.name == "antmaze-v2-umaze":
        starts = task.cell_to_xy(start_cells) + rng.uniform(-RESET_NOISE, RESET_NOISE, (n, 2))
    else:
        starts = sample_starts(task, start_cells, rng)
    return starts, sample_goals(task, goal_cells, rng)


def evaluation_target(task: MazeTask, seed: int) -> np.ndarray:
    """(2,) the one goal this dataset's rewards are relabelled against (our frame)."""
    return evaluation_goals(task, 1, np.random.default_rng([seed, 2]))[0]


def collect_d4rl_columns(
    task: MazeTask,
    transitions: int,
    seed: int,
    progress: bool = True,
    ant_weights: Path | str | None = None,
    ant_lookahead: float = ANT_LOOKAHEAD,
    episode_steps: int = EPISODE_STEPS,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Simulate; return the dataset's numpy columns (datasets.dataset_table's arguments,
    `rewards` included) and the evaluation target (2,) the rewards are relative to."""
    check_d4rl_task(task)
    rng = np.random.default_rng(seed)
    target = evaluation_target(task, seed)
    size = min(BATCH, -(-transitions // episode_steps))  # slots: the largest round
    sims = make_maze_batch(task, size)
    policy = AntPolicy.load(ant_weights or SHIPPED_WEIGHTS)
    controller = AntWaypointController(task, size, policy, rng=rng, lookahead=ant_lookahead)
    columns: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "act", "next", "goal")}
    lengths: list[int] = []
    rows = 0
    bar = tqdm(total=transitions, desc=f"collect {task.name}", unit="tr", disable=not progress)
    while rows < transitions:
        # a round runs no more episodes than the rest needs, were none to fall
        n = min(size, -(-(transitions - rows) // episode_steps))
        starts, goals = episode_tasks(task, n, rng)
        slots = np.arange(n)
        sims.reset(slots, starts, noise=reset_noise(n, *sims.dims, rng))
        controller.reset(slots, goals)
        alive = np.arange(size) < n
        length = np.zeros(size, dtype=np.int64)
        obs_log, act_log, next_log = [], [], []
        for _ in range(episode_steps):
            obs = sims.obs.copy()
            noise = rng.normal(0.0, ACTION_NOISE, size=(size, task.action_dim))
            action = np.clip(controller(obs) + noise, -1.0, 1.0)
            nxt = sims.step(action, alive).copy()
            obs_log.append(obs)
            act_log.append(action)
            next_log.append(nxt)
            length[alive] += 1
            z = nxt[:, 2]
            alive &= (z >= HEALTHY_Z[0]) & (z <= HEALTHY_Z[1])
            if not alive.any():
                break
        obs_all, act_all, next_all = map(np.stack, (obs_log, act_log, next_log))  # (T, B, .)
        for k in range(n):
            if rows >= transitions:
                break
            t = length[k]
            columns["obs"].append(obs_all[:t, k])
            columns["act"].append(act_all[:t, k])
            columns["next"].append(next_all[:t, k])
            columns["goal"].append(np.repeat(goals[k : k + 1], t, axis=0))
            lengths.append(int(t))
            rows += int(t)
            bar.update(min(int(t), transitions - bar.n))
    bar.close()
    sims.close()
    lengths_arr = np.array(lengths)
    episode_ids = np.repeat(np.arange(len(lengths)), lengths_arr)
    steps = np.arange(len(episode_ids)) - np.repeat(np.cumsum(lengths_arr) - lengths_arr, lengths)
    next_obs = np.concatenate(columns["next"])
    rewards = np.linalg.norm(next_obs[:, :2] - target, axis=-1) <= task.success_radius
    return {
        "episode_ids": episode_ids,
        "steps": steps,
        "observations": np.concatenate(columns["obs"]),
        "actions": np.concatenate(columns["act"]),
        "next_observations": next_obs,
        "desired_goals": np.concatenate(columns["goal"]),
        "terminals": np.zeros(len(episode_ids), dtype=bool),
        "regions": np.zeros(len(episode_ids), dtype=np.int64),
        "rewards": rewards.astype(np.float32),
    }, target


def d4rl_parameters(
    target: np.ndarray,
    ant_weights: Path | str | None,
    ant_lookahead: float,
    episode_steps: int,
) -> dict:
    """The metadata `parameters` of a D4RL collection: how it was made, for the record."""
    weights = Path(ant_weights) if ant_weights else SHIPPED_WEIGHTS
    return {
        "protocol": "d4rl",
        "batch": BATCH,
        "episode_steps": episode_steps,
        "healthy_z": list(HEALTHY_Z),
        "evaluation_target": [float(v) for v in target],  # our frame, metres
        "controller": {
            "ant_policy_sha256": hashlib.sha256(weights.read_bytes()).hexdigest(),
            "lookahead": ant_lookahead,
            "actions": "sampled",
            "action_noise": ACTION_NOISE,
        },
        "success_radius": 0.5,
    }
