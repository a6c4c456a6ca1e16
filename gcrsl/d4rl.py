"""D4RL's antmaze-v2 protocol (Table 1) in our frame: D4RL's xy, its start and goal noise,
its evaluation task and its normalized score.

Frame. D4RL puts the centre of cell (row, col) at ((col - 1) s, (row - 1) s), s = 4 m, the
reset cell (1, 1) at the origin (`maze_env.py`: blocks at j s - torso_x). The D4RL tasks of
gcrsl.mazes use the rows-reversed map, whose cell centres are D4RL's plus a constant
`offset`: (1.5 - W/2, 1.5 - H/2) s for an H x W map. So a D4RL observation becomes ours by
adding the offset to its xy (and to its goals); nothing else in the 29 numbers changes.

Noise, from `maze_env.py` (all in metres, s = 4):
- `_rowcol_to_xy(cell)` is the centre minus s/8 on each axis; with noise it adds
  U[0, s/4) - s/8;
- the goal sampler adds U[0, 0.5) s/4 to a noisy cell point and clips each coordinate at 0
  (D4RL's frame), so a goal lies in centre + [-1, 0.5) m, with mass at 0 on row 1 / col 1;
- a reset location (`_get_reset_location`, the diverse and play starts) is the cell point
  plus U[0, 0.5) s/2, clipped at 0;
- every reset adds U(-0.1, 0.1) to qpos and N(0, 0.1^2) to qvel (`AntEnv.reset_model`); the
  evaluation's start is the origin with that noise (`non_zero_reset=False`).
The evaluation redraws the goal every episode (`v2_resets`), ends an episode when the ant
is within 0.5 m of it, and scores 100 x the success rate (reference scores 0 and 1).
"""

from __future__ import annotations

import numpy as np

from gcrsl.mazes import D4RL_TASKS, MazeTask

RESET_NOISE = 0.1  # AntEnv.reset_model: U(-0.1, 0.1) on qpos, N(0, 0.1^2) on qvel


def check_d4rl_task(task: MazeTask) -> None:
    if task.protocol != "d4rl":
        raise ValueError(
            f"{task.name} is not a D4RL antmaze-v2 dataset; those are {', '.join(D4RL_TASKS)}"
        )


def offset(task: MazeTask) -> np.ndarray:
    """(2,) metres: our xy = D4RL's xy + offset, on a D4RL task's map."""
    check_d4rl_task(task)
    h, w = task.shape
    return np.array([1.5 - w / 2, 1.5 - h / 2]) * task.scale


def from_d4rl_xy(task: MazeTask, xy: np.ndarray) -> np.ndarray:
    """(..., 2) D4RL xy -> ours."""
    return np.asarray(xy, dtype=np.float64) + offset(task)


def to_d4rl_xy(task: MazeTask, xy: np.ndarray) -> np.ndarray:
    """(..., 2) our xy -> D4RL's."""
    return np.asarray(xy, dtype=np.float64) - offset(task)


def _cell_points(task: MazeTask, cells: np.ndarray) -> np.ndarray:
    """D4RL's `_rowcol_to_xy` without noise, in D4RL's frame: (k, 2) cells -> (k, 2) xy."""
    return to_d4rl_xy(task, task.cell_to_xy(cells)) - task.scale / 8


def sample_goals(task: MazeTask, cells: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """D4RL's goal sampler at our cells (k, 2): (k, 2) goal xy in our frame."""
    cells = np.asarray(cells).reshape(-1, 2)
    s, k = task.scale, len(cells)
    xy = _cell_points(task, cells) + rng.uniform(0, s / 4, size=(k, 2)) - s / 8
    xy = np.maximum(xy + rng.uniform(0, 0.5, size=(k, 2)) * s / 4, 0.0)
    return from_d4rl_xy(task, xy)


def sample_starts(task: MazeTask, cells: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """D4RL's reset location at our cells (k, 2): (k, 2) start xy in our frame."""
    cells = np.asarray(cells).reshape(-1, 2)
    s, k = task.scale, len(cells)
    xy = np.maximum(_cell_points(task, cells) + rng.uniform(0, 0.5, size=(k, 2)) * s / 2, 0.0)
    return from_d4rl_xy(task, xy)


def reset_noise(
    n: int, nq: int, nv: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """AntEnv.reset_model's noise for n ants: qpos offsets (n, nq), qvel (n, nv)."""
    qpos = rng.uniform(-RESET_NOISE, RESET_NOISE, size=(n, nq))
    qvel = rng.normal(0.0, RESET_NOISE, size=(n, nv))
    return qpos, qvel


def evaluation_goals(task: MazeTask, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) goals of n evaluation episodes: the goal sampler at the evaluation goal cell."""
    check_d4rl_task(task)
    (pair,) = task.test_pairs
    return sample_goals(task, np.repeat([pair.goal], n, axis=0), rng)


def normalized_score(success_rate: float) -> float:
    """D4RL's normalized score of an antmaze policy: 100 (return - 0) / (1 - 0), and an
    evaluation episode's return is 1 on success (it ends there), else 0."""
    return 100.0 * float(success_rate)
