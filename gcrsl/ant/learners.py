"""The two SAC learners of the ant policy behind one interface (`LEARNERS`): SB3Learner,
stable-baselines3's, and TorchLearner, gcrsl.ant.sac's; each trains on the arena, saves and
resumes its model and buffer, and gives its actor as an AntPolicy."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import SAC

from gcrsl.ant import sac as gcrsl_sac
from gcrsl.ant.policy import (
    ACTION_DIM,
    INPUT_DIM,
    LAYERS,
    AntPolicy,
    AntTrainingConfig,
)
from gcrsl.ant.reaching_env import AntReachingVecEnv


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


def _atomic_save(save, path: Path) -> None:
    """SB3 writes where it is told; write beside the target, fsync, then rename over it."""
    tmp = path.with_name(f".{path.name}.tmp")
    save(tmp)
    written = tmp if tmp.exists() else Path(f"{tmp}.zip")  # SB3 may add .zip
    with open(written, "rb") as f:
        os.fsync(f.fileno())
    os.replace(written, path)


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
