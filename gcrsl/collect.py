"""Collect a stitching dataset: noisy waypoint-PD episodes cycling through the regions.

Episode n uses region n mod R. Its start and goal cells are drawn uniformly from the region
(redrawn while they coincide), each position gets uniform +-0.25 cell noise, and the episode
runs until the ball is within 0.45 m of the goal. Episodes are simulated `BATCH` at a time
in lockstep; the file holds episodes 0..E-1, E the fewest whose lengths sum to at least the
requested transitions. Same seed, same bytes.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gcrsl.control import ControllerConfig, WaypointController
from gcrsl.datasets import (
    COLLECTABLE,
    DEFAULT_TRANSITIONS,
    FORMAT_VERSION,
    check_writable,
    dataset_table,
    default_dataset_path,
    write_dataset,
)
from gcrsl.mazes import POSITION_NOISE, SUCCESS_RADIUS, MazeTask, get_task
from gcrsl.sim import PointMazeBatch

GENERATOR_VERSION = 1
BATCH = 64  # episodes simulated together; part of the generator (changes the bytes)
MAX_EPISODE_STEPS = 20_000  # a guard: the controller reaches every goal far sooner


def check_collectable(name: str) -> None:
    if name not in COLLECTABLE:
        raise ValueError(
            f"cannot collect {name!r}; collectable datasets are {', '.join(COLLECTABLE)}"
            " (antmaze data needs the pretrained ant policy, which is not available here)"
        )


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


def collect_columns(
    name: str, transitions: int, seed: int, progress: bool = True
) -> dict[str, np.ndarray]:
    """Simulate and return the dataset's numpy columns (see datasets.dataset_schema)."""
    check_collectable(name)
    if transitions <= 0:
        raise ValueError(f"transitions must be > 0, got {transitions}")
    task = get_task(name)
    rng = np.random.default_rng(seed)
    sims = PointMazeBatch(task, BATCH)
    controller = WaypointController(task, BATCH, ControllerConfig(), rng=rng)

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
        done = np.linalg.norm(nxt[:, :2] - goals, axis=-1) <= SUCCESS_RADIUS
        too_long = now - slot_start >= MAX_EPISODE_STEPS
        if np.any(too_long & ~done):
            raise RuntimeError(f"an episode of {name} ran {MAX_EPISODE_STEPS} steps unsolved")
        finished = np.flatnonzero(done)
        for slot in finished:
            spans[int(slot_episode[slot])] = (int(slot), int(slot_start[slot]), now)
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

    obs_all = np.stack(obs_log)  # (T, BATCH, 4)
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
    terminals[ends] = True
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
) -> Path:
    """Collect a dataset and write it atomically. Returns the file's path."""
    check_collectable(name)
    if transitions <= 0:
        raise ValueError(f"transitions must be > 0, got {transitions}")
    path = check_writable(out if out else default_dataset_path(name, seed, transitions))
    cols = collect_columns(name, transitions, seed, progress=progress)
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
            "controller": asdict(ControllerConfig()),
            "position_noise": POSITION_NOISE,
            "success_radius": SUCCESS_RADIUS,
        },
    }
    return write_dataset(dataset_table(**cols, metadata=metadata), path)
