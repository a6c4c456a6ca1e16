"""The goal-reaching ant policy that collects antmaze data: walks AntMaze's ant to a target.

The reference antmaze datasets were collected by a pretrained goal-reaching SAC policy
whose weights we cannot reach, so gcrsl trains its own (gcrsl.ant.training) and ships the
actor in `gcrsl/assets/`. torch and MuJoCo only. The task: an ant in an open arena, at rest
with a random heading, and a target `distance` metres away. The policy's input (29): the
ant's state without the global xy (27) and the vector to the target (2, metres), both in
the ant's heading frame (`policy_input`); its output: 8 joint torques in [-1, 1].
`AntPolicy` is the SAC actor; `reaching_success` checks that a policy reaches targets.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from gcrsl.control import ANT_ACTIONS
from gcrsl.mazes import SUCCESS_RADIUS, MazeTask
from gcrsl.nets import mlp
from gcrsl.sim import AntMazeBatch

ASSETS = Path(__file__).resolve().parent.parent / "assets"
SHIPPED_WEIGHTS = ASSETS / "ant_policy.pt"  # the actor; its record is ant_policy.json
HIDDEN, LAYERS = 256, 2  # SAC's actor as stable-baselines3 builds it by default (width varies)
INPUT_DIM, ACTION_DIM = 29, 8
LOG_STD_RANGE = (-20.0, 2.0)  # SB3's clamp of the actor's log std (stable_baselines3.sac)
ACTIONS = ANT_ACTIONS  # how a trial acts: sample the Gaussian, or tanh of its mean
# what training ants walk to (gcrsl/ant/training.py): "points", targets 1-6 m away, a new
# one on reaching each; "paths", the pursuit point ahead on the cell path to a random goal
# cell of the arena, as the antmaze oracle walks (gcrsl.control.PursuitPlanner)
TRAINING_TARGETS = ("points", "paths")
# whose SAC trains it: stable-baselines3's, or gcrsl/ant/sac.py (the same algorithm, 1.6x faster
# here at 128 wide; it trained the shipped walker)
SAC_IMPLEMENTATIONS = ("sb3", "gcrsl")
HEALTHY_Z = (0.2, 1.0)  # torso height (m) outside which the ant has fallen (gymnasium's Ant)
# An ant on its back rests at z = 0.27, inside HEALTHY_Z: it has also fallen when its torso's
# up axis points below the horizon (more than 90 degrees of tilt).
MIN_UPRIGHT = 0.0

# 9 x 9 cells of 4 m with a wall border: 28 m of open floor around the origin
ARENA = MazeTask(
    robot="ant",
    maze="arena",
    grid=tuple(tuple(1 if r in (0, 8) or c in (0, 8) else 0 for c in range(9)) for r in range(9)),
    regions=(),
    test_pairs=(),
    horizon=0,
)


@dataclass(frozen=True)
class AntTrainingConfig:
    """The SAC run of gcrsl/ant/training.py (kept here, free of stable-baselines3, so the
    CLI takes its defaults from it)."""

    steps: int = 1_000_000  # env steps, over all ants
    seed: int = 0  # SAC's initialisation and the targets' stream
    envs: int = 4  # ants stepped together
    hidden: int = HIDDEN  # units in each of the actor's and critics' 2 layers (SB3: 256)
    gradient_steps: int = 4  # SAC updates per vectorised step: with 4 ants, one per env step
    learning_starts: int = 10_000  # random-action env steps before the first update
    batch_size: int = 256  # SAC minibatch
    lr: float = 3e-4  # Adam, actor and critics (SAC's default)
    buffer_size: int = 1_000_000  # replay transitions
    save_every: int = 50_000  # env steps between checkpoints and curve points
    eval_trials: int = 50  # reaching trials at 4 m per curve point
    threads: int = 1  # torch threads
    progress_reward: float = 10.0  # reward per metre closer to the target
    reach_bonus: float = 10.0  # reward on coming within SUCCESS_RADIUS of it
    healthy_reward: float = 0.5  # per step not fallen (gymnasium's Ant: 1.0, at its pace)
    fall_penalty: float = 0.0  # reward subtracted on the step the ant falls
    ctrl_cost: float = 0.01  # per unit of squared torque, summed over the 8 joints
    flush_denormal: bool = True  # SAC's updates compute subnormal floats as 0 (gcrsl.compute)
    targets: str = "points"  # what the ants walk to: one of TRAINING_TARGETS
    path_lookahead: float = 1.0  # m ahead on the path of the point walked to (targets="paths")
    init_from: str = ""  # a run dir whose SAC model (not its replay buffer) a new run starts from
    sac: str = "gcrsl"  # the SAC implementation: one of SAC_IMPLEMENTATIONS

    def validate(self) -> None:
        for key in (
            "steps",
            "envs",
            "hidden",
            "gradient_steps",
            "batch_size",
            "save_every",
            "eval_trials",
            "threads",
            "buffer_size",
        ):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be >= 1, got {getattr(self, key)}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        if not 0 < self.lr < 1:
            raise ValueError(f"lr must be in (0, 1), got {self.lr}")
        rewards = ("progress_reward", "reach_bonus", "healthy_reward", "fall_penalty", "ctrl_cost")
        for key in rewards:
            if not getattr(self, key) >= 0:
                raise ValueError(f"{key} must be >= 0, got {getattr(self, key)}")
        if not isinstance(self.flush_denormal, bool):
            raise ValueError(f"flush_denormal must be true or false, got {self.flush_denormal!r}")
        if self.targets not in TRAINING_TARGETS:
            raise ValueError(
                f"targets must be one of {', '.join(TRAINING_TARGETS)}, got {self.targets!r}"
            )
        if not (0 < self.path_lookahead < math.inf):
            raise ValueError(f"path_lookahead must be > 0 metres, got {self.path_lookahead}")
        if self.sac not in SAC_IMPLEMENTATIONS:
            raise ValueError(
                f"sac must be one of {', '.join(SAC_IMPLEMENTATIONS)}, got {self.sac!r}"
            )
        if not isinstance(self.init_from, str):
            raise ValueError(f"init_from must be a run dir path or '', got {self.init_from!r}")


def heading(obs: np.ndarray) -> np.ndarray:
    """(n,) the torso's yaw (radians) from the quaternion (w, x, y, z) at obs[:, 3:7]."""
    w, x, y, z = obs[:, 3], obs[:, 4], obs[:, 5], obs[:, 6]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def policy_input(obs: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(n, 29) ant observations (x, y first) and (n, 2) target xy (m) -> (n, 29) float32:
    the state without x, y, then the vector from the ant to the target, all in the ant's
    heading frame (the world turned by minus the torso's yaw).

    In that frame the input does not change when the ant and its target turn together
    about the vertical, so one gait serves every heading. Turned: the torso's quaternion
    (its yaw removed), its planar velocity (MuJoCo gives a free joint's linear velocity in
    the world frame; the angular one is already in the body frame), and the target vector.
    The reference controller took the same quantities in the world frame; ours did not learn
    to reach in 150k env steps that way (docs/datasets.md, *The ant policy*)."""
    yaw = heading(obs)
    c, s = np.cos(yaw), np.sin(yaw)
    ch, sh = np.cos(yaw / 2), np.sin(yaw / 2)
    w, x, y, z = obs[:, 3], obs[:, 4], obs[:, 5], obs[:, 6]
    quat = np.stack([ch * w + sh * z, ch * x + sh * y, ch * y - sh * x, ch * z - sh * w], 1)
    vx, vy = obs[:, 15], obs[:, 16]
    velocity = np.stack([c * vx + s * vy, c * vy - s * vx], axis=1)
    dx, dy = targets[:, 0] - obs[:, 0], targets[:, 1] - obs[:, 1]
    target = np.stack([c * dx + s * dy, c * dy - s * dx], axis=1)
    parts = [obs[:, 2:3], quat, obs[:, 7:15], velocity, obs[:, 17:], target]
    return np.concatenate(parts, axis=1).astype(np.float32)


class AntPolicy(nn.Module):
    """SAC's actor: input (n, 29) from `policy_input` -> the mean and log std (n, 8 each) of
    the Gaussian whose tanh is the torques.

    `act` walks the ant by sampling that Gaussian with a seeded numpy generator, as SAC acts
    in training; without a generator it takes SAC's deterministic action, tanh of the mean.
    Collection samples; the antmaze oracle takes the mean action (since c0383ae, 2026-12-17; the
    first walker's mean action stopped short of many targets, docs/datasets.md)."""

    def __init__(self, hidden: int = HIDDEN) -> None:
        super().__init__()
        self.net = mlp(INPUT_DIM, hidden, LAYERS, 2 * ACTION_DIM)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(n, 29) -> mean (n, 8) and log std (n, 8), clamped as SB3 clamps it."""
        mean, log_std = self.net(x).chunk(2, dim=-1)
        return mean, log_std.clamp(*LOG_STD_RANGE)

    @torch.no_grad()
    def act(
        self, obs: np.ndarray, targets: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Torques (n, 8) in [-1, 1] for ant observations (n, 29) heading to targets (n, 2):
        sampled with `rng`, or tanh of the mean without one."""
        mean, log_std = self(torch.from_numpy(policy_input(obs, targets)))
        mean = mean.numpy().astype(np.float64)
        if rng is None:
            return np.tanh(mean)
        std = np.exp(log_std.numpy().astype(np.float64))
        return np.tanh(mean + std * rng.standard_normal(mean.shape))

    @classmethod
    def load(cls, path: Path | str = SHIPPED_WEIGHTS) -> AntPolicy:
        """Weights written by `save` (the shipped ones by default), on the CPU, in eval mode."""
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no ant policy weights at {path}")
        state = torch.load(path, map_location="cpu", weights_only=True)
        last = state[f"net.{2 * LAYERS}.weight"]
        if last.shape[0] != 2 * ACTION_DIM:
            raise ValueError(
                f"{path} holds an actor with {last.shape[0]} outputs; an AntPolicy has "
                f"{2 * ACTION_DIM} (mean and log std): retrain with `gcrsl ant-policy train`"
            )
        policy = cls(hidden=state["net.0.weight"].shape[0])
        policy.load_state_dict(state)
        return policy.eval()

    def save(self, path: Path | str) -> Path:
        from gcrsl.files import atomic_write

        return atomic_write(path, lambda f: torch.save(self.state_dict(), f))


@dataclass(frozen=True)
class ReachingTask:
    """Where reaching trials start and how far their targets are."""

    start_radius: float = 4.0  # m; starts uniform in this disc around the arena's centre
    distance: tuple[float, float] = (4.0, 4.0)  # m; target distance, uniform in this range
    steps: int = 300  # env steps of 50 ms a trial may take: 15 s for 4 m


def sample_trials(
    n: int, task: ReachingTask, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start xy (n, 2), heading yaw (n,) in radians and target xy (n, 2)."""
    r = task.start_radius * np.sqrt(rng.uniform(size=n))
    a = rng.uniform(0, 2 * math.pi, size=n)
    starts = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    yaw = rng.uniform(-math.pi, math.pi, size=n)
    d = rng.uniform(*task.distance, size=n)
    b = rng.uniform(0, 2 * math.pi, size=n)
    targets = starts + np.stack([d * np.cos(b), d * np.sin(b)], axis=1)
    return starts, yaw, targets


def uprightness(obs: np.ndarray) -> np.ndarray:
    """(n,) z component of the torso's up axis: 1 standing, 0 on its side, -1 on its back.
    From the orientation quaternion (w, x, y, z) at obs[:, 3:7]: 1 - 2 (x^2 + y^2)."""
    return 1.0 - 2.0 * (np.square(obs[:, 4]) + np.square(obs[:, 5]))


def fallen(obs: np.ndarray) -> np.ndarray:
    """(n,) True where the torso height has left HEALTHY_Z or the ant is tipped over."""
    z = obs[:, 2]
    return (z < HEALTHY_Z[0]) | (z > HEALTHY_Z[1]) | (uprightness(obs) < MIN_UPRIGHT)


def reaching_success(
    policy: AntPolicy,
    trials: int = 200,
    task: ReachingTask = ReachingTask(),
    seed: int = 0,
    actions: str = "sampled",
) -> dict:
    """Run `trials` reaching trials at once; success is being within SUCCESS_RADIUS of the
    target within `task.steps` steps. `actions`: one of ACTIONS. Returns the success rate,
    the median steps of the successes, and the fraction that fell."""
    if actions not in ACTIONS:
        raise ValueError(f"actions must be one of {', '.join(ACTIONS)}, got {actions!r}")
    rng = np.random.default_rng(seed)
    starts, yaw, targets = sample_trials(trials, task, rng)
    action_rng = np.random.default_rng([1, seed]) if actions == "sampled" else None
    sims = AntMazeBatch(ARENA, trials)
    sims.reset(np.arange(trials), starts, yaw)
    done = np.zeros(trials, dtype=bool)
    took = np.full(trials, -1)
    down = np.zeros(trials, dtype=bool)
    obs = sims.obs
    for step in range(task.steps):
        obs = sims.step(policy.act(obs, targets, action_rng), active=~done)
        reached = ~done & (np.linalg.norm(obs[:, :2] - targets, axis=1) <= SUCCESS_RADIUS)
        took[reached] = step + 1
        down |= ~done & ~reached & fallen(obs)  # a success is not also a fall
        done |= reached | down
        if done.all():
            break
    sims.close()
    success = took > 0
    return {
        "success": float(success.mean()),
        "trials": trials,
        "median_steps": float(np.median(took[success])) if success.any() else None,
        "fell": float(down.mean()),
        "actions": actions,
        "task": {
            "start_radius": task.start_radius,
            "distance": list(task.distance),
            "steps": task.steps,
            "seed": seed,
        },
    }


def shipped_record() -> dict:
    """The record of the shipped weights: command, seed, curve, success."""
    return json.loads((ASSETS / "ant_policy.json").read_text())
