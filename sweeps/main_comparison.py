"""Main comparison (paper Fig. 4): OCBC, OCBC + SGDA, OCBC + TGDA and GCReinSL, for DT and
for RvS, on the three pointmaze stitching datasets, five seeds each.

In the report each dataset is a series and the method is on the x axis.

    python sweeps/main_comparison.py --preset smoke --families rvs
"""

from __future__ import annotations

import argparse

from gcrsl.datasets import COLLECTABLE
from sweeps.driver import main_guard
from sweeps.options import RunSpec, SweepOptions, SweepSpec, make_config

# (algo, augment); GCReinSL's None is its own default (labelled TGDA goals), as in
# sweeps/reproduce.py: "none" there would be the variant with its own trajectory's goals only
METHODS = {
    "rvs": [("rvs", "none"), ("rvs", "sgda"), ("rvs", "tgda"), ("gcreinsl-rvs", None)],
    "dt": [("dt", "none"), ("dt", "sgda"), ("dt", "tgda"), ("gcreinsl-dt", None)],
}


DEFAULT_DATASETS = list(COLLECTABLE)  # --datasets when none are given


def build(options: SweepOptions) -> SweepSpec:
    families = options.extra["families"]
    runs = []
    for family in families:
        for algo, augment in METHODS[family]:
            label = algo if augment in ("none", None) else f"{algo}+{augment}"
            for dataset in options.datasets:
                for seed in options.run_seeds:
                    config = make_config(options, algo, dataset, seed, {"augment": augment})
                    runs.append(RunSpec(config, series=dataset, method=label))
    return SweepSpec(
        name="main_comparison",
        swept="method",
        runs=runs,
        options={"families": families, "datasets": options.datasets},
    )


def extend(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--families",
        nargs="+",
        choices=sorted(METHODS),
        default=["dt", "rvs"],
        help="which OCBC families to compare",
    )


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], DEFAULT_DATASETS, extend)
