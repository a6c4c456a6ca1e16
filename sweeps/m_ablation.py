"""m ablation (paper Fig. 6 right, appendix D.1).

GCReinSL-RvS on pointmaze-medium with the expectile m in {0.7, 0.9, 0.99, 0.999}, five seeds
each, RvS (OCBC) with the same seeds drawn as the reference. Each seed's score is its final
success rate over the test pairs.

    python sweeps/m_ablation.py --preset smoke
    ray job submit --working-dir . -- python sweeps/m_ablation.py --preset paper
"""

from __future__ import annotations

from sweeps.common import SweepSpec, ablation_runs, check_unit_interval, main_guard

M_VALUES = [0.7, 0.9, 0.99, 0.999]


def build(args) -> SweepSpec:
    check_unit_interval("m", args.m)
    runs = ablation_runs(args, "gcreinsl-rvs", args.m, lambda m: {"m": m}, reference="rvs")
    options = {"m": args.m, "datasets": args.datasets}
    return SweepSpec(name="m_ablation", swept="m", runs=runs, options=options)


def extend(parser) -> None:
    parser.add_argument("--m", type=float, nargs="+", default=M_VALUES, help="expectiles to sweep")


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], ["pointmaze-medium"], extend)
