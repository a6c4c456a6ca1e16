"""The waypoint controllers that collect the data and, without noise, are the oracles.

One planner for both robots picks the point each episode heads for (the next cell centre
on the shortest path to the goal cell, the exact goal once in it); the point follows it
with a PD law and Gaussian action noise, the ant with the goal-reaching ant policy, its
own Gaussian sampled and no noise added (the reference added none either).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcrsl.mazes import MazeTask
from gcrsl.planner import next_cell_table


@dataclass(frozen=True)
class ControllerConfig:
    kp: float = 10.0  # proportional gain, action units per metre
    kd: float = 1.0  # derivative gain, action units per (m/s)
    waypoint_radius: float = 0.1  # metres; a waypoint cell centre within this counts as reached
    action_noise: float = 0.5  # std of Gaussian noise added to the action, then clipped


ANT_WAYPOINT_RADIUS = 0.45  # metres; the reference ant's waypoint threshold


class WaypointPlanner:
    """Batched planner: heads for the centre of the next cell on the shortest path to the
    goal cell, and for the exact goal once in the goal cell.

    A slot re-plans from its current cell when it has left the planned path (a noisy push
    into another cell); otherwise it keeps its waypoint until within `waypoint_radius`.
    """

    def __init__(self, task: MazeTask, n: int, waypoint_radius: float):
        self.task = task
        self.waypoint_radius = waypoint_radius
        self.table = next_cell_table(task)
        h, w = task.shape
        cells = np.stack(np.divmod(np.arange(h * w), w), axis=-1)
        self.centres = task.cell_to_xy(cells)  # (H*W, 2)
        self.goal_xy = np.zeros((n, 2))
        self.goal_cell = np.zeros(n, dtype=np.int64)
        self.waypoint = np.full(n, -1, dtype=np.int64)

    def reset(self, slots: np.ndarray, goals: np.ndarray) -> None:
        """Give slots new goals (k, 2) metres; their waypoints are planned on the next call."""
        self.goal_xy[slots] = goals
        self.goal_cell[slots] = self.task.cell_index(self.task.xy_to_cell(goals))
        self.waypoint[slots] = -1

    def targets(self, xy: np.ndarray) -> np.ndarray:
        """Where each slot heads now: (n, 2) metres, for positions xy (n, 2)."""
        table, goal_cell = self.table, self.goal_cell
        cell = self.task.cell_index(self.task.xy_to_cell(xy))
        planned = table[goal_cell, cell]
        waypoint = self.waypoint
        off_path = (waypoint < 0) | ((cell != waypoint) & (planned != waypoint))
        waypoint = np.where(off_path, planned, waypoint)
        at_goal = waypoint == goal_cell
        reached = ~at_goal & (
            np.linalg.norm(xy - self.centres[waypoint], axis=-1) <= self.waypoint_radius
        )
        waypoint = np.where(reached, table[goal_cell, waypoint], waypoint)
        self.waypoint = waypoint
        return np.where((waypoint == goal_cell)[:, None], self.goal_xy, self.centres[waypoint])


class WaypointController:
    """The point's controller: the planner's target, a PD law, and optional action noise."""

    def __init__(
        self,
        task: MazeTask,
        n: int,
        config: ControllerConfig = ControllerConfig(),
        rng: np.random.Generator | None = None,
    ):
        if config.action_noise > 0 and rng is None:
            raise ValueError("a noisy controller needs an rng")
        self.config = config
        self.rng = rng
        self.planner = WaypointPlanner(task, n, config.waypoint_radius)

    def reset(self, slots: np.ndarray, goals: np.ndarray) -> None:
        self.planner.reset(slots, goals)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions (n, 2) in [-1, 1] for observations (n, 4) = (x, y, vx, vy)."""
        xy, vel = obs[:, :2], obs[:, 2:4]
        target = self.planner.targets(xy)
        action = np.clip(self.config.kp * (target - xy) - self.config.kd * vel, -1.0, 1.0)
        if self.config.action_noise > 0:
            noise = self.rng.normal(0.0, self.config.action_noise, size=action.shape)
            action = np.clip(action + noise, -1.0, 1.0)
        return action


class AntWaypointController:
    """The ant's controller: the planner's target, walked to by the goal-reaching policy."""

    def __init__(self, task: MazeTask, n: int, policy, rng: np.random.Generator | None = None):
        self.policy = policy  # gcrsl.ant_policy.AntPolicy: act(obs (n, 29), targets (n, 2), rng)
        self.rng = rng  # samples the policy's Gaussian; None: its mean action
        self.planner = WaypointPlanner(task, n, ANT_WAYPOINT_RADIUS)

    def reset(self, slots: np.ndarray, goals: np.ndarray) -> None:
        self.planner.reset(slots, goals)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Torques (n, 8) in [-1, 1] for ant observations (n, 29)."""
        return self.policy.act(obs, self.planner.targets(obs[:, :2]), self.rng)
