"""The training arena as SAC sees it: `envs` ants stepped together as one stable-baselines3
VecEnv (AntReachingVecEnv), with the targets they walk to (`next_targets`, `next_goals`)
and the reward of gcrsl.ant.training's `train_ant_policy`."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from gcrsl.ant.policy import (
    ACTION_DIM,
    ARENA,
    INPUT_DIM,
    AntTrainingConfig,
    ReachingTask,
    fallen,
    policy_input,
    sample_trials,
)
from gcrsl.control import PursuitPlanner
from gcrsl.mazes import POSITION_NOISE, SUCCESS_RADIUS
from gcrsl.sim import AntMazeBatch

EPISODE_STEPS = 500  # 25 s: several targets per episode
TRAIN_TARGETS = ReachingTask(start_radius=4.0, distance=(1.0, 6.0), steps=EPISODE_STEPS)
ARENA_KEEP = 10.0  # m from the arena's centre that point targets stay within (not path goals)


class AntReachingVecEnv(VecEnv):
    """`envs` ants in the arena as one stable-baselines3 VecEnv (observations: policy_input)."""

    def __init__(self, envs: int, seed: int, reward: AntTrainingConfig | None = None):
        """`reward`: the config whose reward weights apply (default: AntTrainingConfig())."""
        self.reward = reward or AntTrainingConfig()
        self.render_mode = None  # VecEnv asks; these ants are not rendered
        box = spaces.Box(-np.inf, np.inf, shape=(INPUT_DIM,), dtype=np.float32)
        super().__init__(envs, box, spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32))
        self.rng = np.random.default_rng(seed)
        self.sims = AntMazeBatch(ARENA, envs)
        self.targets = np.zeros((envs, 2))
        self.steps = np.zeros(envs, dtype=np.int64)
        self.distance = np.zeros(envs)
        self.actions = np.zeros((envs, ACTION_DIM))
        self.stats = {"reached": 0, "fell": 0, "timed_out": 0}  # counts, for the curve
        self.paths = self.reward.targets == "paths"
        self.goals = np.zeros((envs, 2))  # paths: where each ant's cell path ends
        self.planner = PursuitPlanner(ARENA, envs, self.reward.path_lookahead)

    def _start(self, slots: np.ndarray) -> None:
        starts, yaw, targets = sample_trials(len(slots), TRAIN_TARGETS, self.rng)
        self.sims.reset(slots, starts, yaw)
        if self.paths:
            self._new_goals(slots, starts)
            self.targets[slots] = self.planner.targets(self.sims.obs[:, :2])[slots]
        else:
            self.targets[slots] = targets
        self.steps[slots] = 0
        self.distance[slots] = np.linalg.norm(self.targets[slots] - starts, axis=1)

    def _new_goals(self, slots: np.ndarray, xy: np.ndarray) -> None:
        """paths: new goals for `slots`, whose ants stand at xy (k, 2); the caller then takes
        the planner's points."""
        self.goals[slots] = next_goals(xy, self.rng)
        self.planner.reset(slots, self.goals[slots])

    def reset(self) -> np.ndarray:
        self._start(np.arange(self.num_envs))
        return policy_input(self.sims.obs, self.targets)

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions, dtype=np.float64)

    def step_wait(self):
        before = self.sims.obs[:, :2].copy()
        obs = self.sims.step(self.actions)
        self.steps += 1
        weights = self.reward
        if self.paths:
            aim = self.targets - before  # the point each ant walked to in this step
            aim /= np.maximum(np.linalg.norm(aim, axis=1, keepdims=True), 1e-9)
            reward = weights.progress_reward * np.einsum("ij,ij->i", obs[:, :2] - before, aim)
            reached = np.linalg.norm(self.goals - obs[:, :2], axis=1) <= SUCCESS_RADIUS
            if reached.any():  # a new goal from where the ant stands
                self._new_goals(np.flatnonzero(reached), obs[reached, :2])
            self.targets = self.planner.targets(obs[:, :2])
            distance = np.linalg.norm(self.targets - obs[:, :2], axis=1)
        else:
            distance = np.linalg.norm(self.targets - obs[:, :2], axis=1)
            reward = weights.progress_reward * (self.distance - distance)
            reached = distance <= SUCCESS_RADIUS
            if reached.any():  # a new target from where the ant stands
                slots = np.flatnonzero(reached)
                self.targets[slots] = next_targets(obs[slots, :2], self.rng)
                distance[slots] = np.linalg.norm(self.targets[slots] - obs[slots, :2], axis=1)
        reward -= weights.ctrl_cost * np.square(self.actions).sum(axis=1)
        reward += weights.reach_bonus * reached
        self.distance = distance
        terminated = fallen(obs)
        reward += weights.healthy_reward * ~terminated
        reward -= weights.fall_penalty * terminated
        truncated = ~terminated & (self.steps >= EPISODE_STEPS)
        out = policy_input(obs, self.targets)
        self.stats["reached"] += int(reached.sum())
        self.stats["fell"] += int(terminated.sum())
        self.stats["timed_out"] += int(truncated.sum())
        infos: list[dict[str, Any]] = [{"reached": bool(r)} for r in reached]
        done = terminated | truncated
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = out[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i])
            self._start(np.flatnonzero(done))
            out[done] = policy_input(self.sims.obs[done], self.targets[done])
        return out, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.sims.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * self.num_envs

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        raise NotImplementedError(f"AntReachingVecEnv has no per-env {method_name}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * self.num_envs


def next_targets(xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Targets (k, 2) 1-6 m from ants at xy (k, 2), turned back towards the centre when
    they would leave ARENA_KEEP (the arena's walls are 14 m out)."""
    d = rng.uniform(*TRAIN_TARGETS.distance, size=len(xy))
    b = rng.uniform(0, 2 * np.pi, size=len(xy))
    offset = np.stack([d * np.cos(b), d * np.sin(b)], axis=1)
    out = xy + offset
    far = np.linalg.norm(out, axis=1) > ARENA_KEEP
    out[far] = xy[far] - offset[far]
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(norm > ARENA_KEEP, out * ARENA_KEEP / np.maximum(norm, 1e-9), out)


def next_goals(xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """paths: goals (k, 2) for ants at xy (k, 2): the centre of a random free arena cell
    other than the ant's own, moved by up to POSITION_NOISE cells on each axis."""
    free = np.array(ARENA.free_cells)
    position_of = np.full(ARENA.walls.size, -1)  # flat cell index -> place in `free`
    position_of[ARENA.cell_index(free)] = np.arange(len(free))
    position = position_of[ARENA.cell_index(ARENA.xy_to_cell(xy))]  # -1: not a free cell
    choice = rng.integers(0, len(free) - 1, size=len(xy))
    # skip the ant's own cell: draw among the others by shifting past it
    choice = np.where((position >= 0) & (choice >= position), choice + 1, choice)
    noise = rng.uniform(-POSITION_NOISE, POSITION_NOISE, size=(len(xy), 2)) * ARENA.scale
    return ARENA.cell_to_xy(free[choice]) + noise
