"""Table 1: DT, Reinformer and GCReinSL-DT on D4RL's six antmaze-v2 datasets, through the
platform, scored by D4RL's normalized score (best and last per seed).

The data are collected by D4RL's protocol with our walker (`gcrsl collect antmaze-v2-*`,
docs/datasets.md), or a user's own D4RL file (`--data FILE`, one dataset). The three methods
are configs of the DT-family code that differ in what the model is conditioned on:

- dt: DT with returns-to-go (condition=return: Reinformer's r' = 100 r + 1, the target
  return the data's largest, lowered by 1 a step);
- reinformer: GCReinSL-DT's expectile head on the return-to-go (condition=return, m 0.99,
  the predicted return written as it is), Zhuang et al. 2024;
- gcreinsl-dt: the paper's method, its Q a density of hindsight goals, the evaluation goal
  given at inference (docs/reproduction.md, *Table 1*, says why).

All three use our DT block (3 blocks of width 128, 1 head) at the paper's K, m and steps
per dataset (appendix D, tables 2-4), where Reinformer's own is 4 blocks of 256 with 8
heads and LAMB (docs/benchmarks.md gives the cost difference). The paper preset follows
Reinformer's protocol: an evaluation every 5,000 updates on 100 episodes; the report gives
the best of those per seed (which selects on the evaluation task, as the paper's "best
score" does) and the last.

    python sweeps/table1.py --dry-run
    python sweeps/table1.py --preset smoke --datasets antmaze-v2-umaze --seeds 1
    python sweeps/table1.py --datasets antmaze-v2-umaze antmaze-v2-medium-play --seeds 1
    ray job submit --working-dir . -- python sweeps/table1.py --seeds 3
    python -m sweeps.table1_report --records experiments/results/table1_*.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gcrsl.mazes import D4RL_TASKS
from sweeps.driver import main_guard
from sweeps.options import RunSpec, SweepOptions, SweepSpec, make_config

METHODS = {  # label -> (algo, config keys)
    "dt": ("dt", {"condition": "return"}),
    "reinformer": ("gcreinsl-dt", {"condition": "return"}),
    "gcreinsl-dt": ("gcreinsl-dt", {}),
}
SMOKE_TRANSITIONS = 5_000  # the smoke preset's collections: five 1000-step episodes
EVAL_EVERY = 5_000  # Reinformer: an evaluation every 5,000 updates ...
EVAL_EPISODES = 100  # ... on 100 episodes
ORDER = (  # the order to run them in: the most information per CPU-hour first (issue text)
    "antmaze-v2-umaze",
    "antmaze-v2-medium-play",
    "antmaze-v2-large-play",
    "antmaze-v2-umaze-diverse",
    "antmaze-v2-medium-diverse",
    "antmaze-v2-large-diverse",
)
DEFAULT_DATASETS = list(ORDER)  # --datasets when none are given


def protocol_keys(preset: str) -> dict:
    """Reinformer's evaluation protocol (paper preset); the smoke preset keeps its own."""
    if preset != "paper":
        return {}
    return {
        "eval_every": EVAL_EVERY,
        "eval_episodes": EVAL_EPISODES,
        "final_eval_episodes": EVAL_EPISODES,
        "eval_schedule": "linear",
    }


def build(options: SweepOptions) -> SweepSpec:
    own = options.extra
    bad = [d for d in options.datasets if d not in D4RL_TASKS]
    if bad:
        raise SystemExit(
            f"sweep: error: Table 1 is D4RL's antmaze-v2: {bad[0]!r} is not one of "
            f"{', '.join(D4RL_TASKS)}"
        )
    data = own["data"]
    if data is not None:
        data = Path(data).expanduser().resolve()
        if len(options.datasets) != 1:
            raise SystemExit("sweep: error: --data FILE is one dataset: name it with --datasets")
        if not data.exists():
            raise SystemExit(f"sweep: error: --data {data}: no such file or directory")
    transitions = own["transitions"]
    if transitions is not None and transitions < 1:
        raise SystemExit(f"sweep: error: --transitions must be >= 1, got {transitions}")
    methods = own["methods"] or list(METHODS)
    keys = protocol_keys(options.preset)
    if transitions is None and options.preset == "smoke":
        transitions = SMOKE_TRANSITIONS
    if transitions is not None:
        keys["transitions"] = transitions
    if data is not None:
        keys["data"] = str(data)
    runs = []
    for dataset in options.datasets:
        for label in methods:
            algo, method_keys = METHODS[label]
            for seed in options.run_seeds:
                config = make_config(options, algo, dataset, seed, {**keys, **method_keys})
                runs.append(RunSpec(config, series=dataset, method=label))
    identity = {"datasets": options.datasets, "methods": methods}
    if transitions is not None:
        identity["transitions"] = transitions
    if data is not None:
        identity["data"] = str(data)
    return SweepSpec(name="table1", swept="method", runs=runs, options=identity)


def extend(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--methods",
        nargs="+",
        choices=list(METHODS),
        metavar="METHOD",
        help=f"of {', '.join(METHODS)} (default: all three)",
    )
    parser.add_argument(
        "--transitions",
        type=int,
        help=f"size of each collected dataset (default: D4RL's 10^6; smoke {SMOKE_TRANSITIONS})",
    )
    parser.add_argument(
        "--data",
        metavar="FILE",
        help="a D4RL antmaze-v2 hdf5 file to train on instead of a collection; one "
        "dataset, named with --datasets",
    )


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], DEFAULT_DATASETS, extend)
