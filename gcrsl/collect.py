"""Collect a stitching dataset: waypoint episodes cycling through the regions.

Episode n uses region n mod R. Its start and goal cells are drawn uniformly from the region
(redrawn while they coincide), each position gets uniform +-0.25 cell noise, and the episode
runs until the robot is within 0.45 m of the goal. The point follows the waypoints with a
noisy PD law; the ant with the goal-reaching ant policy, without noise (gcrsl/control.py),
and an ant episode also ends when the ant falls or runs out of time. Episodes are simulated
`BATCH` at a time in lockstep; the file holds episodes 0..E-1, E the fewest whose lengths
sum to at least the requested transitions. Same seed, same bytes.
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from filelock import FileLock
from tqdm import tqdm

from gcrsl.ant.policy import SHIPPED_WEIGHTS, AntPolicy, fallen
from gcrsl.control import (
    ANT_LOOKAHEAD,
    ANT_WAYPOINT_RADIUS,
    AntWaypointController,
    ControllerConfig,
    WaypointController,
    check_ant_lookahead,
)
from gcrsl.datasets import (
    COLLECTABLE,
    DEFAULT_TRANSITIONS,
    FORMAT_VERSION,
    Dataset,
    DatasetError,
    check_writable,
    dataset_table,
    default_dataset_path,
    load_dataset,
    read_metadata,
    write_dataset,
)
from gcrsl.files import set_aside
from gcrsl.mazes import POSITION_NOISE, SUCCESS_RADIUS, TASKS, MazeTask, get_task
from gcrsl.sim import make_maze_batch

if TYPE_CHECKING:
    from gcrsl.config import TrainConfig

GENERATOR_VERSION = 1
BATCH = 64  # episodes simulated together; part of the generator (changes the bytes)
MAX_EPISODE_STEPS = 20_000  # a guard: the controller reaches every goal far sooner


ANT_MAX_EPISODE_STEPS = 2000  # 100 s: an ant episode not at its goal by then is cut short


def check_collectable(name: str, ant_weights: Path | str | None = None) -> None:
    """Pointmaze data needs nothing; antmaze data needs the ant policy's weights."""
    if name in COLLECTABLE:
        return
    if name in TASKS and TASKS[name].robot == "ant":
        weights = Path(ant_weights) if ant_weights else SHIPPED_WEIGHTS
        if not weights.exists():
            raise ValueError(
                f"cannot collect {name!r}: no ant policy weights at {weights} "
                "(train them with `gcrsl ant-policy train`, docs/datasets.md)"
            )
        return
    raise ValueError(f"cannot collect {name!r}; datasets are {', '.join(TASKS)}")


def sample_episode_task(
    task: MazeTask, episode: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal xy (2,) for episode `episode`, with position noise."""
    region = task.regions[episode % len(task.regions)]
    while True:
        start = region.starts[rng.integers(len(region.starts))]
        goal = region.goals[rng.integers(len(region.goals))]
        if start != goal:
            break
    noise = rng.uniform(-POSITION_NOISE, POSITION_NOISE, size=(2, 2)) * task.scale
    return task.cell_to_xy(start) + noise[0], task.cell_to_xy(goal) + noise[1]


def check_default_collector(path: Path | str, metadata: dict) -> None:
    """An antmaze file at a default data path must hold what the default collection would
    collect now: the shipped walker along the default path rule. Otherwise a new walker
    would silently train on an older one's data (the file name says only name, seed and
    size). A one-line error that names both; point files, files without a walker's sha256
    (a user's own) and checkouts without shipped weights pass."""
    controller = metadata.get("parameters", {}).get("controller", {})
    if "ant_policy_sha256" not in controller or not SHIPPED_WEIGHTS.exists():
        return  # not collected by gcrsl's ant, or no shipped walker to compare with
    theirs = (controller["ant_policy_sha256"], controller.get("lookahead", 0.0))
    ours = (hashlib.sha256(SHIPPED_WEIGHTS.read_bytes()).hexdigest(), ANT_LOOKAHEAD)
    if theirs != ours:
        raise ValueError(
            f"{path} was collected by another ant walker (policy sha256 {theirs[0][:12]}, "
            f"lookahead {theirs[1]:g} m) than the shipped one ({ours[0][:12]}, {ours[1]:g} m); "
            "move it away and the shipped walker collects it again"
        )


def _check_options(
    name: str,
    transitions: int,
    ant_weights: Path | str | None,
    ant_max_episode_steps: int,
    ant_lookahead: float,
) -> None:
    """One-line errors for bad collection options, before any compute."""
    check_collectable(name, ant_weights)
    if transitions <= 0:
        raise ValueError(f"transitions must be > 0, got {transitions}")
    if ant_max_episode_steps < 1:
        raise ValueError(f"ant_max_episode_steps must be >= 1, got {ant_max_episode_steps}")
    check_ant_lookahead(ant_lookahead)


def collect_columns(
    name: str,
    transitions: int,
    seed: int,
    progress: bool = True,
    ant_weights: Path | str | None = None,
    ant_max_episode_steps: int = ANT_MAX_EPISODE_STEPS,
    ant_lookahead: float = ANT_LOOKAHEAD,
) -> dict[str, np.ndarray]:
    """Simulate and return the dataset's numpy columns (see datasets.dataset_schema).

    A point episode always reaches its goal (longer than MAX_EPISODE_STEPS is an error).
    An ant episode can also end without: when the ant falls, or after
    `ant_max_episode_steps`; its last row then has terminal False. The ant heads for the
    pursuit point `ant_lookahead` metres ahead on its path (0: the reference's waypoints)."""
    _check_options(name, transitions, ant_weights, ant_max_episode_steps, ant_lookahead)
    task = get_task(name)
    rng = np.random.default_rng(seed)
    sims = make_maze_batch(task, BATCH)
    ant = task.robot == "ant"
    if ant:
        policy = AntPolicy.load(ant_weights or SHIPPED_WEIGHTS)
        controller = AntWaypointController(task, BATCH, policy, rng=rng, lookahead=ant_lookahead)
    else:
        controller = WaypointController(task, BATCH, ControllerConfig(), rng=rng)
    reached_goal: dict[int, bool] = {}  # episode -> its last row reached the goal

    slot_episode = np.full(BATCH, -1, dtype=np.int64)
    slot_start = np.zeros(BATCH, dtype=np.int64)  # global step at which the episode began
    goals = np.zeros((BATCH, 2))
    spans: dict[int, tuple[int, int, int]] = {}  # episode -> (slot, first, last global step)
    episode_goals: list[np.ndarray] = []  # indexed by episode id
    obs_log: list[np.ndarray] = []
    act_log: list[np.ndarray] = []
    next_log: list[np.ndarray] = []
    next_episode = 0
    prefix_episodes = 0  # episodes 0..prefix_episodes-1 are all complete
    prefix_rows = 0

    def start(slots: np.ndarray, now: int) -> None:
        nonlocal next_episode
        starts = np.zeros((len(slots), 2))
        for k, slot in enumerate(slots):
            starts[k], goals[slot] = sample_episode_task(task, next_episode, rng)
            episode_goals.append(goals[slot].copy())
            slot_episode[slot] = next_episode
            slot_start[slot] = now
            next_episode += 1
        sims.reset(slots, starts)
        controller.reset(slots, goals[slots])

    start(np.arange(BATCH), 0)
    bar = tqdm(total=transitions, desc=f"collect {name}", unit="tr", disable=not progress)
    now = 0
    while prefix_rows < transitions:
        obs = sims.obs.copy()
        action = controller(obs)
        nxt = sims.step(action).copy()
        obs_log.append(obs)
        act_log.append(action)  # the controller clips to [-1, 1]
        next_log.append(nxt)
        reached = np.linalg.norm(nxt[:, :2] - goals, axis=-1) <= SUCCESS_RADIUS
        if ant:  # cut short: fallen, or out of time
            done = reached | fallen(nxt) | (now - slot_start + 1 >= ant_max_episode_steps)
        else:
            done = reached
            if np.any((now - slot_start >= MAX_EPISODE_STEPS) & ~done):
                raise RuntimeError(f"an episode of {name} ran {MAX_EPISODE_STEPS} steps unsolved")
        finished = np.flatnonzero(done)
        for slot in finished:
            spans[int(slot_episode[slot])] = (int(slot), int(slot_start[slot]), now)
            reached_goal[int(slot_episode[slot])] = bool(reached[slot])
        while prefix_episodes in spans and prefix_rows < transitions:
            _, first, last = spans[prefix_episodes]
            prefix_rows += last - first + 1
            prefix_episodes += 1
            bar.update(min(last - first + 1, transitions - bar.n))
        now += 1
        if len(finished):
            start(finished, now)
    bar.close()
    sims.close()

    obs_all = np.stack(obs_log)  # (T, BATCH, D)
    act_all = np.stack(act_log)
    next_all = np.stack(next_log)
    rows_slot, rows_time, rows_ep, rows_step = [], [], [], []
    for ep in range(prefix_episodes):
        slot, first, last = spans[ep]
        length = last - first + 1
        rows_slot.append(np.full(length, slot))
        rows_time.append(np.arange(first, last + 1))
        rows_ep.append(np.full(length, ep))
        rows_step.append(np.arange(length))
    slot_idx = np.concatenate(rows_slot)
    time_idx = np.concatenate(rows_time)
    episode_ids = np.concatenate(rows_ep)
    steps = np.concatenate(rows_step)
    terminals = np.zeros(len(steps), dtype=bool)
    ends = np.flatnonzero(np.diff(np.append(episode_ids, -1)) != 0)
    terminals[ends] = [reached_goal[ep] for ep in range(prefix_episodes)]
    return {
        "episode_ids": episode_ids,
        "steps": steps,
        "observations": obs_all[time_idx, slot_idx],
        "actions": act_all[time_idx, slot_idx],
        "next_observations": next_all[time_idx, slot_idx],
        "desired_goals": np.stack(episode_goals[:prefix_episodes])[episode_ids],
        "terminals": terminals,
        "regions": episode_ids % len(task.regions),
    }


def collect(
    name: str,
    transitions: int = DEFAULT_TRANSITIONS,
    seed: int = 0,
    out: Path | str | None = None,
    progress: bool = True,
    ant_weights: Path | str | None = None,
    ant_max_episode_steps: int = ANT_MAX_EPISODE_STEPS,
    ant_lookahead: float = ANT_LOOKAHEAD,
) -> Path:
    """Collect a dataset and write it atomically. Returns the file's path. Antmaze data
    is driven by the ant policy `ant_weights` (default: the shipped weights) along the
    planner's path (`ant_lookahead`, see collect_columns)."""
    _check_options(name, transitions, ant_weights, ant_max_episode_steps, ant_lookahead)
    path = check_writable(out if out else default_dataset_path(name, seed, transitions))
    if get_task(name).protocol == "d4rl":
        return _collect_d4rl(name, transitions, seed, path, progress, ant_weights, ant_lookahead)
    cols = collect_columns(
        name, transitions, seed, progress, ant_weights, ant_max_episode_steps, ant_lookahead
    )
    if get_task(name).robot == "ant":
        weights = Path(ant_weights) if ant_weights else SHIPPED_WEIGHTS
        controller = {
            "ant_policy_sha256": hashlib.sha256(weights.read_bytes()).hexdigest(),
            "waypoint_radius": ANT_WAYPOINT_RADIUS,  # used when lookahead is 0
            "lookahead": ant_lookahead,  # metres; 0: the reference's waypoints
            "action_noise": 0.0,
            "actions": "sampled",  # the policy's own Gaussian, drawn from the seeded stream
            "max_episode_steps": ant_max_episode_steps,
        }
    else:
        controller = asdict(ControllerConfig())
    metadata = {
        "format_version": FORMAT_VERSION,
        "dataset": name,
        "generator_version": GENERATOR_VERSION,
        "seed": seed,
        "transitions": len(cols["steps"]),
        "episodes": int(cols["episode_ids"][-1] + 1),
        "parameters": {
            "transitions_requested": transitions,
            "batch": BATCH,
            "controller": controller,
            "position_noise": POSITION_NOISE,
            "success_radius": SUCCESS_RADIUS,
        },
    }
    return write_dataset(dataset_table(**cols, metadata=metadata), path)


def _collect_d4rl(
    name: str,
    transitions: int,
    seed: int,
    path: Path,
    progress: bool,
    ant_weights: Path | str | None,
    ant_lookahead: float,
) -> Path:
    from gcrsl import collect_d4rl

    task = get_task(name)
    cols, target = collect_d4rl.collect_d4rl_columns(
        task, transitions, seed, progress, ant_weights, ant_lookahead
    )
    metadata = {
        "format_version": FORMAT_VERSION,
        "dataset": name,
        "generator_version": collect_d4rl.GENERATOR_VERSION,
        "seed": seed,
        "transitions": len(cols["steps"]),
        "episodes": int(cols["episode_ids"][-1] + 1),
        "parameters": {
            "transitions_requested": transitions,
            **collect_d4rl.d4rl_parameters(
                target, ant_weights, ant_lookahead, collect_d4rl.EPISODE_STEPS
            ),
        },
    }
    return write_dataset(dataset_table(**cols, metadata=metadata), path)


# -- a run's dataset: on disk, or collected -------------------------------------------
def check_dataset_available(config: TrainConfig, data_dir: Path | str | None = None) -> None:
    """Before compute: the run's dataset is on disk or can be collected (antmaze data
    needs the ant policy's weights); a user's file (`data`) names this run's dataset."""
    cfg = config.resolved()
    if cfg.data is not None:
        from gcrsl.readers import dataset_name

        name = dataset_name(Path(cfg.data))
        if name is not None and name != cfg.dataset:
            raise ValueError(f"data {cfg.data} holds {name}, not the run's dataset {cfg.dataset}")
        return
    path = default_dataset_path(
        cfg.dataset, cfg.dataset_seed, cfg.transitions, Path(data_dir) if data_dir else None
    )
    if not path.exists():
        check_collectable(cfg.dataset)
        return
    try:
        metadata = read_metadata(path)
    except DatasetError:  # unreadable: collected_dataset sets it aside and collects again
        return
    check_default_collector(path, metadata)


def ensure_dataset(name: str, transitions: int, seed: int, data_dir: Path | None = None) -> Path:
    """The dataset file, collected first if absent (one process collects, others wait)."""
    path = default_dataset_path(name, seed, transitions, data_dir)
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(path) + ".lock"):
        if not path.exists():
            collect(name, transitions, seed, out=path, progress=sys.stderr.isatty())
    return path


def run_dataset(config: TrainConfig, data_dir: Path | str | None = None) -> tuple[Path, Dataset]:
    """The run's dataset and its Parquet file: the user's file `config.data`, imported once
    into the data directory (gcrsl.readers), else the collected one."""
    if config.data is None:
        return collected_dataset(config.dataset, config.transitions, config.dataset_seed, data_dir)
    from gcrsl.readers import imported_dataset

    return imported_dataset(Path(config.data), config.dataset, data_dir)


def collected_dataset(
    name: str, transitions: int, seed: int, data_dir: Path | str | None = None
) -> tuple[Path, Dataset]:
    """The collected dataset and its file. A file in the data directory that does not load
    (truncated, corrupt) is moved aside with a message and collected again, so one bad
    file does not fail every retry: collection is deterministic, the new file is the same."""
    data_dir = Path(data_dir) if data_dir else None
    path = ensure_dataset(name, transitions, seed, data_dir)
    try:
        data = load_dataset(path)
    except DatasetError as exc:
        with FileLock(str(path) + ".lock"):
            try:  # another process may have replaced it while we waited
                data = load_dataset(path)
            except DatasetError:
                set_aside(path, str(exc))
                data = None
        if data is None:
            path = ensure_dataset(name, transitions, seed, data_dir)
            data = load_dataset(path)
    check_default_collector(path, data.metadata)
    return path, data
