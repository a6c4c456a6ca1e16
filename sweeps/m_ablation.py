"""m ablation (paper Fig. 6 right, appendix D.1).

GCReinSL-RvS on pointmaze-medium with the expectile m in {0.7, 0.9, 0.99, 0.999}, five seeds
each, RvS (OCBC) with the same seeds drawn as the reference. Each seed's score is its final
success rate over the test pairs.

    python sweeps/m_ablation.py --preset smoke
    ray job submit --working-dir . -- python sweeps/m_ablation.py --preset paper
"""

from __future__ import annotations

import argparse

from sweeps.driver import main_guard
from sweeps.options import SweepOptions, SweepSpec, ablation_runs, check_unit_interval

M_VALUES = [0.7, 0.9, 0.99, 0.999]


DEFAULT_DATASETS = ["pointmaze-medium"]  # --datasets when none are given


def build(options: SweepOptions) -> SweepSpec:
    m = options.extra["m"]
    check_unit_interval("m", m)
    runs = ablation_runs(options, "gcreinsl-rvs", "m", m, reference="rvs")
    keys = {"m": m, "datasets": options.datasets}
    return SweepSpec(name="m_ablation", swept="m", runs=runs, options=keys)


def extend(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--m", type=float, nargs="+", default=M_VALUES, help="expectiles to sweep")


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], DEFAULT_DATASETS, extend)
