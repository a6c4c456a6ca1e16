"""L ablation (paper Fig. 6 left): importance samples L in {5, 100, 500, 1000} of the Q
estimator, for GCReinSL-RvS on pointmaze-large, five seeds each, RvS as the reference.

Labels are computed once per (dataset, seed, L) and shared through the label cache.

    python sweeps/l_ablation.py --preset smoke
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sweeps.common import RunSpec, SweepSpec, main_guard, make_config

L_VALUES = [5, 100, 500, 1000]


def build(args) -> SweepSpec:
    bad = [x for x in args.L if x < 1]
    if bad:
        raise SystemExit(f"sweep: error: L must be >= 1, got {bad[0]}")
    several = len(args.datasets) > 1
    runs = []
    for dataset in args.datasets:
        tag = f"@{dataset}" if several else ""
        for samples in args.L:
            for seed in range(args.seeds):
                config = make_config(
                    "gcreinsl-rvs",
                    dataset,
                    seed,
                    args.preset,
                    args.smoke_steps,
                    vae_samples=samples,
                )
                runs.append(RunSpec(config, value=samples, series=f"gcreinsl-rvs{tag}"))
        for seed in range(args.seeds):
            config = make_config("rvs", dataset, seed, args.preset, args.smoke_steps)
            runs.append(RunSpec(config, value=None, series=f"rvs{tag}", reference=True))
    return SweepSpec(
        name="l_ablation", swept="L", runs=runs, options={"L": args.L, "datasets": args.datasets}
    )


def extend(parser) -> None:
    parser.add_argument("--L", type=int, nargs="+", default=L_VALUES, help="sample counts to sweep")


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], ["pointmaze-large"], extend)
