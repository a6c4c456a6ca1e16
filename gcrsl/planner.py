"""Grid value iteration: the shortest-path planner behind data collection and the oracle."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from gcrsl.mazes import MazeTask

MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))  # up, down, left, right; ties go to the first
DISCOUNT = 0.99


def value_iteration(task: MazeTask, goal: tuple[int, int], tol: float = 1e-9) -> np.ndarray:
    """Optimal values V (H, W) for reaching `goal`: reward 1 on entering it, then absorbing.

    Walls and unreachable cells get -inf. A move into a wall leaves the agent in place.
    """
    h, w = task.shape
    free = ~task.walls
    successors = _successors(task)  # (4, H*W) flat index after each move
    goal_idx = goal[0] * w + goal[1]
    reward = np.zeros((4, h * w))
    reward[successors == goal_idx] = 1.0
    values = np.zeros(h * w)
    for _ in range(10 * h * w):
        q = reward + DISCOUNT * values[successors]
        new = q.max(axis=0)
        new[goal_idx] = 0.0  # the episode ends on entering the goal
        new[~free.ravel()] = 0.0
        if np.max(np.abs(new - values)) < tol:
            values = new
            break
        values = new
    out = values.reshape(h, w)
    reachable = _reachable(task, goal)
    out = np.where(reachable, out, -np.inf)
    out[goal] = 1.0 / DISCOUNT  # the goal ranks above every neighbour
    return out


@lru_cache(maxsize=16)
def next_cell_table(task: MazeTask) -> np.ndarray:
    """(H*W goals, H*W cells) int64: flat index of the next cell on the path to each goal.

    table[g, c] == g at the goal itself; unreachable or wall entries hold c (stay put).
    """
    h, w = task.shape
    n = h * w
    successors = _successors(task)
    table = np.tile(np.arange(n), (n, 1))
    for goal in task.free_cells:
        values = value_iteration(task, goal).ravel()
        g = goal[0] * w + goal[1]
        best = np.argmax(values[successors], axis=0)  # first move wins ties
        nxt = successors[best, np.arange(n)]
        ok = np.isfinite(values) & (values[nxt] > values)
        table[g] = np.where(ok, nxt, np.arange(n))
        table[g, g] = g
    table.setflags(write=False)
    return table


def shortest_path(task: MazeTask, start: tuple[int, int], goal: tuple[int, int]) -> list:
    """Cells from start to goal (both included) following the planner."""
    h, w = task.shape
    table = next_cell_table(task)
    g = goal[0] * w + goal[1]
    c = start[0] * w + start[1]
    path = [start]
    for _ in range(h * w):
        if c == g:
            return path
        nxt = int(table[g, c])
        if nxt == c:
            raise ValueError(f"{task.name}: no path from {start} to {goal}")
        c = nxt
        path.append((c // w, c % w))
    raise RuntimeError("planner loop did not terminate")


def _successors(task: MazeTask) -> np.ndarray:
    h, w = task.shape
    rows, cols = np.divmod(np.arange(h * w), w)
    out = np.empty((4, h * w), dtype=np.int64)
    for k, (dr, dc) in enumerate(MOVES):
        r2 = np.clip(rows + dr, 0, h - 1)
        c2 = np.clip(cols + dc, 0, w - 1)
        blocked = task.walls[r2, c2]
        out[k] = np.where(blocked, rows * w + cols, r2 * w + c2)
    return out


def _reachable(task: MazeTask, goal: tuple[int, int]) -> np.ndarray:
    seen = np.zeros(task.shape, dtype=bool)
    stack = [goal]
    seen[goal] = True
    while stack:
        r, c = stack.pop()
        for dr, dc in MOVES:
            nb = (r + dr, c + dc)
            if task.is_free(nb) and not seen[nb]:
                seen[nb] = True
                stack.append(nb)
    return seen
