"""L ablation (paper Fig. 6 left): importance samples L in {5, 100, 500, 1000} of the Q
estimator, for GCReinSL-RvS on pointmaze-large, five seeds each, RvS as the reference.

Labels are computed once per (dataset, seed, L) and shared through the label cache.

    python sweeps/l_ablation.py --preset smoke
"""

from __future__ import annotations

from sweeps.common import SweepSpec, ablation_runs, main_guard

L_VALUES = [5, 100, 500, 1000]


def build(args) -> SweepSpec:
    bad = [x for x in args.L if x < 1]
    if bad:
        raise SystemExit(f"sweep: error: L must be >= 1, got {bad[0]}")
    runs = ablation_runs(
        args, "gcreinsl-rvs", args.L, lambda n: {"vae_samples": n}, reference="rvs"
    )
    options = {"L": args.L, "datasets": args.datasets}
    return SweepSpec(name="l_ablation", swept="L", runs=runs, options=options)


def extend(parser) -> None:
    parser.add_argument("--L", type=int, nargs="+", default=L_VALUES, help="sample counts to sweep")


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], ["pointmaze-large"], extend)
