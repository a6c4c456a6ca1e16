"""L ablation (paper Fig. 6 left): importance samples L in {5, 100, 500, 1000} of the Q
estimator, for GCReinSL-RvS on pointmaze-large, five seeds each, RvS as the reference.

Labels are computed once per (dataset, seed, L) and shared through the label cache.

    python sweeps/l_ablation.py --preset smoke
"""

from __future__ import annotations

import argparse

from sweeps.driver import main_guard
from sweeps.options import SweepOptions, SweepSpec, ablation_runs

L_VALUES = [5, 100, 500, 1000]


DEFAULT_DATASETS = ["pointmaze-large"]  # --datasets when none are given


def build(options: SweepOptions) -> SweepSpec:
    samples = options.extra["L"]
    bad = [x for x in samples if x < 1]
    if bad:
        raise SystemExit(f"sweep: error: L must be >= 1, got {bad[0]}")
    runs = ablation_runs(options, "gcreinsl-rvs", "L", samples, reference="rvs")
    keys = {"L": samples, "datasets": options.datasets}
    return SweepSpec(name="l_ablation", swept="L", runs=runs, options=keys)


def extend(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--L", type=int, nargs="+", default=L_VALUES, help="sample counts to sweep")


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], DEFAULT_DATASETS, extend)
