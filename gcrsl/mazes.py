"""Maze layouts, cell <-> xy conversion, navigation regions, test and validation pairs.

This module is the one place that names maze cells. Layouts are gymnasium-robotics' own
(the D4RL maps); the regions and test pairs are those of the stitching benchmark of
Ghugare et al. (2024), see docs/datasets.md. The validation pairs are ours: stitching tasks
disjoint from the test pairs, on which variants, defaults and hyperparameters are chosen so
that the test pairs only ever score reported runs. Cells are (row, col) with 1 = wall.

Two protocols share the table: "stitching" (the benchmark above) and "d4rl", D4RL's six
antmaze-v2 datasets (Table 1) with their start and goal rules and their one evaluation task,
on the same maps with the rows reversed (the bottom of this file and gcrsl/d4rl.py say why).
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np

Cell = tuple[int, int]

ROBOT_SCALE: dict[str, float] = {"point": 1.0, "ant": 4.0}  # metres per cell
# (observation, action) widths. Point: x, y, vx, vy and a force in [-1, 1]^2. Ant: x, y, then
# AntMaze's own observation without contact forces (13 more qpos: torso z, orientation
# quaternion, 8 joint angles; 14 qvel), and 8 joint torques in [-1, 1].
ROBOT_DIMS: dict[str, tuple[int, int]] = {"point": (4, 2), "ant": (29, 8)}
SUCCESS_RADIUS = 0.45  # metres; goal reached when ||xy - goal|| <= this (both robots)
POSITION_NOISE = 0.25  # cells; uniform +-noise*scale on start and goal positions
PAIR_SETS = ("test", "validation")  # MazeTask.pairs: the reported tasks, the selection tasks
PROTOCOLS = ("stitching", "d4rl")  # MazeTask.protocol: how episodes start, end and succeed
D4RL_SUCCESS_RADIUS = 0.5  # metres; D4RL's sparse reward and its evaluation's success


@dataclass(frozen=True)
class Region:
    """A navigation region: an episode starts in one of `starts` and runs to one of `goals`."""

    starts: tuple[Cell, ...]
    goals: tuple[Cell, ...]


@dataclass(frozen=True)
class TestPair:
    """An evaluation task (start cell -> goal cell) that no collected episode contains."""

    start: Cell
    goal: Cell

    @property
    def label(self) -> str:
        """Stable metric-safe name, e.g. '7_1-to-7_4' for (7,1)->(7,4)."""
        return f"{self.start[0]}_{self.start[1]}-to-{self.goal[0]}_{self.goal[1]}"


@dataclass(frozen=True)
class MazeTask:
    """One robot in one maze: layout, scale, regions, test and validation pairs, horizon."""

    robot: str
    maze: str
    grid: str | tuple[tuple[int, ...], ...]  # gymnasium-robotics' map name, or the cells
    regions: tuple[Region, ...]
    test_pairs: tuple[TestPair, ...]
    horizon: int  # evaluation episode length, env steps
    validation_pairs: tuple[TestPair, ...] = ()  # selection tasks, disjoint from test_pairs
    protocol: str = "stitching"  # one of PROTOCOLS
    rows_reversed: bool = False  # the map's rows upside down (D4RL's drawing of the map)

    def pairs(self, kind: str) -> tuple[TestPair, ...]:
        """The evaluation pairs of `kind`: "test" (reported) or "validation" (selection)."""
        if kind == "test":
            return self.test_pairs
        if kind == "validation":
            if not self.validation_pairs:
                raise ValueError(
                    f"{self.name} has no validation pairs: D4RL's protocol has one evaluation "
                    "task, and its 'best score' selects on it (docs/reproduction.md, Table 1)"
                )
            return self.validation_pairs
        raise ValueError(f"pairs={kind!r} is not one of {', '.join(PAIR_SETS)}")

    @property
    def name(self) -> str:
        """The dataset name: '{robot}maze-{maze}', e.g. 'antmaze-medium', 'antmaze-v2-umaze'."""
        return f"{self.robot}maze-{self.maze}"

    @property
    def success_radius(self) -> float:
        """Metres: a goal is reached when ||xy - goal|| <= this."""
        return D4RL_SUCCESS_RADIUS if self.protocol == "d4rl" else SUCCESS_RADIUS

    @property
    def scale(self) -> float:
        return ROBOT_SCALE[self.robot]

    @property
    def obs_dim(self) -> int:
        """Width of an observation; its first two entries are always the xy position (m)."""
        return ROBOT_DIMS[self.robot][0]

    @property
    def action_dim(self) -> int:
        return ROBOT_DIMS[self.robot][1]

    @property
    def layout(self) -> tuple[tuple[int, ...], ...]:
        """(H, W) cells, 1 = wall: gymnasium-robotics' map (its goal/reset marks are free),
        upside down where `rows_reversed`."""
        layout = _layout(self.grid) if isinstance(self.grid, str) else self.grid
        return layout[::-1] if self.rows_reversed else layout

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.layout), len(self.layout[0])

    @cached_property
    def walls(self) -> np.ndarray:
        """(H, W) bool, True on wall cells."""
        return np.asarray(self.layout, dtype=np.int64) == 1

    @cached_property
    def free_cells(self) -> tuple[Cell, ...]:
        rows, cols = np.nonzero(~self.walls)
        return tuple((int(r), int(c)) for r, c in zip(rows, cols, strict=True))

    def is_free(self, cell: Cell) -> bool:
        h, w = self.shape
        r, c = cell
        return 0 <= r < h and 0 <= c < w and not self.walls[r, c]

    def cell_to_xy(self, cells: np.ndarray | Cell) -> np.ndarray:
        """Cell centres in metres. cells: (..., 2) int (row, col) -> (..., 2) float64 (x, y)."""
        cells = np.asarray(cells, dtype=np.float64)
        h, w = self.shape
        s = self.scale
        x = (cells[..., 1] + 0.5) * s - w * s / 2
        y = h * s / 2 - (cells[..., 0] + 0.5) * s
        return np.stack([x, y], axis=-1)

    def xy_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Cells containing points. xy: (..., 2) metres -> (..., 2) int64 (row, col)."""
        xy = np.asarray(xy, dtype=np.float64)
        h, w = self.shape
        s = self.scale
        row = np.floor((h * s / 2 - xy[..., 1]) / s)
        col = np.floor((xy[..., 0] + w * s / 2) / s)
        return np.stack([row, col], axis=-1).astype(np.int64)

    def cell_index(self, cells: np.ndarray) -> np.ndarray:
        """Flat index row*W + col of (..., 2) cells, clipped into the map."""
        cells = np.asarray(cells, dtype=np.int64)
        h, w = self.shape
        r = np.clip(cells[..., 0], 0, h - 1)
        c = np.clip(cells[..., 1], 0, w - 1)
        return r * w + c

    def validate(self) -> None:
        """Raise ValueError if a region or test pair names a wall or an off-map cell."""
        named = [c for reg in self.regions for c in (*reg.starts, *reg.goals)]
        named += [c for p in self.test_pairs + self.validation_pairs for c in (p.start, p.goal)]
        bad = [c for c in named if not self.is_free(c)]
        if bad:
            raise ValueError(f"{self.name}: cells {bad} are walls or off the map")
        shared = set(self.test_pairs) & set(self.validation_pairs)
        if shared:
            raise ValueError(
                f"{self.name}: pairs {sorted(p.label for p in shared)} are both "
                "test and validation pairs"
            )
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"{self.name}: protocol {self.protocol!r} is not one of {PROTOCOLS}")


@cache
def _layout(map_name: str) -> tuple[tuple[int, ...], ...]:
    # Imported on first use, not with this module: gymnasium-robotics pulls in gymnasium and
    # mujoco (half a second), which the CLI's --help and argument errors must not wait for.
    # It also prints a notice about its Adroit envs to stderr on import; that concerns
    # nothing used here and would break the one-line error contract of the CLI.
    with contextlib.redirect_stderr(io.StringIO()):
        from gymnasium_robotics.envs.maze import maps
    grid = getattr(maps, map_name)
    return tuple(tuple(int(v) if v in (0, 1) else 0 for v in row) for row in grid)


def _same(*cells: Cell) -> Region:
    return Region(starts=tuple(cells), goals=tuple(cells))


def _pairs(*pairs: tuple[Cell, Cell]) -> tuple[TestPair, ...]:
    return tuple(TestPair(a, b) for a, b in pairs)


UMAZE, MEDIUM, LARGE = "U_MAZE", "MEDIUM_MAZE", "LARGE_MAZE"  # gymnasium-robotics' maps

_UMAZE_REGIONS = (
    _same((1, 1), (1, 2), (1, 3)),
    _same((3, 1), (3, 2), (3, 3)),
    _same((1, 3), (2, 3)),
    _same((3, 3), (2, 3)),
)
_MEDIUM_REGIONS = (
    _same((6, 5), (6, 6), (5, 6), (4, 6)),
    _same((4, 1), (4, 2), (5, 1), (6, 1), (6, 2), (6, 3), (5, 3)),
    _same((1, 5), (1, 6), (2, 4), (2, 5), (2, 6)),
    _same((1, 1), (1, 2), (2, 1), (2, 2)),
    _same((5, 3), (5, 4), (4, 2), (4, 4), (4, 5), (4, 6), (3, 2), (3, 3), (3, 4), (2, 2), (2, 4)),
)
_LARGE_LEFT = (
    (1, 1), (1, 2), (1, 3), (1, 4), (2, 1), (2, 4), (3, 1), (3, 2),
    (3, 3), (3, 4), (4, 1), (5, 1), (5, 2), (6, 2), (7, 1), (7, 2),
)  # fmt: skip
_LARGE_MIDDLE = (
    (3, 4), (3, 5), (1, 6), (2, 6), (3, 6), (4, 6), (5, 6),
    (6, 6), (7, 6), (7, 5), (7, 4), (6, 4), (5, 4),
)  # fmt: skip
_LARGE_RIGHT_GOALS = (
    (1, 6), (1, 7), (1, 8), (1, 9), (1, 10), (2, 10), (3, 10), (3, 9), (3, 8), (2, 8),
    (4, 10), (5, 10), (5, 9), (5, 8), (5, 7), (5, 6), (6, 8), (7, 8), (7, 9), (7, 10),
)  # fmt: skip
_LARGE_RIGHT_STARTS = tuple(c for c in _LARGE_RIGHT_GOALS if c not in ((1, 6), (5, 6)))
_LARGE_REGIONS = (
    _same(*_LARGE_LEFT),
    _same(*_LARGE_MIDDLE),
    Region(starts=_LARGE_RIGHT_STARTS, goals=_LARGE_RIGHT_GOALS),
)

_UMAZE_PAIRS = _pairs(((3, 1), (1, 1)), ((1, 1), (3, 1)))
_MEDIUM_PAIRS = _pairs(
    ((6, 6), (6, 3)),
    ((6, 6), (6, 1)),
    ((6, 5), (6, 3)),
    ((6, 5), (6, 1)),
    ((1, 1), (6, 5)),
    ((1, 6), (6, 6)),
)
_LARGE_PAIRS = _pairs(
    ((7, 1), (7, 4)),
    ((7, 1), (7, 10)),
    ((7, 1), (1, 10)),
    ((7, 4), (7, 1)),
    ((7, 4), (7, 10)),
    ((7, 4), (1, 1)),
    ((7, 10), (7, 1)),
)

# Validation pairs: each joins cells of different regions (a stitching task, checked on the
# collected data by tests/test_stitching.py) and none is a test pair.
_UMAZE_VALIDATION = _pairs(
    ((1, 2), (3, 2)),
    ((3, 2), (1, 2)),
    ((1, 3), (3, 1)),
    ((3, 1), (1, 3)),
)
_MEDIUM_VALIDATION = _pairs(
    ((6, 1), (1, 6)),
    ((1, 6), (6, 1)),
    ((6, 6), (1, 1)),
    ((1, 2), (6, 6)),
    ((6, 3), (1, 5)),
    ((4, 6), (6, 2)),
)
_LARGE_VALIDATION = _pairs(
    ((1, 1), (7, 10)),
    ((1, 10), (7, 1)),
    ((7, 10), (1, 1)),
    ((5, 1), (5, 10)),
    ((5, 10), (5, 1)),
    ((1, 4), (7, 8)),
    ((7, 8), (1, 4)),
)

_ANT_MEDIUM_REGIONS = tuple(
    Region(starts=(a,), goals=(b,))
    for x, y in (((6, 5), (4, 6)), ((6, 1), (4, 4)), ((6, 1), (4, 2)), ((1, 6), (4, 6)))
    for a, b in ((x, y), (y, x))
)
_ANT_MEDIUM_PAIRS = _pairs(
    *[(a, b) for a in ((6, 1), (6, 5), (1, 6)) for b in ((6, 1), (6, 5), (1, 6)) if a != b]
)
_ANT_LARGE_REGIONS = (
    _same(*_LARGE_LEFT),
    Region(
        starts=tuple(dict.fromkeys(_LARGE_MIDDLE + _LARGE_RIGHT_STARTS)),
        goals=tuple(dict.fromkeys(_LARGE_MIDDLE + _LARGE_RIGHT_GOALS)),
    ),
)
_ANT_LARGE_PAIRS = tuple(p for p in _LARGE_PAIRS if (p.start, p.goal) != ((7, 4), (7, 10)))
# the ant's medium regions are single-cell trips; (4, 2) is on the path of its own trips
# only ((6, 1) <-> (4, 2)), so a pair from or to it needs stitching. (4, 4) -> (1, 6) would
# not: the (4, 6) -> (1, 6) trips pass through (4, 4).
_ANT_MEDIUM_VALIDATION = _pairs(
    ((4, 2), (6, 5)),
    ((6, 5), (4, 2)),
    ((4, 2), (1, 6)),
    ((1, 6), (4, 2)),
)

STITCHING_TASKS: dict[str, MazeTask] = {
    t.name: t
    for t in (
        MazeTask("point", "umaze", UMAZE, _UMAZE_REGIONS, _UMAZE_PAIRS, 300, _UMAZE_VALIDATION),
        MazeTask(
            "point", "medium", MEDIUM, _MEDIUM_REGIONS, _MEDIUM_PAIRS, 600, _MEDIUM_VALIDATION
        ),
        MazeTask("point", "large", LARGE, _LARGE_REGIONS, _LARGE_PAIRS, 800, _LARGE_VALIDATION),
        MazeTask("ant", "umaze", UMAZE, _UMAZE_REGIONS, _UMAZE_PAIRS, 700, _UMAZE_VALIDATION),
        MazeTask(
            "ant",
            "medium",
            MEDIUM,
            _ANT_MEDIUM_REGIONS,
            _ANT_MEDIUM_PAIRS,
            1000,
            _ANT_MEDIUM_VALIDATION,
        ),
        MazeTask(
            "ant", "large", LARGE, _ANT_LARGE_REGIONS, _ANT_LARGE_PAIRS, 1000, _LARGE_VALIDATION
        ),
    )
}


# --- D4RL's antmaze-v2 ---------------------------------------------------------------------
# D4RL (locomotion/maze_env.py) puts cell (row, col) at xy = ((col - 1) 4, (row - 1) 4): y
# grows with the row. gymnasium-robotics draws the same map list with row 0 on top, its
# mirror image. Mirroring an ant's state is not a change of coordinates (legs swap sides,
# joint angles change sign), so these tasks use the map with its rows reversed; there a
# D4RL state is ours with xy shifted by a constant (gcrsl/d4rl.py). Cells below are D4RL's
# (row, col), as its sources and Table 1's protocol name them, moved into the reversed
# layout by _d4rl_cell. Horizons are D4RL's, in steps (docs/datasets.md says why).
# The maps are D4RL's U_MAZE, BIG_MAZE and HARDEST_MAZE (R, G as 0), written out so that
# naming a D4RL task imports no gymnasium-robotics; tests/test_d4rl.py checks that they are
# gymnasium-robotics' U_MAZE, MEDIUM_MAZE and LARGE_MAZE.
D4RL_MAPS: dict[str, tuple[str, ...]] = {
    "umaze": ("11111", "10001", "11101", "10001", "11111"),
    "medium": (
        "11111111", "10011001", "10010001", "11000111",
        "10010001", "10100101", "10001001", "11111111",
    ),
    "large": (
        "111111111111", "100001000001", "101101010101", "100000010001", "101111011101",
        "100101000001", "110101010111", "100100010001", "111111111111",
    ),
}  # fmt: skip
D4RL_START: Cell = (1, 1)  # the reset cell of every map: the evaluation's start
D4RL_MAZES: dict[str, tuple[Cell, int]] = {  # maze -> (evaluation goal, horizon in steps)
    "umaze": ((3, 1), 700),
    "medium": ((6, 6), 1000),
    "large": ((7, 9), 1000),
}
_D4RL_PLAY_GOALS: dict[str, tuple[Cell, ...]] = {  # the G cells of D4RL's dataset maps
    "medium": ((2, 6), (5, 1), (6, 5)),
    "large": ((1, 6), (3, 5), (3, 10), (5, 2), (7, 4), (7, 6), (7, 9)),
}
D4RL_DATASETS = (
    "umaze", "umaze-diverse", "medium-play", "medium-diverse", "large-play", "large-diverse",
)  # fmt: skip


def d4rl_layout(maze: str) -> tuple[tuple[int, ...], ...]:
    """D4RL's map of `maze` as its sources write it (row 0 first), 1 = wall."""
    return tuple(tuple(int(c) for c in row) for row in D4RL_MAPS[maze])


def _d4rl_cell(maze: str, cell: Cell) -> Cell:
    """A D4RL (row, col) in the rows-reversed layout."""
    return (len(D4RL_MAPS[maze]) - 1 - cell[0], cell[1])


def _d4rl_task(dataset: str) -> MazeTask:
    """One of D4RL_DATASETS. Collection (Region): umaze from the reset cell to the goal cell;
    play: starts on free cells that are not goals, goals from the map's G cells; diverse:
    starts and goals uniform over the free cells (D4RL's goal sampler with no G cell: read
    from its sources and docs, not seen in its generation script). Evaluation (the one test
    pair): the reset cell to the maze's evaluation goal."""
    maze = dataset.split("-")[0]
    goal, horizon = D4RL_MAZES[maze]
    rows = d4rl_layout(maze)
    free = tuple(
        (r, c) for r in range(len(rows)) for c in range(len(rows[0])) if rows[r][c] == 0
    )  # D4RL's cells
    if dataset == "umaze":
        starts, goals = (D4RL_START,), (goal,)
    elif dataset.endswith("-play"):
        goals = _D4RL_PLAY_GOALS[maze]
        starts = tuple(c for c in free if c not in goals)
    else:
        starts = goals = free
    ours = lambda cells: tuple(_d4rl_cell(maze, c) for c in cells)  # noqa: E731
    return MazeTask(
        "ant",
        f"v2-{dataset}",
        rows,
        (Region(starts=ours(starts), goals=ours(goals)),),
        (TestPair(_d4rl_cell(maze, D4RL_START), _d4rl_cell(maze, goal)),),
        horizon,
        protocol="d4rl",
        rows_reversed=True,
    )


D4RL_TASKS: dict[str, MazeTask] = {t.name: t for t in map(_d4rl_task, D4RL_DATASETS)}
TASKS: dict[str, MazeTask] = {**STITCHING_TASKS, **D4RL_TASKS}


def get_task(name: str) -> MazeTask:
    """The maze task for a dataset name such as 'pointmaze-medium'."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(
            f"unknown dataset {name!r}; choose one of {', '.join(sorted(TASKS))}"
        ) from None
