"""Batches of PointMaze and AntMaze simulations stepped in lockstep.

The MuJoCo model is the one gymnasium-robotics' maze env builds for the layout (walls
included); each slot has its own MjData. `step` reproduces the env's step exactly, which
tests/test_sim.py checks against the gymnasium envs, without the envs' per-step overhead:

- point: action clipped to [-1, 1], velocity clipped to [-5, 5] before one physics step
  (PointEnv.step);
- ant: the torques as given (the actuators' ctrlrange clamps them to [-1, 1]), five
  physics steps of 10 ms (AntEnv's frame_skip), observation qpos then qvel, xy first.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gcrsl.mazes import MazeTask

MAX_SPEED = 5.0  # m/s, PointEnv's velocity clip
ANT_FRAME_SKIP = 5  # physics steps of 10 ms per ant env step (gymnasium's AntEnv)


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


def make_ant_maze_env(task: MazeTask):
    """The gymnasium-robotics AntMazeEnv (v5) for an ant task, episodic, with the 29-wide
    observation of `ROBOT_DIMS` (no contact forces, as in AntMaze v4 and the stitching data)."""
    if task.robot != "ant":
        raise ValueError(f"{task.name}: not an ant task")
    from gymnasium_robotics.envs.maze.ant_maze_v5 import AntMazeEnv  # after gcrsl.mazes

    return AntMazeEnv(
        maze_map=[list(row) for row in task.layout],
        continuing_task=False,
        include_cfrc_ext_in_observation=False,
    )


class AntMazeBatch:
    """n independent ants in one maze. Observations (n, 29): x, y, torso z, orientation
    quaternion (w, x, y, z), 8 joint angles (rad), then the 14 velocities (qvel)."""

    def __init__(self, task: MazeTask, n: int):
        self.task = task
        self.n = n
        self._env = make_ant_maze_env(task)  # owns the model and its temp XML
        self.model = self._env.ant_env.model
        self.init_qpos = self._env.ant_env.init_qpos.copy()  # standing pose, xy overwritten
        self.datas = [mujoco.MjData(self.model) for _ in range(n)]
        self.obs = np.zeros((n, self.model.nq + self.model.nv), dtype=np.float64)

    def reset(
        self,
        slots: np.ndarray,
        xy: np.ndarray,
        yaw: np.ndarray | None = None,
        noise: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Stand slots at xy (k, 2) metres in the initial pose, at rest (AntMazeEnv.reset
        with its zero reset noise), facing +x or turned by `yaw` (k,) radians. `noise`:
        (qpos (k, nq), qvel (k, nv)) added to the pose but xy, and the velocities, as
        D4RL's AntEnv.reset_model does (gcrsl.d4rl.reset_noise)."""
        slots = np.asarray(slots).tolist()
        yaw = np.zeros(len(slots)) if yaw is None else np.asarray(yaw, dtype=np.float64)
        for k, (slot, pos, turn) in enumerate(zip(slots, np.asarray(xy), yaw, strict=True)):
            data = self.datas[slot]
            mujoco.mj_resetData(self.model, data)
            data.qpos[:] = self.init_qpos
            data.qpos[:2] = pos
            if turn:  # the free joint's quaternion (w, x, y, z): a turn about z
                data.qpos[3:7] = (np.cos(turn / 2), 0.0, 0.0, np.sin(turn / 2))
            data.qvel[:] = 0.0
            if noise is not None:  # mujoco normalises the quaternion, as mujoco-py did
                data.qpos[2:] += noise[0][k, 2:]
                data.qvel[:] += noise[1][k]
            mujoco.mj_forward(self.model, data)
            self._observe(slot)

    @property
    def dims(self) -> tuple[int, int]:
        """(nq, nv): 15 and 14."""
        return self.model.nq, self.model.nv

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Advance active slots by one env step (50 ms). actions: (n, 8). Returns obs."""
        model = self.model
        slots = range(self.n) if active is None else np.flatnonzero(active).tolist()
        for i in slots:
            data = self.datas[i]
            data.ctrl[:] = actions[i]
            mujoco.mj_step(model, data, nstep=ANT_FRAME_SKIP)
            self._observe(i)
        return self.obs

    def _observe(self, slot: int) -> None:
        data, nq = self.datas[slot], self.model.nq
        self.obs[slot, :nq] = data.qpos
        self.obs[slot, nq:] = data.qvel

    def close(self) -> None:
        self._env.close()


def make_maze_batch(task: MazeTask, n: int) -> PointMazeBatch | AntMazeBatch:
    """The batch simulator of the task's robot."""
    return AntMazeBatch(task, n) if task.robot == "ant" else PointMazeBatch(task, n)
