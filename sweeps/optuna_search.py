"""Hyperparameter search for GCReinSL-DT: Optuna's TPE sampler over m, K and the learning
rate, with ASHA stopping weak trials early at the evaluation points.

The Optuna study lives in persistent storage, sqlite:///<project>/mlruns/optuna.db by
default, so that `optuna-dashboard sqlite:///mlruns/optuna.db` can open it; a resumed
search continues the same study.

    python sweeps/optuna_search.py --preset smoke --trials 6
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sweeps.common import RunSpec, SweepSpec, main_guard, make_config, project_dir

M_RANGE = (0.7, 0.999)
K_CHOICES = [2, 5, 10, 20]
LR_RANGE = (5e-5, 1e-3)


def build(args) -> SweepSpec:
    import optuna
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    if args.trials < 1:
        raise SystemExit(f"sweep: error: --trials must be >= 1, got {args.trials}")
    dataset = args.datasets[0]
    base = make_config("gcreinsl-dt", dataset, 0, args.preset, args.smoke_steps)
    steps = base.resolved().steps
    eval_every = base.resolved().eval_every
    space = {
        "m": tune.uniform(*M_RANGE),
        "context": tune.choice(K_CHOICES),
        "lr": tune.loguniform(*LR_RANGE),
    }
    storage_url = args.optuna_storage or f"sqlite:///{project_dir() / 'mlruns' / 'optuna.db'}"
    if storage_url.startswith("sqlite:///"):
        Path(storage_url[len("sqlite:///") :]).parent.mkdir(parents=True, exist_ok=True)
    study = args.study or f"gcreinsl-dt-{dataset}-{args.preset}"
    search = OptunaSearch(
        metric="eval/success",
        mode="max",
        seed=0,
        study_name=study,
        storage=optuna.storages.RDBStorage(storage_url),
    )
    scheduler = ASHAScheduler(
        time_attr="step", max_t=steps, grace_period=eval_every, reduction_factor=2
    )
    run = RunSpec(base, value=None, series="gcreinsl-dt")
    return SweepSpec(
        name="optuna_search",
        swept="trial",
        runs=[run],
        search=search,
        space=space,
        scheduler=scheduler,
        num_samples=args.trials,
        options={
            "dataset": dataset,
            "trials": args.trials,
            "study": study,
            "optuna_storage": storage_url,
        },
    )


def extend(parser) -> None:
    parser.add_argument("--trials", type=int, default=20, help="configurations to sample")
    parser.add_argument("--study", help="Optuna study name (default per dataset and preset)")
    parser.add_argument("--optuna-storage", help="Optuna storage URL")


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], ["pointmaze-medium"], extend)
