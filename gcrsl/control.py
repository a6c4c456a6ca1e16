"""The waypoint controllers that collect the data and, without noise, are the oracles.

One planner picks the point each episode heads for (the next cell centre on the shortest
path to the goal cell, the exact goal once in it); the point follows it with a PD law and
Gaussian action noise, the ant with the goal-reaching ant policy, its own Gaussian sampled
and no noise added (the reference added none either). The ant can instead follow a pursuit
point a fixed distance ahead along the same path (`PursuitPlanner`, the default for the
ant): our walker, trained to reach points in the open, walks the test pairs faster and more
often to the goal that way than through the reference's waypoints (docs/datasets.md, *The
oracle's path rule*).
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
ANT_LOOKAHEAD = 1.0  # metres ahead on the path the ant heads for (0: the reference's waypoints)
ANT_ACTIONS = ("sampled", "mean")  # how the ant policy acts: sample its Gaussian, or tanh(mean)
# The oracle is the collection controller without its action noise: the point's PD law
# without the added Gaussian, the ant's policy with its mean action instead of a sample.
ANT_ORACLE_ACTIONS = "mean"


def check_ant_lookahead(lookahead: float) -> None:
    """The one-line error for a bad ant lookahead (negative or NaN), before any compute."""
    if not lookahead >= 0:
        raise ValueError(f"ant_lookahead must be >= 0 metres (0: waypoints), got {lookahead}")


def check_ant_actions(actions: str) -> None:
    """The one-line error for an unknown way for the ant policy to act, before any compute."""
    if actions not in ANT_ACTIONS:
        raise ValueError(f"ant_actions must be one of {', '.join(ANT_ACTIONS)}, got {actions!r}")


class _PathPlanner:
    """What both planners keep: the maze's next-cell table, its cell centres, and each
    slot's goal (point and cell)."""

    def __init__(self, task: MazeTask, n: int):
        self.task = task
        self.table = next_cell_table(task)
        h, w = task.shape
        cells = np.stack(np.divmod(np.arange(h * w), w), axis=-1)
        self.centres = task.cell_to_xy(cells)  # (H*W, 2)
        self.goal_xy = np.zeros((n, 2))
        self.goal_cell = np.zeros(n, dtype=np.int64)

    def _set_goals(self, slots: np.ndarray, goals: np.ndarray) -> None:
        self.goal_xy[slots] = goals
        self.goal_cell[slots] = self.task.cell_index(self.task.xy_to_cell(goals))


class WaypointPlanner(_PathPlanner):
    """Batched planner: heads for the centre of the next cell on the shortest path to the
    goal cell, and for the exact goal once in the goal cell.

    A slot re-plans from its current cell when it has left the planned path (a noisy push
    into another cell); otherwise it keeps its waypoint until within `waypoint_radius`.
    """

    def __init__(self, task: MazeTask, n: int, waypoint_radius: float):
        super().__init__(task, n)
        self.waypoint_radius = waypoint_radius
        self.waypoint = np.full(n, -1, dtype=np.int64)

    def reset(self, slots: np.ndarray, goals: np.ndarray) -> None:
        """Give slots new goals (k, 2) metres; their waypoints are planned on the next call."""
        self._set_goals(slots, goals)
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


class PursuitPlanner(_PathPlanner):
    """Batched planner: heads for the point `lookahead` metres ahead along the planned path,
    and for the exact goal once in the goal cell.

    The path is the polyline from the robot's current cell centre through the next cell
    centres to the goal; the distance is measured from the robot's projection onto its first
    segment, so the point moves on smoothly as the robot walks, and cuts each corner by up to
    `lookahead`/2 m. It re-plans from the current cell at every step (no waypoint state),
    except that a robot whose centre is in a wall cell keeps the last free cell it was in.
    """

    def __init__(self, task: MazeTask, n: int, lookahead: float):
        if lookahead <= 0:
            raise ValueError(f"lookahead must be > 0 metres, got {lookahead}")
        super().__init__(task, n)
        self.lookahead = lookahead
        self.free = ~task.walls.ravel()
        self.cells_ahead = int(np.ceil(lookahead / task.scale)) + 1  # path points past the first
        self.cell = np.full(n, -1, dtype=np.int64)  # last free cell, -1 before the first call

    def reset(self, slots: np.ndarray, goals: np.ndarray) -> None:
        """Give slots new goals (k, 2) metres."""
        self._set_goals(slots, goals)
        self.cell[slots] = -1

    def targets(self, xy: np.ndarray) -> np.ndarray:
        """Where each slot heads now: (n, 2) metres, for positions xy (n, 2)."""
        table, goal_cell = self.table, self.goal_cell
        cell = self.task.cell_index(self.task.xy_to_cell(xy))
        cell = np.where(self.free[cell] | (self.cell < 0), cell, self.cell)
        self.cell = cell
        points, c = [self.centres[cell]], cell  # the path as (n, 2) points, cell by cell
        for _ in range(self.cells_ahead):
            c = table[goal_cell, c]
            points.append(np.where((c == goal_cell)[:, None], self.goal_xy, self.centres[c]))
        a, b = points[0], points[1]
        ab = b - a
        t = np.einsum("ij,ij->i", xy - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        position = a + np.clip(t, 0.0, 1.0)[:, None] * ab  # the projection onto the first segment
        left = np.full(len(xy), self.lookahead)  # metres still to walk along the path
        target = position
        for point in points[1:]:
            step = point - position
            length = np.linalg.norm(step, axis=-1)
            ends_here = (left > 0) & (length >= left)
            fraction = np.where(ends_here, left / np.maximum(length, 1e-12), 1.0)
            target = np.where((left > 0)[:, None], position + fraction[:, None] * step, target)
            left = np.where(ends_here, 0.0, left - length)
            position = point
        return np.where((cell == goal_cell)[:, None], self.goal_xy, target)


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
    """The ant's controller: the planner's target, walked to by the goal-reaching policy.

    `lookahead` > 0 metres heads for the pursuit point that far ahead along the path; 0 for
    the reference's cell-centre waypoints (reached within ANT_WAYPOINT_RADIUS)."""

    def __init__(
        self,
        task: MazeTask,
        n: int,
        policy,
        rng: np.random.Generator | None = None,
        lookahead: float = ANT_LOOKAHEAD,
    ):
        check_ant_lookahead(lookahead)
        self.policy = policy  # gcrsl.ant.policy.AntPolicy: act(obs (n, 29), targets (n, 2), rng)
        self.rng = rng  # samples the policy's Gaussian; None: its mean action
        self.planner: WaypointPlanner | PursuitPlanner = (
            PursuitPlanner(task, n, lookahead)
            if lookahead > 0
            else WaypointPlanner(task, n, ANT_WAYPOINT_RADIUS)
        )

    def reset(self, slots: np.ndarray, goals: np.ndarray) -> None:
        self.planner.reset(slots, goals)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Torques (n, 8) in [-1, 1] for ant observations (n, 29)."""
        return self.policy.act(obs, self.planner.targets(obs[:, :2]), self.rng)
