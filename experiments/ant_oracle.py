"""The antmaze oracle's path rule, chosen on selection pairs: waypoints or a pursuit point.

    python -m experiments.ant_oracle --weights W.pt --record R.json [--lookaheads 0 2 4]
        [--actions mean|sampled]

For each lookahead (0: the reference's cell-centre waypoints, each reached within 0.45 m;
M > 0: the point M metres ahead on the planned path, `gcrsl.control.PursuitPlanner`) and
each antmaze, the oracle (planner plus the walker W, acting with --actions: its mean action,
the oracle's default, or sampled as the collection acts) is measured
- on selection pairs: 6 start → goal cell pairs per maze, drawn with seed 0 among the pairs
  whose planned path is as long as the test pairs' (`selection_pairs`), none a test pair in
  either direction;
- on the test pairs, at the paper's horizons.
The lookahead is chosen on the selection pairs alone (the best mean success over the three
mazes, ties to the smaller lookahead); the test pairs are recorded for every lookahead so
that a reader can check the choice, not make it. The record R is written atomically.
"""

from __future__ import annotations

import argparse
import itertools
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch

from experiments.ant_walker import ANTMAZES
from gcrsl.control import ANT_ACTIONS, ANT_ORACLE_ACTIONS
from gcrsl.evaluate import evaluate, reference_policy
from gcrsl.files import atomic_write_json
from gcrsl.mazes import TestPair, get_task
from gcrsl.planner import shortest_path

SELECTION_PAIRS = 6


def selection_pairs(dataset: str, k: int = SELECTION_PAIRS, seed: int = 0) -> list[TestPair]:
    """k pairs as long as the test pairs (planned path, cells), none of them a test pair.

    Their paths are between the test pairs' shortest and longest; where fewer than k such
    pairs exist (umaze has none), the lower bound drops a cell at a time until k do. Time
    is what the horizon bounds, so shorter pairs would favour a slow, careful rule."""
    task = get_task(dataset)
    lengths = [len(shortest_path(task, p.start, p.goal)) - 1 for p in task.test_pairs]
    test = {(p.start, p.goal) for p in task.test_pairs}
    test |= {(g, s) for s, g in test}
    others = {
        (s, g): len(shortest_path(task, s, g)) - 1
        for s, g in itertools.permutations(task.free_cells, 2)
        if (s, g) not in test
    }
    low = min(lengths)
    while low > 1 and sum(low <= n <= max(lengths) for n in others.values()) < k:
        low -= 1
    candidates = [TestPair(*p) for p, n in others.items() if low <= n <= max(lengths)]
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(candidates), size=min(k, len(candidates)), replace=False)
    return [candidates[i] for i in sorted(chosen)]


def measure(weights: Path, lookahead: float, episodes: int, actions: str) -> dict:
    """Oracle success and mean episode length per maze, on selection and test pairs."""
    row: dict = {"lookahead": lookahead, "actions": actions, "selection": {}, "test": {}}
    for name in ANTMAZES:
        for part, pairs in (("selection", selection_pairs(name)), ("test", None)):
            policy = reference_policy(
                "oracle", name, 0, weights, ant_lookahead=lookahead, ant_actions=actions
            )
            result = evaluate(policy, name, episodes, seed=0, pairs=pairs)
            row[part][name] = {
                "success": result.success,
                "success_per_pair": result.success_per_pair,
                "mean_length_per_pair": result.mean_length_per_pair,
                "horizon": result.horizon,
            }
    return row


def timed_measure(weights: Path, lookahead: float, episodes: int, actions: str) -> dict:
    started = time.perf_counter()
    row = measure(weights, lookahead, episodes, actions)
    return {**row, "wall_s": time.perf_counter() - started}


def mean_success(row: dict, part: str) -> float:
    return float(np.mean([v["success"] for v in row[part].values()]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, required=True, help="an ant_policy.pt walker")
    parser.add_argument("--record", type=Path, required=True, help="JSON record to write")
    parser.add_argument(
        "--lookaheads", type=float, nargs="+", default=[0.0, 1.0, 2.0, 3.0, 4.0, 6.0]
    )
    parser.add_argument("--episodes", type=int, default=10, help="episodes per pair")
    parser.add_argument("--jobs", type=int, default=1, help="lookaheads measured at once")
    parser.add_argument(
        "--actions", choices=ANT_ACTIONS, default=ANT_ORACLE_ACTIONS, help="how the walker acts"
    )
    args = parser.parse_args()
    if not args.weights.is_file():
        parser.error(f"--weights {args.weights}: no such file")
    if bad := [m for m in args.lookaheads if not m >= 0]:
        parser.error(f"--lookaheads {bad[0]}: must be >= 0 metres (0: waypoints)")
    if args.episodes < 1:
        parser.error(f"--episodes {args.episodes}: must be >= 1")
    if args.jobs < 1:
        parser.error(f"--jobs {args.jobs}: must be >= 1")
    weights = args.weights.resolve()
    jobs = [(weights, lookahead, args.episodes, args.actions) for lookahead in args.lookaheads]
    with ProcessPoolExecutor(args.jobs, initializer=torch.set_num_threads, initargs=(1,)) as pool:
        rows = list(pool.map(timed_measure, *zip(*jobs, strict=True)))
    for row in rows:
        lookahead = row["lookahead"]
        print(
            f"lookahead {lookahead:g} m: selection "
            + ", ".join(
                f"{k.removeprefix('antmaze-')} {v['success']:.2f}"
                for k, v in row["selection"].items()
            )
            + "; test "
            + ", ".join(
                f"{k.removeprefix('antmaze-')} {v['success']:.2f}" for k, v in row["test"].items()
            )
            + f" ({row['wall_s']:.0f} s)",
            flush=True,
        )
    # max keeps the first of equals, and the rows are in the order given: sort them first
    by_lookahead = sorted(rows, key=lambda r: r["lookahead"])
    chosen = max(by_lookahead, key=lambda r: mean_success(r, "selection"))["lookahead"]
    atomic_write_json(
        args.record,
        {
            "about": "the antmaze oracle's path rule, chosen on selection pairs",
            "command": "python -m experiments.ant_oracle --weights W --record R --lookaheads "
            + " ".join(f"{m:g}" for m in args.lookaheads)
            + f" --episodes {args.episodes} --actions {args.actions}",
            "weights": weights.name,
            "actions": args.actions,
            "selection_pairs": {
                name: [p.label for p in selection_pairs(name)] for name in ANTMAZES
            },
            "chosen_lookahead": chosen,
            "rows": rows,
        },
    )
    print(f"chosen on the selection pairs: lookahead {chosen:g} m")


if __name__ == "__main__":
    main()
