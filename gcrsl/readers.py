"""A user's own antmaze files in the project's dataset schema: D4RL hdf5 files and Minari
dataset directories, read with h5py.

- **D4RL** (`antmaze-*-v2.hdf5`): flat arrays `observations` (N, 29) = qpos[:15] +
  qvel[:14], `actions` (N, 8), `rewards`, `terminals`, `timeouts` (N,) and `infos/goal`
  (N, 2), all in D4RL's frame. It loads as the antmaze-v2 dataset its file name says
  (gcrsl.mazes.D4RL_TASKS), xy moved into our frame (gcrsl.d4rl). Episodes end at the
  `timeouts` rows. The file has no next observations: a row's is the next row's
  observation, so each episode's last row, which has none, is dropped. `rewards` becomes
  the `reward` column; D4RL's `terminals` (the same rule as its rewards in v2) mark no
  episode end, as in D4RL's own episodes, so `terminal` is False.
- **Minari** (`<dir>/data/metadata.json` and `<dir>/data/main_data.hdf5`, one `episode_i`
  group each with `observations/{observation (T+1, 27), achieved_goal (T+1, 2),
  desired_goal (T+1, 2)}`, `actions (T, 8)`, `rewards`, `terminations`, `truncations`
  (T,)): gymnasium-robotics' own frame and maps, so it loads as the antmaze task of its
  maze (antmaze-umaze, -medium, -large). Our observation is achieved_goal + observation;
  its `terminations` become `terminal`. Its rewards are not kept: those tasks' schema has
  no reward column (their evaluation is the goal-conditioned test pairs).

Each problem with a file is a DatasetError of one line that names the field and what was
expected. docs/datasets.md says what differs when the data came from D4RL's simulator.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
from filelock import FileLock

from gcrsl.datasets import (
    Dataset,
    DatasetError,
    check_rows,
    dataset_table,
    default_data_dir,
    load_dataset,
    read_metadata,
    write_dataset,
)
from gcrsl.mazes import D4RL_DATASETS, D4RL_TASKS, STITCHING_TASKS, get_task

FILE_KINDS = ("gcrsl", "d4rl", "minari")  # a Parquet file of ours, a D4RL hdf5, a Minari dir
D4RL_FIELDS = ("observations", "actions", "rewards", "terminals", "timeouts", "infos/goal")
MINARI_EPISODE_FIELDS = (
    "observations/observation",
    "observations/achieved_goal",
    "observations/desired_goal",
    "actions",
    "rewards",
    "terminations",
    "truncations",
)
OBS_DIM, ACTION_DIM = 29, 8  # the ant: gcrsl.mazes.ROBOT_DIMS


def file_kind(path: Path | str) -> str:
    """Which reader takes `path`: a Minari directory, a D4RL hdf5 file or our Parquet."""
    path = Path(path)
    if path.is_dir():
        return "minari"
    if path.suffix in (".hdf5", ".h5"):
        return "d4rl"
    return "gcrsl"


def read_dataset(path: Path | str, dataset: str | None = None) -> Dataset:
    """Any dataset file: ours, a D4RL hdf5 file or a Minari directory. `dataset` names the
    task it is read as where its name does not say (a D4RL file called data.hdf5)."""
    kind = file_kind(path)
    if kind != "gcrsl":
        data = (read_d4rl if kind == "d4rl" else read_minari)(path, dataset)
        check_rows(Path(path), data)
        return data
    data = load_dataset(path)
    if dataset is not None and dataset != data.name:
        raise DatasetError(f"{path} holds {data.name}, not {dataset}")
    return data


# -- naming ------------------------------------------------------------------------------
_NAME = re.compile(r"(umaze|medium|large)(?:[-_](play|diverse))?")


def d4rl_dataset_name(path: Path, given: str | None) -> str:
    """The antmaze-v2 task a D4RL file is read as: `given`, else its file name's."""
    if given is not None:
        if given not in D4RL_TASKS:
            raise DatasetError(
                f"{path}: a D4RL file loads as one of {', '.join(D4RL_TASKS)}, not {given!r}"
            )
        return given
    match = _NAME.search(path.name.lower())
    name = "-".join(p for p in match.groups() if p) if match else ""
    if name not in D4RL_DATASETS:
        raise DatasetError(
            f"{path}: cannot tell which antmaze-v2 dataset this is from its name (like "
            f"antmaze-medium-play-v2.hdf5); pass --dataset, one of {', '.join(D4RL_TASKS)}"
        )
    return f"antmaze-v2-{name}"


def minari_dataset_name(path: Path, metadata: dict, given: str | None) -> str:
    """The antmaze task of a Minari dataset's maze: `given`, else from its dataset_id."""
    ant = [n for n, t in STITCHING_TASKS.items() if t.robot == "ant"]
    if given is not None:
        if given not in ant:
            raise DatasetError(
                f"{path}: a Minari antmaze dataset loads as one of {', '.join(ant)} (its "
                f"frame is gymnasium-robotics'), not {given!r}"
            )
        return given
    ident = str(metadata.get("dataset_id", path.name)).lower()
    match = _NAME.search(ident)
    if not match or "ant" not in ident:
        raise DatasetError(
            f"{path}: dataset_id {ident!r} names no antmaze (umaze, medium or large); "
            f"pass --dataset, one of {', '.join(ant)}"
        )
    return f"antmaze-{match.group(1)}"


# -- D4RL --------------------------------------------------------------------------------
def _h5py():
    import h5py  # imported when a file is read: the CLI's --help stays light

    return h5py


def _field(f, key: str, path: Path, what: str) -> np.ndarray:
    h5py = _h5py()
    if key not in f:
        raise DatasetError(f"{path}: missing field {key!r} ({what})")
    node = f[key]
    if not isinstance(node, h5py.Dataset):
        raise DatasetError(f"{path}: {key!r} is a group, expected an array ({what})")
    return node[()]


def _width(path: Path, key: str, array: np.ndarray, width: int, what: str) -> None:
    if array.ndim != 2 or array.shape[1] != width:
        raise DatasetError(f"{path}: {key} is {array.shape}, expected (N, {width}): {what}")


def _rows(path: Path, arrays: dict[str, np.ndarray], n: int, base: str) -> None:
    for key, array in arrays.items():
        if len(array) != n:
            raise DatasetError(f"{path}: {key} has {len(array)} rows, {base} has {n}")


def read_d4rl(path: Path | str, dataset: str | None = None) -> Dataset:
    """A D4RL antmaze hdf5 file (module docstring) as an antmaze-v2 Dataset in our frame."""
    from gcrsl.d4rl import from_d4rl_xy

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such file")
    name = d4rl_dataset_name(path, dataset)
    task = get_task(name)
    what = "a D4RL antmaze file has " + ", ".join(D4RL_FIELDS)
    try:
        with _h5py().File(path, "r") as f:
            cols = {k: _field(f, k, path, what) for k in D4RL_FIELDS}
    except OSError as exc:
        raise DatasetError(f"{path}: not a readable hdf5 file ({exc})") from None
    obs = np.asarray(cols["observations"], dtype=np.float32)
    _width(path, "observations", obs, OBS_DIM, "qpos[:15] + qvel[:14] of the ant")
    _width(path, "actions", np.asarray(cols["actions"]), ACTION_DIM, "the ant's 8 torques")
    _width(path, "infos/goal", np.asarray(cols["infos/goal"]), 2, "the goal's xy")
    n = len(obs)
    _rows(path, {k: v for k, v in cols.items() if k != "observations"}, n, "observations")
    for key in ("rewards", "terminals", "timeouts"):
        if cols[key].ndim != 1:
            raise DatasetError(f"{path}: {key} is {cols[key].shape}, expected (N,)")
    # an episode ends at a timeout row (or the file's end); its last row has no next row
    ends = np.flatnonzero(np.asarray(cols["timeouts"], dtype=bool))
    if not len(ends) or ends[-1] != n - 1:
        ends = np.append(ends, n - 1)
    keep = np.ones(n, dtype=bool)
    keep[ends] = False
    rows = np.flatnonzero(keep)
    if not len(rows):
        raise DatasetError(f"{path}: no transitions: every episode is one row long")
    episode_of_row = np.searchsorted(ends, np.arange(n))  # the episode each row is in
    old_ids = episode_of_row[rows]
    _, episode_ids = np.unique(old_ids, return_inverse=True)
    starts = np.flatnonzero(np.diff(np.append(-1, episode_ids)) != 0)
    steps = np.arange(len(rows)) - np.repeat(starts, np.diff(np.append(starts, len(rows))))
    shift = from_d4rl_xy(task, np.zeros(2)).astype(np.float32)

    def moved(a: np.ndarray) -> np.ndarray:
        a = np.array(a, dtype=np.float32)
        a[:, :2] += shift
        return a

    metadata = {
        "format_version": 2,
        "dataset": name,
        "generator_version": 0,
        "seed": None,
        "transitions": len(rows),
        "episodes": int(episode_ids[-1] + 1),
        "parameters": {"source": "d4rl", "file": str(path.resolve()), "dropped_rows": len(ends)},
    }
    return Dataset(
        name=name,
        observations=moved(obs[rows]),
        actions=np.asarray(cols["actions"], dtype=np.float32)[rows],
        next_observations=moved(obs[rows + 1]),
        desired_goals=moved(np.asarray(cols["infos/goal"])[rows]),
        terminals=np.zeros(len(rows), dtype=bool),
        episode_ids=episode_ids.astype(np.int64),
        steps=steps.astype(np.int64),
        regions=np.zeros(len(rows), dtype=np.int64),
        metadata=metadata,
        rewards=np.asarray(cols["rewards"], dtype=np.float32)[rows],
    )


# -- Minari ------------------------------------------------------------------------------
def read_minari(path: Path | str, dataset: str | None = None) -> Dataset:
    """A Minari antmaze dataset directory (module docstring) as an antmaze Dataset."""
    path = Path(path)
    meta_path, data_path = path / "data" / "metadata.json", path / "data" / "main_data.hdf5"
    for p in (meta_path, data_path):
        if not p.is_file():
            raise DatasetError(f"{path}: missing {p.relative_to(path)} (a Minari dataset dir)")
    try:
        metadata = json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{meta_path}: not JSON ({exc})") from None
    name = minari_dataset_name(path, metadata, dataset)
    h5py = _h5py()
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "next", "act", "goal", "term")}
    try:
        with h5py.File(data_path, "r") as f:
            keys = sorted(
                (k for k in f if k.startswith("episode_")), key=lambda k: int(k.split("_")[1])
            )
            if not keys:
                raise DatasetError(f"{data_path}: no episode_i groups")
            for key in keys:
                _minari_episode(f[key], f"{data_path}:{key}", parts)
    except OSError as exc:
        raise DatasetError(f"{data_path}: not a readable hdf5 file ({exc})") from None
    lengths = np.array([len(a) for a in parts["act"]])
    episode_ids = np.repeat(np.arange(len(lengths)), lengths)
    steps = np.arange(len(episode_ids)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    return Dataset(
        name=name,
        observations=np.concatenate(parts["obs"]),
        actions=np.concatenate(parts["act"]),
        next_observations=np.concatenate(parts["next"]),
        desired_goals=np.concatenate(parts["goal"]),
        terminals=np.concatenate(parts["term"]),
        episode_ids=episode_ids.astype(np.int64),
        steps=steps.astype(np.int64),
        regions=np.zeros(len(episode_ids), dtype=np.int64),
        metadata={
            "format_version": 2,
            "dataset": name,
            "generator_version": 0,
            "seed": None,
            "transitions": len(episode_ids),
            "episodes": len(lengths),
            "parameters": {
                "source": "minari",
                "dir": str(path.resolve()),
                "dataset_id": metadata.get("dataset_id"),
            },
        },
    )


def _minari_episode(group, where: str, parts: dict[str, list[np.ndarray]]) -> None:
    what = "a Minari antmaze episode has " + ", ".join(MINARI_EPISODE_FIELDS)
    cols = {k: _field(group, k, Path(where), what) for k in MINARI_EPISODE_FIELDS}
    obs, xy = cols["observations/observation"], cols["observations/achieved_goal"]
    _width(Path(where), "observations/observation", obs, OBS_DIM - 2, "qpos[2:15] + qvel[:14]")
    _width(Path(where), "observations/achieved_goal", xy, 2, "the ant's xy")
    _width(Path(where), "observations/desired_goal", cols["observations/desired_goal"], 2, "xy")
    _width(Path(where), "actions", cols["actions"], ACTION_DIM, "the ant's 8 torques")
    t = len(cols["actions"])
    if t == 0:
        raise DatasetError(f"{where}: an episode with no actions")
    for key in MINARI_EPISODE_FIELDS[:3]:
        if len(cols[key]) != t + 1:
            raise DatasetError(
                f"{where}: {key} has {len(cols[key])} rows, expected T + 1 = {t + 1} "
                f"for its {t} actions"
            )
    _rows(Path(where), {k: cols[k] for k in MINARI_EPISODE_FIELDS[4:]}, t, "actions")
    term = np.asarray(cols["terminations"], dtype=bool)
    if term[:-1].any():
        raise DatasetError(f"{where}: terminations is True before the episode's last step")
    full = np.concatenate([xy, obs], axis=1).astype(np.float32)
    parts["obs"].append(full[:-1])
    parts["next"].append(full[1:])
    parts["act"].append(np.asarray(cols["actions"], dtype=np.float32))
    parts["goal"].append(np.asarray(cols["observations/desired_goal"][:-1], dtype=np.float32))
    parts["term"].append(term)


def write_imported(data: Dataset, path: Path | str) -> Path:
    """Write a read dataset in our Parquet format (atomically), for the platform to train on
    like a collected one; its metadata says where it came from."""
    table = dataset_table(
        data.episode_ids,
        data.steps,
        data.observations,
        data.actions,
        data.next_observations,
        data.desired_goals,
        data.terminals,
        data.regions,
        metadata=data.metadata,
        rewards=data.rewards,
    )
    return write_dataset(table, path)


def source_digest(path: Path) -> str:
    """sha256 of a dataset file's bytes (of a Minari directory's two files)."""
    digest = hashlib.sha256()
    files = [path / "data" / "metadata.json", path / "data" / "main_data.hdf5"]
    for file in files if path.is_dir() else [path]:
        with open(file, "rb") as f:
            for block in iter(lambda f=f: f.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def dataset_name(path: Path) -> str | None:
    """The task a file's name or metadata says it holds, without reading its arrays; None
    where it does not say (a D4RL file called data.hdf5)."""
    kind = file_kind(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such file or directory")
    try:
        if kind == "d4rl":
            return d4rl_dataset_name(path, None)
        if kind == "minari":
            meta = path / "data" / "metadata.json"
            return minari_dataset_name(path, json.loads(meta.read_text()), None)
    except (DatasetError, OSError, json.JSONDecodeError):
        return None
    return read_metadata(path)["dataset"]


def imported_dataset(
    path: Path, dataset: str, data_dir: Path | str | None = None
) -> tuple[Path, Dataset]:
    """A user's file read as `dataset`, written once in our format to
    <data dir>/imported/<dataset>-<sha256 of the file, 16 hex>.parquet, and loaded from
    there (so its label sets are cached like a collected dataset's). Our own Parquet files
    are used where they are."""
    if file_kind(path) == "gcrsl":
        return path, read_dataset(path, dataset)
    out = (Path(data_dir) if data_dir else default_data_dir()) / "imported"
    out = out / f"{dataset}-{source_digest(path)[:16]}.parquet"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        with FileLock(str(out) + ".lock"):
            if not out.exists():
                write_imported(read_dataset(path, dataset), out)
    return out, load_dataset(out)
