"""Training the goal-reaching ant policy with SAC (`pip install -e .[ant]`): gcrsl.ant.sac's
(`sac="gcrsl"`, the default, which trained the shipped walker) or stable-baselines3's
(`sac="sb3"`, the same algorithm, 1.6x slower here at 128 wide; earlier walkers).

    gcrsl ant-policy train --out DIR [--steps 1000000] [--seed 0]

n ants walk in the open arena of gcrsl.ant.policy, stepped together by AntMazeBatch and
exposed to SAC as one vectorised env (an SB3 VecEnv, which both learners step).
`train_ant_policy` says what they walk to, how they are rewarded and what DIR holds.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import torch

from gcrsl.ant.learners import LEARNERS, SB3Learner, TorchLearner, export_actor
from gcrsl.ant.policy import AntTrainingConfig, reaching_success
from gcrsl.ant.reaching_env import (
    ARENA_KEEP,
    EPISODE_STEPS,
    TRAIN_TARGETS,
    AntReachingVecEnv,
    next_goals,
    next_targets,
)
from gcrsl.ant.run_dir import (
    RESUMABLE_CHANGES,
    check_run_dir,
    command_line,
    export_run_actor,
    run_config,
)
from gcrsl.compute import flush_denormal
from gcrsl.files import atomic_write_json

__all__ = [
    "ARENA_KEEP",
    "EPISODE_STEPS",
    "LEARNERS",
    "RESUMABLE_CHANGES",
    "TRAIN_TARGETS",
    "AntReachingVecEnv",
    "AntTrainingConfig",
    "SB3Learner",
    "TorchLearner",
    "check_run_dir",
    "command_line",
    "export_actor",
    "export_run_actor",
    "next_goals",
    "next_targets",
    "run_config",
    "train_ant_policy",
]


def train_ant_policy(out: Path | str, config: AntTrainingConfig, progress: bool = True) -> dict:
    """Train (or resume) in `out` until `config.steps` env steps; returns the final record.

    What the ants walk to is the config's `targets`:
    - "points" (the default): each ant gets a target 1-6 m away; on reaching it (within
      0.45 m) it gets a bonus and a new target from where it stands, so the policy learns to
      start from a moving ant, as it must when it follows waypoints;
    - "paths": each ant gets a goal, the centre of a random other cell of the arena (4 m
      cells, +-1 m of noise as in the mazes), and walks to the point `path_lookahead` m ahead
      on the cell path to it (gcrsl.control.PursuitPlanner, the antmaze oracle's rule). The
      open arena's shortest cell paths turn, so the ant practises what the mazes ask of it:
      long walks that turn, at a pursuit point it never reaches. On reaching the goal it gets
      the bonus and a new goal.
    An episode ends when the ant falls (torso height outside HEALTHY_Z) or after EPISODE_STEPS.

    Reward per 50 ms step (the weights are config keys, defaults in AntTrainingConfig):
    `progress_reward` per metre of progress (points: of distance to the target gained; paths:
    of the step's displacement along the direction to the pursuit point it walked to), plus
    `reach_bonus` on reaching the target (the goal), plus `healthy_reward` for not having
    fallen, minus `ctrl_cost` * |torques|^2.
    The healthy reward (gymnasium's Ant has one too) makes falling, which ends the episode,
    cost what the rest of the episode would have paid; without it SAC's entropy term can make
    an early end look better than walking on. It does not reward loitering over reaching:
    reaching does not end the episode, it brings the next target.

    A run may start from another run's SAC model (`init_from`: its networks, entropy
    coefficient and optimiser state, not its replay buffer): it then acts with that policy
    from the first step and makes no updates for its first `learning_starts` env steps, which
    fill the new buffer; its env steps count from 0.

    `out` (DIR) holds the run, written atomically every `save_every` env steps: SAC's model and
    replay buffer (sac.pt and replay.pt; SB3's: sac.zip and replay.pkl; a rerun resumes from
    them; each file is atomic, the pair is not: a gcrsl buffer saved after its model's last
    save is rolled back to the model's env steps, an SB3 buffer may lag its model by one
    chunk), `curve.json` (reaching success at 4 m against env steps, with sampled actions and
    with the mean action), and at the end the actor as `ant_policy.pt` with its record
    `ant_policy.json`. A resumed run continues the same optimisation, but it is not bitwise
    the run an uninterrupted one would have been: the environments' random stream restarts.
    """
    config.validate()
    out = Path(out).expanduser().resolve()
    check_run_dir(out, config)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(config.threads)
    curve_path = out / "curve.json"
    atomic_write_json(out / "config.json", asdict(config))
    env = AntReachingVecEnv(config.envs, config.seed, reward=config)
    learner = LEARNERS[config.sac](env, config, out)
    curve = json.loads(curve_path.read_text()) if learner.resumed and curve_path.exists() else []
    if learner.resumed and progress:
        print(f"ant-policy: resuming at {learner.env_steps} env steps", flush=True)
    if learner.parent_steps is not None:
        parent = Path(config.init_from).expanduser().resolve()
        atomic_write_json(
            out / "init.json",
            {
                "run": str(parent),
                "env_steps": learner.parent_steps,
                "command": command_line(parent, run_config(parent)),
            },
        )
        if progress:
            print(f"ant-policy: starting from {parent} at {learner.parent_steps} env steps")
    # wall time goes on from the last curve point when resumed
    start = time.perf_counter() - (curve[-1]["wall_s"] if curve else 0.0)
    while learner.env_steps < config.steps:
        chunk = min(config.save_every, config.steps - learner.env_steps)
        # a run from another's model fills its new buffer with that policy before updating
        filling = bool(config.init_from) and learner.env_steps < config.learning_starts
        if filling:
            chunk = min(chunk, config.learning_starts - learner.env_steps)
        env.stats = dict.fromkeys(env.stats, 0)
        with flush_denormal(config.flush_denormal):  # the updates, not the curve's trials
            learner.learn(chunk, update=not filling)
        policy = learner.policy()
        result = reaching_success(policy, config.eval_trials, seed=len(curve))
        mean = reaching_success(policy, config.eval_trials, seed=len(curve), actions="mean")
        point = {"env_steps": learner.env_steps, **result}
        point["mean_action"] = {k: mean[k] for k in ("success", "median_steps", "fell")}
        point["training"] = dict(env.stats)  # since the last point: reached, fell, timed out
        point["wall_s"] = time.perf_counter() - start
        curve.append(point)
        learner.save(out)
        atomic_write_json(curve_path, curve)
        if progress:
            print(
                f"ant-policy: {learner.env_steps} env steps, success at 4 m "
                f"{result['success']:.2f} sampled, {mean['success']:.2f} mean action "
                f"({config.eval_trials} trials), fell {result['fell']:.2f}",
                flush=True,
            )
    policy = learner.policy()
    policy.save(out / "ant_policy.pt")
    record = {
        "command": command_line(out, config),
        "config": asdict(config),
        "reward": {
            "progress_per_m": config.progress_reward,
            "reach_bonus": config.reach_bonus,
            "ctrl_cost": config.ctrl_cost,
            "healthy_reward": config.healthy_reward,
            "fall_penalty": config.fall_penalty,
            "episode_steps": EPISODE_STEPS,
            "targets": config.targets,
            "path_lookahead": config.path_lookahead,
        },
        # the run this one started from (its command and env steps), if any
        "init_from": json.loads((out / "init.json").read_text()) if config.init_from else None,
        "curve": curve,
        "final": curve[-1] if curve else None,
    }
    atomic_write_json(out / "ant_policy.json", record)
    env.close()
    return record
