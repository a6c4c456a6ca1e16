"""K ablation (paper appendix D.2): GCReinSL-DT context length K in {2, 5, 10, 20}.

Five seeds per K on pointmaze-medium; DT (OCBC) at the paper's K for the dataset is drawn as
the reference. K = 20 is the longest context (DT's default), K = 2 the shortest that is still
a sequence.

    python sweeps/k_ablation.py --preset smoke
"""

from __future__ import annotations

import argparse

from sweeps.driver import main_guard
from sweeps.options import SweepOptions, SweepSpec, ablation_runs

K_VALUES = [2, 5, 10, 20]


DEFAULT_DATASETS = ["pointmaze-medium"]  # --datasets when none are given


def build(options: SweepOptions) -> SweepSpec:
    contexts = options.extra["K"]
    bad = [k for k in contexts if k < 2]
    if bad:
        raise SystemExit(f"sweep: error: K must be >= 2, got {bad[0]}")
    runs = ablation_runs(options, "gcreinsl-dt", "K", contexts, reference="dt")
    keys = {"K": contexts, "datasets": options.datasets}
    return SweepSpec(name="k_ablation", swept="K", runs=runs, options=keys)


def extend(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--K", type=int, nargs="+", default=K_VALUES, help="contexts to sweep")


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], DEFAULT_DATASETS, extend)
