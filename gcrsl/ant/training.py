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
import os
import time
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import VecEnv

from gcrsl.ant import sac as gcrsl_sac
from gcrsl.ant.policy import (
    ACTION_DIM,
    ARENA,
    INPUT_DIM,
    LAYERS,
    AntPolicy,
    AntTrainingConfig,
    ReachingTask,
    fallen,
    policy_input,
    reaching_success,
    sample_trials,
)
from gcrsl.compute import flush_denormal
from gcrsl.control import PursuitPlanner
from gcrsl.files import atomic_write_json
from gcrsl.mazes import POSITION_NOISE, SUCCESS_RADIUS
from gcrsl.sim import AntMazeBatch

EPISODE_STEPS = 500  # 25 s: several targets per episode
TRAIN_TARGETS = ReachingTask(start_radius=4.0, distance=(1.0, 6.0), steps=EPISODE_STEPS)
ARENA_KEEP = 10.0  # m from the arena's centre that point targets stay within (not path goals)


class AntReachingVecEnv(VecEnv):
    """`envs` ants in the arena as one stable-baselines3 VecEnv (observations: policy_input)."""

    def __init__(self, envs: int, seed: int, reward: AntTrainingConfig | None = None):
        """`reward`: the config whose reward weights apply (default: AntTrainingConfig())."""
        self.reward = reward or AntTrainingConfig()
        self.render_mode = None  # VecEnv asks; these ants are not rendered
        box = spaces.Box(-np.inf, np.inf, shape=(INPUT_DIM,), dtype=np.float32)
        super().__init__(envs, box, spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32))
        self.rng = np.random.default_rng(seed)
        self.sims = AntMazeBatch(ARENA, envs)
        self.targets = np.zeros((envs, 2))
        self.steps = np.zeros(envs, dtype=np.int64)
        self.distance = np.zeros(envs)
        self.actions = np.zeros((envs, ACTION_DIM))
        self.stats = {"reached": 0, "fell": 0, "timed_out": 0}  # counts, for the curve
        self.paths = self.reward.targets == "paths"
        self.goals = np.zeros((envs, 2))  # paths: where each ant's cell path ends
        self.planner = PursuitPlanner(ARENA, envs, self.reward.path_lookahead)

    def _start(self, slots: np.ndarray) -> None:
        starts, yaw, targets = sample_trials(len(slots), TRAIN_TARGETS, self.rng)
        self.sims.reset(slots, starts, yaw)
        if self.paths:
            self._new_goals(slots, starts)
            self.targets[slots] = self.planner.targets(self.sims.obs[:, :2])[slots]
        else:
            self.targets[slots] = targets
        self.steps[slots] = 0
        self.distance[slots] = np.linalg.norm(self.targets[slots] - starts, axis=1)

    def _new_goals(self, slots: np.ndarray, xy: np.ndarray) -> None:
        """paths: new goals for `slots`, whose ants stand at xy (k, 2); the caller then takes
        the planner's points."""
        self.goals[slots] = next_goals(xy, self.rng)
        self.planner.reset(slots, self.goals[slots])

    def reset(self) -> np.ndarray:
        self._start(np.arange(self.num_envs))
        return policy_input(self.sims.obs, self.targets)

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions, dtype=np.float64)

    def step_wait(self):
        before = self.sims.obs[:, :2].copy()
        obs = self.sims.step(self.actions)
        self.steps += 1
        weights = self.reward
        if self.paths:
            aim = self.targets - before  # the point each ant walked to in this step
            aim /= np.maximum(np.linalg.norm(aim, axis=1, keepdims=True), 1e-9)
            reward = weights.progress_reward * np.einsum("ij,ij->i", obs[:, :2] - before, aim)
            reached = np.linalg.norm(self.goals - obs[:, :2], axis=1) <= SUCCESS_RADIUS
            if reached.any():  # a new goal from where the ant stands
                self._new_goals(np.flatnonzero(reached), obs[reached, :2])
            self.targets = self.planner.targets(obs[:, :2])
            distance = np.linalg.norm(self.targets - obs[:, :2], axis=1)
        else:
            distance = np.linalg.norm(self.targets - obs[:, :2], axis=1)
            reward = weights.progress_reward * (self.distance - distance)
            reached = distance <= SUCCESS_RADIUS
            if reached.any():  # a new target from where the ant stands
                slots = np.flatnonzero(reached)
                self.targets[slots] = next_targets(obs[slots, :2], self.rng)
                distance[slots] = np.linalg.norm(self.targets[slots] - obs[slots, :2], axis=1)
        reward -= weights.ctrl_cost * np.square(self.actions).sum(axis=1)
        reward += weights.reach_bonus * reached
        self.distance = distance
        terminated = fallen(obs)
        reward += weights.healthy_reward * ~terminated
        reward -= weights.fall_penalty * terminated
        truncated = ~terminated & (self.steps >= EPISODE_STEPS)
        out = policy_input(obs, self.targets)
        self.stats["reached"] += int(reached.sum())
        self.stats["fell"] += int(terminated.sum())
        self.stats["timed_out"] += int(truncated.sum())
        infos: list[dict[str, Any]] = [{"reached": bool(r)} for r in reached]
        done = terminated | truncated
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = out[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i])
            self._start(np.flatnonzero(done))
            out[done] = policy_input(self.sims.obs[done], self.targets[done])
        return out, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.sims.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * self.num_envs

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        raise NotImplementedError(f"AntReachingVecEnv has no per-env {method_name}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * self.num_envs


def next_targets(xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Targets (k, 2) 1-6 m from ants at xy (k, 2), turned back towards the centre when
    they would leave ARENA_KEEP (the arena's walls are 14 m out)."""
    d = rng.uniform(*TRAIN_TARGETS.distance, size=len(xy))
    b = rng.uniform(0, 2 * np.pi, size=len(xy))
    offset = np.stack([d * np.cos(b), d * np.sin(b)], axis=1)
    out = xy + offset
    far = np.linalg.norm(out, axis=1) > ARENA_KEEP
    out[far] = xy[far] - offset[far]
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(norm > ARENA_KEEP, out * ARENA_KEEP / np.maximum(norm, 1e-9), out)


def next_goals(xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """paths: goals (k, 2) for ants at xy (k, 2): the centre of a random free arena cell
    other than the ant's own, moved by up to POSITION_NOISE cells on each axis."""
    free = np.array(ARENA.free_cells)
    position_of = np.full(ARENA.walls.size, -1)  # flat cell index -> place in `free`
    position_of[ARENA.cell_index(free)] = np.arange(len(free))
    position = position_of[ARENA.cell_index(ARENA.xy_to_cell(xy))]  # -1: not a free cell
    choice = rng.integers(0, len(free) - 1, size=len(xy))
    # skip the ant's own cell: draw among the others by shifting past it
    choice = np.where((position >= 0) & (choice >= position), choice + 1, choice)
    noise = rng.uniform(-POSITION_NOISE, POSITION_NOISE, size=(len(xy), 2)) * ARENA.scale
    return ARENA.cell_to_xy(free[choice]) + noise


def export_actor(model: SAC) -> AntPolicy:
    """The SAC actor (latent MLP, then the Gaussian's mean and log std layers, stacked into
    one output layer) as an AntPolicy: its sampled action is SAC's stochastic one, its mean
    action SAC's deterministic one."""
    actor = model.policy.actor
    linears = [m for m in actor.latent_pi if isinstance(m, torch.nn.Linear)]
    if len(linears) != LAYERS:
        raise ValueError(f"the SAC actor does not have {LAYERS} hidden layers: {actor}")
    policy = AntPolicy(hidden=linears[0].out_features)
    targets = [m for m in policy.net if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for dst, src in zip(targets[:-1], linears, strict=True):
            dst.weight.copy_(src.weight)
            dst.bias.copy_(src.bias)
        targets[-1].weight.copy_(torch.cat([actor.mu.weight, actor.log_std.weight]))
        targets[-1].bias.copy_(torch.cat([actor.mu.bias, actor.log_std.bias]))
    return policy.eval()


def export_run_actor(out: Path | str, to: Path | str) -> dict:
    """The actor of the SAC model in run dir `out` (its latest checkpoint, also mid-run: the
    model file is replaced atomically) saved as AntPolicy weights at `to`, in which
    `{env_steps}` becomes the model's env steps; returns a record {run, env_steps, weights},
    also written beside them as JSON."""
    out, to = Path(out).expanduser().resolve(), Path(to).expanduser().resolve()
    if to.suffix != ".pt":
        raise ValueError(f"--to {to} must be a .pt file (its record goes beside it as .json)")
    if to.parent == out:  # its record could replace the run's config.json or curve.json
        raise ValueError(f"--to {to} is inside the run dir {out}; write the export elsewhere")
    if not (out / "config.json").is_file():
        raise ValueError(f"no training run at {out} (no config.json): train with --out {out}")
    config = run_config(out)
    model_path = out / LEARNERS[config.sac].model_file
    if not model_path.exists():
        raise ValueError(f"no SAC model at {model_path}: train with --out {out} first")
    env_steps, policy = LEARNERS[config.sac].saved_actor(model_path, config)
    to = Path(str(to).replace("{env_steps}", str(env_steps)))
    to.parent.mkdir(parents=True, exist_ok=True)
    policy.save(to)
    record = {"run": str(out), "env_steps": env_steps, "weights": str(to)}
    atomic_write_json(to.with_suffix(".json"), record)
    return record


def _atomic_save(save, path: Path) -> None:
    """SB3 writes where it is told; write beside the target, fsync, then rename over it."""
    tmp = path.with_name(f".{path.name}.tmp")
    save(tmp)
    written = tmp if tmp.exists() else Path(f"{tmp}.zip")  # SB3 may add .zip
    with open(written, "rb") as f:
        os.fsync(f.fileno())
    os.replace(written, path)


# what a rerun may change: none of these alters the optimisation
# (flush_denormal only changes how floats below 1.2e-38 are computed: a speed knob)
RESUMABLE_CHANGES = ("steps", "threads", "eval_trials", "save_every", "flush_denormal")


def check_run_dir(out: Path | str, config: AntTrainingConfig) -> None:
    """A rerun in `out` may ask for more steps (or change RESUMABLE_CHANGES); any other
    change of config is an error (a key that an older run's config lacks had its default).
    A new run that starts from `init_from` needs that run's SAC model, of the same width."""
    saved = Path(out).expanduser() / "config.json"
    now = asdict(config)
    if saved.exists():
        before = asdict(run_config(saved.parent))
        changed = sorted(k for k in now if k not in RESUMABLE_CHANGES and before[k] != now[k])
        if changed == ["sac"]:  # e.g. an SB3 run from before gcrsl became the default
            raise ValueError(
                f"{saved.parent} holds a run of sac {before['sac']}: resume it with --sac "
                f"{before['sac']}, or use another --out"
            )
        if changed:
            raise ValueError(
                f"{saved.parent} holds a run with another {', '.join(changed)}; use another --out"
            )
    model_file = LEARNERS[config.sac].model_file
    if config.init_from and not (Path(out).expanduser() / model_file).exists():
        parent = Path(config.init_from).expanduser()
        has_config = (parent / "config.json").is_file()
        parent_config = run_config(parent) if has_config else None
        if parent_config is not None and parent_config.sac != config.sac:
            raise ValueError(
                f"init_from {parent}: trained by sac {parent_config.sac}, this run's sac is "
                f"{config.sac}"
            )
        if not (parent / model_file).is_file():
            raise ValueError(f"init_from {parent}: no SAC model ({model_file}) there")
        if parent_config is None:
            raise ValueError(f"init_from {parent}: no config.json there (not a training run)")
        if config.learning_starts < config.batch_size:
            raise ValueError(
                f"learning_starts {config.learning_starts}: a run from init_from fills its new "
                f"buffer first and needs at least batch_size ({config.batch_size}) env steps"
            )
        if parent_config.hidden != config.hidden:
            raise ValueError(
                f"init_from {parent}: its networks have {parent_config.hidden} units per "
                f"layer, this run's hidden is {config.hidden}"
            )


def run_config(run: Path) -> AntTrainingConfig:
    """The config of training run dir `run`: its config.json, with the defaults for keys it
    predates, without keys this version no longer has."""
    saved = json.loads((run / "config.json").read_text())
    saved.setdefault("sac", "sb3")  # a run from before --sac was SB3's, whatever the default
    keys = {f.name for f in fields(AntTrainingConfig)}
    return AntTrainingConfig(**{k: v for k, v in saved.items() if k in keys})


def command_line(out: Path, config: AntTrainingConfig) -> str:
    """The `gcrsl ant-policy train` command that makes this run."""
    flags = []
    for key, value in asdict(config).items():
        flag = key.replace("_", "-")
        if isinstance(value, bool):
            flags.append(f"--{flag}" if value else f"--no-{flag}")
        elif key != "lr" and value != "":  # an empty init_from: a run from scratch
            flags.append(f"--{flag} {value}")
    return f"gcrsl ant-policy train --out {out} {' '.join(flags)}"


class SB3Learner:
    """stable-baselines3's SAC on the env (config.sac "sb3"): model sac.zip, buffer replay.pkl."""

    model_file, buffer_file = "sac.zip", "replay.pkl"

    def __init__(self, env: AntReachingVecEnv, config: AntTrainingConfig, out: Path) -> None:
        self.config = config
        model_path, buffer_path = out / self.model_file, out / self.buffer_file
        self.resumed, self.parent_steps = model_path.exists(), None
        if self.resumed:
            self.model = SAC.load(model_path, env=env, device="cpu")
            if buffer_path.exists():
                self.model.load_replay_buffer(buffer_path)
        elif config.init_from:
            parent = Path(config.init_from).expanduser().resolve()
            # the networks, entropy coefficient and optimiser state are the parent's; this
            # run's own settings replace the saved ones before SB3 builds the (empty) buffer
            self.model = SAC.load(
                parent / self.model_file,
                env=env,
                device="cpu",
                learning_rate=config.lr,
                buffer_size=config.buffer_size,
                batch_size=config.batch_size,
                gradient_steps=config.gradient_steps,
                learning_starts=0,  # act with the loaded policy from the first step
                seed=config.seed,
            )
            self.parent_steps = int(self.model.num_timesteps)
            self.model.num_timesteps, self.model._episode_num = 0, 0  # this run counts from 0
            self.model.set_random_seed(config.seed)
        else:
            self.model = SAC(
                "MlpPolicy",
                env,
                learning_rate=config.lr,
                buffer_size=config.buffer_size,
                learning_starts=config.learning_starts,
                batch_size=config.batch_size,
                train_freq=1,
                gradient_steps=config.gradient_steps,
                policy_kwargs={"net_arch": [config.hidden] * LAYERS},
                seed=config.seed,
                device="cpu",
            )

    @property
    def env_steps(self) -> int:
        return int(self.model.num_timesteps)

    def learn(self, env_steps: int, update: bool) -> None:
        self.model.gradient_steps = self.config.gradient_steps if update else 0
        self.model.learn(env_steps, reset_num_timesteps=False, progress_bar=False)

    def policy(self) -> AntPolicy:
        return export_actor(self.model)

    @staticmethod
    def saved_actor(model_path: Path, config: AntTrainingConfig) -> tuple[int, AntPolicy]:
        """The env steps and actor of a saved model (no env: only the networks are needed)."""
        model = SAC.load(model_path, device="cpu")
        return int(model.num_timesteps), export_actor(model)

    def save(self, out: Path) -> None:
        _atomic_save(self.model.save, out / self.model_file)
        _atomic_save(self.model.save_replay_buffer, out / self.buffer_file)


class TorchLearner:
    """gcrsl.ant.sac's SAC on the env (config.sac "gcrsl"): model sac.pt, buffer replay.pt.
    It steps the env as SB3's off-policy loop does: uniform random actions for the first
    `learning_starts` env steps (the loaded policy's with `init_from`), each transition
    stored with its true next observation (the terminal one where an episode ended) and
    `terminated` only for falls, then `gradient_steps` updates per vectorised step."""

    model_file, buffer_file = "sac.pt", "replay.pt"

    def __init__(self, env: AntReachingVecEnv, config: AntTrainingConfig, out: Path) -> None:
        self.env, self.config = env, config
        settings = gcrsl_sac.SACSettings(
            hidden=config.hidden,
            lr=config.lr,
            batch_size=config.batch_size,
            buffer_size=config.buffer_size,
        )
        self.sac = gcrsl_sac.SAC(settings, config.seed)
        self.buffer = gcrsl_sac.ReplayBuffer(config.buffer_size, INPUT_DIM, ACTION_DIM)
        self.random_actions = np.random.default_rng([2, config.seed])  # before learning starts
        self.num_timesteps, self.obs = 0, None
        self.resumed, self.parent_steps = (out / self.model_file).exists(), None
        if self.resumed:
            state = gcrsl_sac.load_checkpoint(out / self.model_file)
            self.sac.load_state_dict(state["sac"])
            self.num_timesteps = state["env_steps"]
            self.random_actions.bit_generator.state = state["random_actions"]
            if (out / self.buffer_file).exists():
                buffer = gcrsl_sac.load_checkpoint(out / self.buffer_file)
                self.buffer.load_state_dict(buffer)
                # the buffer is written first: one saved after its model's last save (a
                # crash between the two writes) holds the transitions the model has not seen
                ahead = buffer.get("env_steps", self.num_timesteps) - self.num_timesteps
                if ahead > 0:
                    self.buffer.drop_newest(ahead)
                    print(
                        f"ant-policy: {out / self.buffer_file} was saved {ahead} env steps "
                        f"after {self.model_file}; dropped those transitions",
                        flush=True,
                    )
        elif config.init_from:
            parent_dir = Path(config.init_from).expanduser()
            parent = gcrsl_sac.load_checkpoint(parent_dir / self.model_file)
            self.sac.load_state_dict(parent["sac"], resume=False)
            self.parent_steps = int(parent["env_steps"])

    @property
    def env_steps(self) -> int:
        return self.num_timesteps

    def learn(self, env_steps: int, update: bool) -> None:
        config, env = self.config, self.env
        if self.obs is None:
            self.obs = env.reset()
        end = self.num_timesteps + env_steps
        while self.num_timesteps < end:
            if self.num_timesteps < config.learning_starts and not config.init_from:
                actions = self.random_actions.uniform(-1, 1, size=(env.num_envs, ACTION_DIM))
            else:
                actions = self.sac.act(torch.from_numpy(self.obs)).numpy()
            obs, reward, done, infos = env.step(actions)
            next_obs, terminated = obs.copy(), np.zeros(env.num_envs, dtype=np.float32)
            for i in np.flatnonzero(done):
                next_obs[i] = infos[i]["terminal_observation"]
                terminated[i] = not infos[i]["TimeLimit.truncated"]
            self.buffer.add(
                obs=torch.from_numpy(self.obs),
                actions=torch.from_numpy(actions.astype(np.float32)),
                rewards=torch.from_numpy(reward),
                next_obs=torch.from_numpy(next_obs),
                terminated=torch.from_numpy(terminated),
            )
            self.obs = obs
            self.num_timesteps += env.num_envs
            if update and self.num_timesteps > config.learning_starts:
                for _ in range(config.gradient_steps):
                    self.sac.update(self.buffer.sample(config.batch_size, self.sac.generator))

    def policy(self) -> AntPolicy:
        return _actor(self.sac.actor.state_dict(), self.config.hidden)

    @staticmethod
    def saved_actor(model_path: Path, config: AntTrainingConfig) -> tuple[int, AntPolicy]:
        """The env steps and actor of a saved model."""
        state = gcrsl_sac.load_checkpoint(model_path)
        return int(state["env_steps"]), _actor(state["sac"]["actor"], config.hidden)

    def save(self, out: Path) -> None:
        state = {
            "sac": self.sac.state_dict(),
            "env_steps": self.num_timesteps,
            "random_actions": self.random_actions.bit_generator.state,
        }
        # the buffer first: the model file is what marks a run resumable, and a buffer
        # saved without its model is rolled back to the model's env steps on resume
        buffer = {**self.buffer.state_dict(), "env_steps": self.num_timesteps}
        gcrsl_sac.save_checkpoint(buffer, out / self.buffer_file)
        gcrsl_sac.save_checkpoint(state, out / self.model_file)


def _actor(state: dict, hidden: int) -> AntPolicy:
    """A detached AntPolicy copy (eval mode) of gcrsl.ant.sac's actor weights."""
    policy = AntPolicy(hidden=hidden)
    policy.load_state_dict(state)
    return policy.eval()


LEARNERS = {"sb3": SB3Learner, "gcrsl": TorchLearner}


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
