"""A batch of PointMaze simulations stepped in lockstep.

The MuJoCo model is the one gymnasium-robotics' PointMazeEnv builds for the layout (walls
included); each slot has its own MjData. `step` reproduces PointEnv.step exactly (action
clipped to [-1, 1], velocity clipped to [-5, 5] before the physics step), which
tests/test_sim.py checks against the gymnasium env, without the env's per-step overhead.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gcrsl.mazes import MazeTask

MAX_SPEED = 5.0  # m/s, PointEnv's velocity clip


def make_point_maze_env(task: MazeTask):
    """The gymnasium-robotics PointMazeEnv for a point task (episodic: ends at the goal)."""
    if task.robot != "point":
        raise ValueError(f"{task.name}: only the point robot can be simulated here")
    from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv  # after gcrsl.mazes

    return PointMazeEnv(maze_map=[list(row) for row in task.layout], continuing_task=False)


class PointMazeBatch:
    """n independent point-mass simulations in one maze. Observations are (x, y, vx, vy)."""

    def __init__(self, task: MazeTask, n: int):
        self.task = task
        self.n = n
        self._env = make_point_maze_env(task)  # owns the model and its temp XML
        self.model = self._env.point_env.model
        self.datas = [mujoco.MjData(self.model) for _ in range(n)]
        self.obs = np.zeros((n, 4), dtype=np.float64)

    def reset(self, slots: np.ndarray, xy: np.ndarray) -> None:
        """Place slots at xy (k, 2) metres with zero velocity."""
        for slot, pos in zip(np.asarray(slots).tolist(), np.asarray(xy), strict=True):
            data = self.datas[slot]
            mujoco.mj_resetData(self.model, data)
            data.qpos[:] = pos
            data.qvel[:] = 0.0
            mujoco.mj_forward(self.model, data)
            self.obs[slot, :2] = data.qpos
            self.obs[slot, 2:] = data.qvel

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Advance active slots by one env step (10 ms). actions: (n, 2). Returns obs (n, 4)."""
        actions = np.clip(actions, -1.0, 1.0)
        model, obs = self.model, self.obs
        slots = range(self.n) if active is None else np.flatnonzero(active).tolist()
        for i in slots:
            data = self.datas[i]
            np.clip(data.qvel, -MAX_SPEED, MAX_SPEED, out=data.qvel)
            data.ctrl[:] = actions[i]
            mujoco.mj_step(model, data)
            obs[i, :2] = data.qpos
            obs[i, 2:] = data.qvel
        return obs

    def close(self) -> None:
        self._env.close()
