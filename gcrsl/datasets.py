"""The Parquet dataset format: schema, atomic writes, a validating loader, and in-memory form.

One row per environment step, grouped by episode in increasing `episode_id`, with `step`
counting from 0 inside each episode. See docs/datasets.md for the schema and metadata.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gcrsl.choices import DEFAULT_TRANSITIONS
from gcrsl.files import atomic_write
from gcrsl.mazes import TASKS

if TYPE_CHECKING:
    pass

FORMAT_VERSION = 2  # 2: observation and action widths follow the robot (1: point only)
READABLE_VERSIONS = (1, 2)  # a version-1 file is a version-2 point file without the widths
METADATA_KEY = b"gcrsl"
COLLECTABLE = ("pointmaze-umaze", "pointmaze-medium", "pointmaze-large")  # with no weights


def _vec(n: int) -> pa.DataType:
    return pa.list_(pa.float32(), n)


def dataset_schema(obs_dim: int, action_dim: int) -> pa.Schema:
    """The columns of a dataset whose robot has these widths (mazes.ROBOT_DIMS)."""
    return pa.schema(
        [
            pa.field("episode_id", pa.int32(), nullable=False),
            pa.field("step", pa.int32(), nullable=False),
            pa.field("observation", _vec(obs_dim), nullable=False),  # x, y, ... before the action
            pa.field("achieved_goal", _vec(2), nullable=False),  # x, y of `observation`
            pa.field("action", _vec(action_dim), nullable=False),  # command in [-1, 1]^action_dim
            pa.field("next_observation", _vec(obs_dim), nullable=False),  # the state after it
            pa.field("desired_goal", _vec(2), nullable=False),  # the episode's goal, x, y
            pa.field("terminal", pa.bool_(), nullable=False),  # this step reached desired_goal
            pa.field("region", pa.int16(), nullable=False),  # navigation region of the episode
        ]
    )


REWARD_FIELD = pa.field("reward", pa.float32(), nullable=False)  # D4RL's sparse reward


def task_schema(name: str) -> pa.Schema:
    """The columns of dataset `name` (e.g. 'antmaze-umaze': 29-wide observations). A D4RL
    antmaze-v2 dataset has one more, `reward`: 1 where the next xy is within 0.5 m of the
    dataset's evaluation target (D4RL's relabelled reward), else 0; its `terminal` is False
    (its episodes end on time, or when the ant falls)."""
    task = TASKS[name]
    schema = dataset_schema(task.obs_dim, task.action_dim)
    return schema.append(REWARD_FIELD) if task.protocol == "d4rl" else schema


REQUIRED_METADATA = ("format_version", "dataset", "generator_version", "seed", "parameters")


class DatasetError(ValueError):
    """A dataset file that is missing, unreadable, truncated or not in the gcrsl schema."""


def default_data_dir() -> Path:
    """$GCRSL_DATA_DIR, else ~/.cache/gcrsl/datasets (absolute, so Ray trials agree)."""
    env = os.environ.get("GCRSL_DATA_DIR")
    base = Path(env) if env else Path.home() / ".cache" / "gcrsl" / "datasets"
    return base.expanduser().resolve()


def default_dataset_path(
    name: str, seed: int = 0, transitions: int = DEFAULT_TRANSITIONS, data_dir: Path | None = None
) -> Path:
    """Where `gcrsl collect NAME --seed S --transitions N` writes by default."""
    return (data_dir or default_data_dir()) / name / f"seed{seed}-n{transitions}.parquet"


@dataclass
class Dataset:
    """A loaded dataset as numpy arrays. N rows, E episodes; float arrays are float32."""

    name: str
    observations: np.ndarray  # (N, D): x, y, then the robot's other state (D = 4 point, 29 ant)
    actions: np.ndarray  # (N, A): A = 2 point, 8 ant
    next_observations: np.ndarray  # (N, D)
    desired_goals: np.ndarray  # (N, 2)
    terminals: np.ndarray  # (N,) bool
    episode_ids: np.ndarray  # (N,) int64
    steps: np.ndarray  # (N,) int64
    regions: np.ndarray  # (N,) int64
    metadata: dict[str, Any] = field(default_factory=dict)
    rewards: np.ndarray | None = None  # (N,) float32, D4RL datasets only (task_schema)

    def __len__(self) -> int:
        return len(self.observations)

    @property
    def obs_dim(self) -> int:
        return self.observations.shape[1]

    @property
    def action_dim(self) -> int:
        return self.actions.shape[1]

    @cached_property
    def episode_starts(self) -> np.ndarray:
        """(E,) row index of each episode's first step."""
        return np.flatnonzero(self.steps == 0)

    @cached_property
    def episode_ends(self) -> np.ndarray:
        """(E,) row index one past each episode's last step."""
        return np.append(self.episode_starts[1:], len(self)).astype(np.int64)

    @cached_property
    def episode_lengths(self) -> np.ndarray:
        return self.episode_ends - self.episode_starts

    @cached_property
    def row_episode(self) -> np.ndarray:
        """(N,) position 0..E-1 of each row's episode."""
        return np.repeat(np.arange(len(self.episode_starts)), self.episode_lengths)

    @cached_property
    def row_episode_end(self) -> np.ndarray:
        """(N,) one past the last row of each row's episode."""
        return self.episode_ends[self.row_episode]

    @cached_property
    def row_episode_start(self) -> np.ndarray:
        return self.episode_starts[self.row_episode]

    @property
    def achieved_goals(self) -> np.ndarray:
        """(N, 2) xy before each step's action."""
        return self.observations[:, :2]

    @property
    def next_achieved_goals(self) -> np.ndarray:
        """(N, 2) xy after each step's action: the goal that choosing row j as goal means."""
        return self.next_observations[:, :2]


def dataset_table(
    episode_ids: np.ndarray,
    steps: np.ndarray,
    observations: np.ndarray,
    actions: np.ndarray,
    next_observations: np.ndarray,
    desired_goals: np.ndarray,
    terminals: np.ndarray,
    regions: np.ndarray,
    metadata: dict[str, Any],
    rewards: np.ndarray | None = None,
) -> pa.Table:
    """Build an Arrow table in the dataset's schema from numpy columns, with metadata
    attached. The widths come from the arrays: observations (N, D), actions (N, A);
    `rewards` (N,) adds the D4RL datasets' reward column."""

    def vec(a: np.ndarray, n: int) -> pa.Array:
        flat = np.ascontiguousarray(a, dtype=np.float32).reshape(-1)
        return pa.FixedSizeListArray.from_arrays(pa.array(flat, type=pa.float32()), n)

    observations, actions = np.asarray(observations), np.asarray(actions)
    d, a = observations.shape[1], actions.shape[1]
    columns = [
        pa.array(np.asarray(episode_ids, dtype=np.int32)),
        pa.array(np.asarray(steps, dtype=np.int32)),
        vec(observations, d),
        vec(observations[:, :2], 2),
        vec(actions, a),
        vec(next_observations, d),
        vec(desired_goals, 2),
        pa.array(np.asarray(terminals, dtype=bool)),
        pa.array(np.asarray(regions, dtype=np.int16)),
    ]
    schema = dataset_schema(d, a)
    if rewards is not None:
        columns.append(pa.array(np.asarray(rewards, dtype=np.float32)))
        schema = schema.append(REWARD_FIELD)
    meta = {METADATA_KEY: json.dumps(metadata, sort_keys=True).encode()}
    return pa.Table.from_arrays(columns, schema=schema.with_metadata(meta))


def check_writable(path: Path | str) -> Path:
    """Resolve `path` and make sure its folder can take a new file, before any compute."""
    path = Path(path).expanduser().resolve()
    if path.is_dir():
        raise DatasetError(f"cannot write {path}: it is a directory")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise DatasetError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def write_dataset(table: pa.Table, path: Path | str) -> Path:
    """Write atomically: a temporary file in the same folder, fsync, then rename."""
    return atomic_write(
        path, lambda f: pq.write_table(table, f, compression="zstd", row_group_size=1 << 17)
    )


def read_metadata(path: Path | str) -> dict[str, Any]:
    """The gcrsl metadata of a dataset file, validated."""
    path = Path(path)
    try:
        schema = pq.read_schema(path)
    except FileNotFoundError:
        raise DatasetError(f"{path}: no such file") from None
    except (OSError, pa.ArrowException) as exc:
        raise DatasetError(f"{path}: not a readable Parquet file ({exc})") from None
    return _check_schema(path, schema)


def load_dataset(path: Path | str) -> Dataset:
    """Load and validate a dataset file. Raises DatasetError naming what is wrong."""
    path = Path(path)
    meta = read_metadata(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise DatasetError(f"{path}: truncated or corrupt Parquet data ({exc})") from None
    n = table.num_rows

    def vec(name: str, width: int) -> np.ndarray:
        col = table.column(name).combine_chunks()
        return col.values.to_numpy(zero_copy_only=False).reshape(n, width)

    def col(name: str, dtype) -> np.ndarray:
        return table.column(name).to_numpy().astype(dtype, copy=False)

    task = TASKS[meta["dataset"]]
    data = Dataset(
        name=meta["dataset"],
        observations=vec("observation", task.obs_dim),
        actions=vec("action", task.action_dim),
        next_observations=vec("next_observation", task.obs_dim),
        desired_goals=vec("desired_goal", 2),
        terminals=col("terminal", bool),
        episode_ids=col("episode_id", np.int64),
        steps=col("step", np.int64),
        regions=col("region", np.int64),
        metadata=meta,
        rewards=col("reward", np.float32) if task.protocol == "d4rl" else None,
    )
    check_rows(path, data)
    return data


def _check_schema(path: Path, schema: pa.Schema) -> dict[str, Any]:
    meta = _check_metadata(path, schema)
    expected = task_schema(meta["dataset"])
    for f in expected:
        if f.name not in schema.names:
            raise DatasetError(f"{path}: missing column {f.name!r} (expected {expected.names})")
        got = schema.field(f.name).type
        if got != f.type:
            raise DatasetError(
                f"{path}: column {f.name!r} has type {got}, expected {f.type} for {meta['dataset']}"
            )
    return meta


def _check_metadata(path: Path, schema: pa.Schema) -> dict[str, Any]:
    raw = (schema.metadata or {}).get(METADATA_KEY)
    if raw is None:
        raise DatasetError(f"{path}: no gcrsl metadata; not written by gcrsl")
    try:
        meta = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: gcrsl metadata is not JSON ({exc})") from None
    missing = [k for k in REQUIRED_METADATA if k not in meta]
    if missing:
        raise DatasetError(f"{path}: metadata lacks {missing}")
    if meta["format_version"] not in READABLE_VERSIONS:
        raise DatasetError(
            f"{path}: format_version {meta['format_version']}, this gcrsl reads "
            f"{', '.join(map(str, READABLE_VERSIONS))}"
        )
    if meta["dataset"] not in TASKS:
        raise DatasetError(f"{path}: unknown dataset {meta['dataset']!r} in metadata")
    if meta["format_version"] == 1 and TASKS[meta["dataset"]].robot != "point":
        raise DatasetError(f"{path}: format_version 1 holds point data, not {meta['dataset']}")
    return meta


def check_rows(path: Path, data: Dataset) -> None:
    """Raise DatasetError unless the rows form whole episodes in order, with finite values."""
    n = len(data)
    if n == 0:
        raise DatasetError(f"{path}: no rows")
    if data.steps[0] != 0:
        raise DatasetError(f"{path}: first row has step {data.steps[0]}, expected 0")
    starts = data.episode_starts
    ends = data.episode_ends
    ids = data.episode_ids
    if not np.array_equal(ids[starts], np.arange(len(starts))):
        raise DatasetError(f"{path}: episode_id must run 0, 1, 2, ... in row order")
    if not np.array_equal(ids, np.repeat(ids[starts], ends - starts)):
        raise DatasetError(f"{path}: an episode's rows are not contiguous")
    expected_steps = np.arange(n) - np.repeat(starts, ends - starts)
    if not np.array_equal(data.steps, expected_steps):
        raise DatasetError(f"{path}: steps do not count 0, 1, ... inside each episode")
    last = np.zeros(n, dtype=bool)
    last[ends - 1] = True
    if np.any(data.terminals & ~last):
        raise DatasetError(f"{path}: a terminal row is not the last step of its episode")
    expected = data.metadata.get("transitions")
    if expected is not None and expected != n:
        raise DatasetError(f"{path}: metadata says {expected} rows, file has {n} (truncated?)")
    for name in ("observations", "actions", "next_observations", "desired_goals", "rewards"):
        values = getattr(data, name)
        if values is not None and not np.all(np.isfinite(values)):
            raise DatasetError(f"{path}: non-finite values in {name}")
