"""Ant costs on one thread: physics and policy per ant-step, and SAC's time per update.

    python -m benchmarks.ant_speed [--widths 256 128] [--steps 1200]

Physics: AntMazeBatch stepping 64 ants in antmaze-medium (what collection does); policy:
the AntPolicy forward for the same batch. SAC: what `gcrsl ant-policy train` spends per
env step with `--sac sb3` (stable-baselines3) and `--sac gcrsl` (gcrsl/ant/sac.py): the
training env's step of 4 ants and one update per env step, after a warm-up, timed in
alternation (needs the [ant] extra). Writes benchmarks/results/ant_speed.json.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.common import write_result
from gcrsl.ant.policy import AntPolicy
from gcrsl.compute import flush_denormal
from gcrsl.mazes import get_task
from gcrsl.sim import AntMazeBatch

BATCH = 64


def per_ant_step_us(repeats: int = 5, steps: int = 100) -> dict[str, float]:
    task = get_task("antmaze-medium")
    sims = AntMazeBatch(task, BATCH)
    free = np.asarray(task.free_cells)
    sims.reset(np.arange(BATCH), task.cell_to_xy(free[np.arange(BATCH) % len(free)]))
    policy, targets = AntPolicy(), np.zeros((BATCH, 2))
    physics, inference = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            actions = policy.act(sims.obs, targets)
        inference.append((time.perf_counter() - start) / steps / BATCH * 1e6)
        start = time.perf_counter()
        for _ in range(steps):
            sims.step(actions)
        physics.append((time.perf_counter() - start) / steps / BATCH * 1e6)
    sims.close()
    return {"physics_us": statistics.median(physics), "policy_us": statistics.median(inference)}


def sac_env_step_ms(sac: str, width: int, steps: int) -> float:
    """ms per env step of `gcrsl ant-policy train --sac SAC` at this width: the training
    env's step (4 ants) and one update per env step, after a warm-up past learning_starts."""
    from gcrsl.ant.learners import LEARNERS
    from gcrsl.ant.policy import AntTrainingConfig
    from gcrsl.ant.reaching_env import AntReachingVecEnv

    config = AntTrainingConfig(hidden=width, learning_starts=256, sac=sac)
    env = AntReachingVecEnv(config.envs, seed=0, reward=config)
    with tempfile.TemporaryDirectory() as out, flush_denormal(True):
        learner = LEARNERS[sac](env, config, Path(out))
        learner.learn(400, update=True)  # warm-up, past learning_starts
        start, before = time.perf_counter(), learner.env_steps
        learner.learn(steps, update=True)
        elapsed = time.perf_counter() - start
        timed = learner.env_steps - before
    env.close()
    return elapsed / timed * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--widths", type=int, nargs="+", default=[256, 128])
    parser.add_argument("--steps", type=int, default=1200, help="env steps per timing")
    parser.add_argument("--repeats", type=int, default=3, help="timings per SAC and width")
    args = parser.parse_args()
    torch.set_num_threads(1)
    sim = per_ant_step_us()
    # alternated, so that a change in the machine's load falls on both
    times: dict[str, dict[str, list[float]]] = {"sb3": {}, "gcrsl": {}}
    for w in args.widths:
        for _ in range(args.repeats):
            for sac in times:
                times[sac].setdefault(str(w), []).append(sac_env_step_ms(sac, w, args.steps))
    median = {sac: {w: statistics.median(t) for w, t in by.items()} for sac, by in times.items()}
    print(f"physics {sim['physics_us']:.0f} us/ant-step, policy {sim['policy_us']:.1f} us")
    for w in median["sb3"]:
        sb3, own = median["sb3"][w], median["gcrsl"][w]
        print(
            f"SAC {w} wide, ms per env step with its update (median of {args.repeats}): "
            f"stable-baselines3 {sb3:.2f}, gcrsl/ant/sac.py {own:.2f}: {sb3 / own:.2f}x"
        )
    result = {
        "threads": 1,
        "batch": BATCH,
        **sim,
        "sac_env_step_ms": median,  # medians; each with the env step and one update
        "sac_env_step_ms_runs": times,
    }
    path = write_result("ant_speed", result)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
