"""Ant costs on one thread: physics and policy per ant-step, and SAC's time per update.

    python -m benchmarks.ant_speed [--widths 256 128] [--steps 1200]

Physics: AntMazeBatch stepping 64 ants in antmaze-medium (what collection does); policy:
the AntPolicy forward for the same batch. SAC: stable-baselines3 with the training env of
gcrsl/ant_training.py (4 ants, one update per env step), wall time per update including
the env step, after a warm-up (needs the [ant] extra). Writes
benchmarks/results/ant_speed.json.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from benchmarks.common import write_result
from gcrsl.ant_policy import AntPolicy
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


def sac_update_ms(width: int, steps: int) -> float:
    from stable_baselines3 import SAC

    from gcrsl.ant_training import AntReachingVecEnv

    env = AntReachingVecEnv(4, seed=0)
    model = SAC("MlpPolicy", env, learning_starts=256, gradient_steps=4,
                policy_kwargs={"net_arch": [width, width]}, seed=0, device="cpu")  # fmt: skip
    model.learn(400)  # warm-up, past learning_starts
    start, before = time.perf_counter(), model.num_timesteps
    model.learn(steps, reset_num_timesteps=False)
    updates = model.num_timesteps - before  # one per env step (4 per vectorised step of 4)
    env.close()
    return (time.perf_counter() - start) / updates * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--widths", type=int, nargs="+", default=[256, 128])
    parser.add_argument("--steps", type=int, default=1200, help="env steps timed per width")
    args = parser.parse_args()
    torch.set_num_threads(1)
    sim = per_ant_step_us()
    sac = {str(w): sac_update_ms(w, args.steps) for w in args.widths}
    print(f"physics {sim['physics_us']:.0f} us/ant-step, policy {sim['policy_us']:.1f} us")
    for w, ms in sac.items():
        print(f"SAC {w} wide: {ms:.1f} ms per update (env step included)")
    path = write_result("ant_speed", {"threads": 1, "batch": BATCH, **sim, "sac_update_ms": sac})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
