"""Ant costs on one thread: physics and policy per ant-step, and SAC's time per update.

    python -m benchmarks.ant_speed [--widths 256 128] [--steps 1200]

Physics: AntMazeBatch stepping 64 ants in antmaze-medium (what collection does); policy:
the AntPolicy forward for the same batch. SAC: stable-baselines3 with the training env of
gcrsl/ant_training.py (4 ants, one update per env step), wall time per update including
the env step, after a warm-up (needs the [ant] extra). Beside it, the update alone of a
minimal hand-written SAC (the two critics as one batched ensemble, fused Adam, foreach
Polyak averaging, no env step) on a random buffer: the measurement behind using SB3 rather
than writing our own (docs/datasets.md). Writes benchmarks/results/ant_speed.json.
"""

from __future__ import annotations

import argparse
import math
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


def own_sac_update_ms(width: int, updates: int = 500, repeats: int = 5) -> float:
    """ms per update of a minimal SAC at SB3's defaults (batch 256, 2 critics, lr 3e-4,
    automatic entropy): a lower bound for a hand-written SAC here, not a trainer."""
    obs_dim, act_dim, batch, n = 29, 8, 256, 100_000
    gen = torch.Generator().manual_seed(0)
    obs, next_obs = torch.randn(n, obs_dim, generator=gen), torch.randn(n, obs_dim, generator=gen)
    actions, rewards = torch.rand(n, act_dim, generator=gen) * 2 - 1, torch.randn(n, generator=gen)

    def ensemble(i: int, o: int) -> list[torch.nn.Parameter]:
        w = torch.randn(2, i, o, generator=gen) / math.sqrt(i)
        return [torch.nn.Parameter(w), torch.nn.Parameter(torch.zeros(2, 1, o))]

    critic = ensemble(obs_dim + act_dim, width) + ensemble(width, width) + ensemble(width, 1)
    target = [p.detach().clone() for p in critic]
    actor = torch.nn.Sequential(
        torch.nn.Linear(obs_dim, width), torch.nn.ReLU(), torch.nn.Linear(width, width),
        torch.nn.ReLU(), torch.nn.Linear(width, 2 * act_dim),
    )  # fmt: skip
    log_alpha = torch.zeros(1, requires_grad=True)
    opt_actor = torch.optim.Adam(actor.parameters(), 3e-4, fused=True)
    opt_critic = torch.optim.Adam(critic, 3e-4, fused=True)
    opt_alpha = torch.optim.Adam([log_alpha], 3e-4, fused=True)

    def q(params: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:  # (2, B)
        x = x.expand(2, *x.shape)
        for k in range(0, len(params), 2):
            x = torch.baddbmm(params[k + 1], x, params[k])
            x = torch.relu(x) if k < len(params) - 2 else x
        return x.squeeze(-1)

    def act(o: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = actor(o).chunk(2, -1)
        log_std = log_std.clamp(-20, 2)
        u = mean + log_std.exp() * torch.randn_like(mean)
        log_p = (-0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std).sum(-1)
        log_p = log_p - (2 * (math.log(2) - u - torch.nn.functional.softplus(-2 * u))).sum(-1)
        return torch.tanh(u), log_p

    def update() -> None:
        i = torch.randint(n, (batch,))
        o, a, r, o2 = obs[i], actions[i], rewards[i], next_obs[i]
        a_pi, log_p = act(o)
        alpha_loss = -(log_alpha * (log_p.detach() + act_dim)).mean()
        opt_alpha.zero_grad()
        alpha_loss.backward()
        opt_alpha.step()
        alpha = log_alpha.exp().detach()
        with torch.no_grad():
            a2, log_p2 = act(o2)
            y = r + 0.99 * (q(target, torch.cat([o2, a2], -1)).min(0).values - alpha * log_p2)
        critic_loss = 0.5 * (q(critic, torch.cat([o, a], -1)) - y).square().mean(1).sum()
        opt_critic.zero_grad()
        critic_loss.backward()
        opt_critic.step()
        actor_loss = (alpha * log_p - q(critic, torch.cat([o, a_pi], -1)).min(0).values).mean()
        opt_actor.zero_grad()
        actor_loss.backward()  # the critics' gradients it leaves are zeroed before their step
        opt_actor.step()
        with torch.no_grad():
            torch._foreach_lerp_(target, [p.detach() for p in critic], 0.005)

    for _ in range(100):  # warm-up
        update()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(updates):
            update()
        times.append((time.perf_counter() - start) / updates * 1e3)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--widths", type=int, nargs="+", default=[256, 128])
    parser.add_argument("--steps", type=int, default=1200, help="env steps timed per width")
    args = parser.parse_args()
    torch.set_num_threads(1)
    sim = per_ant_step_us()
    sac = {str(w): sac_update_ms(w, args.steps) for w in args.widths}
    own = {str(w): own_sac_update_ms(w) for w in args.widths}
    print(f"physics {sim['physics_us']:.0f} us/ant-step, policy {sim['policy_us']:.1f} us")
    for w, ms in sac.items():
        print(
            f"SAC {w} wide: stable-baselines3 {ms:.1f} ms per update (env step included), "
            f"hand-written {own[w]:.1f} ms (update only): {ms / own[w]:.2f}x"
        )
    result = {"threads": 1, "batch": BATCH, **sim, "sac_update_ms": sac, "own_sac_update_ms": own}
    path = write_result("ant_speed", result)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
