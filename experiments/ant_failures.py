"""Why the antmaze oracle fails, and how fast the walker goes: two diagnostics for issue 11.

    python -m experiments.ant_failures episodes antmaze-large [--lookahead 1] [--actions mean]
        [--test] [--episodes 10] [--record R.json]
    python -m experiments.ant_failures pace [--targets 0.75 1 1.5 2 4] [--actions mean]
        [--ants 100] [--record R.json]

`episodes`: the oracle (planner plus the shipped walker, or --weights) on the maze's
selection pairs (experiments.ant_oracle.selection_pairs; --test: the test pairs), and each
episode's outcome: reached its goal, fell first (gcrsl.ant.policy.fallen, before the
episode ended), or timed out upright. A fall is logged with the step and the torso's planar
speed (m/s) at that step.

`pace`: in the open arena, ants start at rest with random headings and walk toward a target
held D metres ahead in a fixed random direction for 250 steps (12.5 s). Reported per D: the
median and mean speed along that direction over steps 50-250 (m/s, after the start-up),
and the fraction that fell. It shows what speed the walker settles to when it is always
D metres from its target, which is what a pursuit point D ahead asks of it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from experiments.ant_oracle import selection_pairs
from experiments.ant_walker import ANTMAZES
from gcrsl.ant.policy import ARENA, SHIPPED_WEIGHTS, AntPolicy, fallen
from gcrsl.control import ANT_ACTIONS, ANT_LOOKAHEAD, ANT_ORACLE_ACTIONS
from gcrsl.evaluate import OraclePolicy, evaluate
from gcrsl.files import atomic_write_json
from gcrsl.mazes import get_task
from gcrsl.sim import AntMazeBatch

PACE_STEPS, PACE_WARMUP, STEP_SECONDS = 250, 50, 0.05


class _FallRecorder:
    """Wraps the oracle: notes the first step at which each episode's ant has fallen."""

    def __init__(self, oracle: OraclePolicy):
        self.oracle = oracle
        self.first_fall: np.ndarray = np.zeros(0, dtype=np.int64)
        self.speed: np.ndarray = np.zeros(0)
        self.t = 0

    def reset(self, batch_size: int) -> None:
        self.oracle.reset(batch_size)
        self.first_fall = np.full(batch_size, -1)
        self.speed = np.full(batch_size, np.nan)
        self.t = 0

    def __call__(self, observations: np.ndarray, goals: np.ndarray) -> np.ndarray:
        new = fallen(observations) & (self.first_fall < 0)
        self.first_fall[new] = self.t
        self.speed[new] = np.hypot(observations[new, 15], observations[new, 16])
        self.t += 1
        return self.oracle(observations, goals)


def episodes(args: argparse.Namespace) -> dict:
    task = get_task(args.dataset)
    oracle = OraclePolicy(task, args.weights, 0, args.lookahead, args.actions)
    recorder = _FallRecorder(oracle)
    pairs = None if args.test else selection_pairs(args.dataset)
    result = evaluate(recorder, args.dataset, args.episodes, seed=0, pairs=pairs)
    lengths = np.asarray(result.episode_lengths)
    reached = np.asarray(result.episode_success)
    # the recorder sees step t's observation before the step: a fall at t < length is in
    # the episode; one at t == length came after its end
    fell = (recorder.first_fall >= 0) & (recorder.first_fall < lengths)
    falls = [
        {"step": int(recorder.first_fall[i]), "speed": round(float(recorder.speed[i]), 2)}
        for i in np.flatnonzero(fell & ~reached)
    ]
    return {
        "dataset": args.dataset,
        "pairs": "test" if args.test else "selection",
        "lookahead": args.lookahead,
        "actions": args.actions,
        "episodes": len(lengths),
        "success": result.success,
        "reached": int(reached.sum()),
        "failed_fell": int((fell & ~reached).sum()),
        "failed_upright": int((~fell & ~reached).sum()),
        "reached_after_a_fall": int((fell & reached).sum()),
        "median_length_reached": float(np.median(lengths[reached])) if reached.any() else None,
        "falls_that_failed": falls,
    }


def pace(args: argparse.Namespace) -> dict:
    policy = AntPolicy.load(args.weights or SHIPPED_WEIGHTS)
    rows = []
    for distance in args.targets:
        rng, action_rng = np.random.default_rng(0), np.random.default_rng([1, 0])
        sims = AntMazeBatch(ARENA, args.ants)
        sims.reset(
            np.arange(args.ants), np.zeros((args.ants, 2)), rng.uniform(-np.pi, np.pi, args.ants)
        )
        angle = rng.uniform(0, 2 * np.pi, args.ants)
        direction = np.stack([np.cos(angle), np.sin(angle)], axis=1)
        obs, down, start = sims.obs, np.zeros(args.ants, dtype=bool), None
        for t in range(PACE_STEPS):
            if t == PACE_WARMUP:
                start = obs[:, :2].copy()
            targets = obs[:, :2] + distance * direction
            obs = sims.step(
                policy.act(obs, targets, action_rng if args.actions == "sampled" else None)
            )
            down |= fallen(obs)
        sims.close()
        seconds = (PACE_STEPS - PACE_WARMUP) * STEP_SECONDS
        along = np.einsum("ij,ij->i", obs[:, :2] - start, direction) / seconds
        rows.append(
            {
                "target_m": distance,
                "median_speed": float(np.median(along)),
                "mean_speed": float(along.mean()),
                "fell": float(down.mean()),
            }
        )
        print(
            f"target {distance:g} m ahead: speed median {rows[-1]['median_speed']:.2f} m/s, "
            f"mean {rows[-1]['mean_speed']:.2f}, fell {rows[-1]['fell']:.2f}",
            flush=True,
        )
    return {"actions": args.actions, "ants": args.ants, "steps": PACE_STEPS, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="mode", required=True)
    for mode in ("episodes", "pace"):
        p = sub.add_parser(mode)
        p.add_argument("--weights", type=Path, help="an ant_policy.pt (default: the shipped)")
        p.add_argument("--actions", choices=ANT_ACTIONS, default=ANT_ORACLE_ACTIONS)
        p.add_argument("--record", type=Path, help="also write the result here (JSON)")
        if mode == "episodes":
            p.add_argument("dataset", choices=ANTMAZES)
            p.add_argument("--lookahead", type=float, default=ANT_LOOKAHEAD, help="metres")
            p.add_argument("--test", action="store_true", help="the test pairs, not selection")
            p.add_argument("--episodes", type=int, default=10, help="episodes per pair")
        else:
            p.add_argument("--targets", type=float, nargs="+", default=[0.75, 1, 1.5, 2, 4])
            p.add_argument("--ants", type=int, default=100)
    args = parser.parse_args()
    if args.weights is not None and not args.weights.is_file():
        parser.error(f"--weights {args.weights}: no such file")
    if args.mode == "episodes" and not args.lookahead >= 0:
        parser.error(f"--lookahead {args.lookahead}: must be >= 0 metres (0: waypoints)")
    if args.mode == "episodes" and args.episodes < 1:
        parser.error(f"--episodes {args.episodes}: must be >= 1")
    if args.mode == "pace" and (args.ants < 1 or not all(d > 0 for d in args.targets)):
        parser.error("--ants must be >= 1 and every --targets distance > 0 metres")
    torch.set_num_threads(1)
    out = episodes(args) if args.mode == "episodes" else pace(args)
    if args.mode == "episodes":
        print({k: v for k, v in out.items() if k != "falls_that_failed"})
        print(
            "falls that failed (step, m/s):",
            [(f["step"], f["speed"]) for f in out["falls_that_failed"]],
        )
    if args.record:
        atomic_write_json(
            args.record,
            {"command": " ".join(["python -m experiments.ant_failures", *sys.argv[1:]]), **out},
        )


if __name__ == "__main__":
    main()
