"""Hyperparameter search for GCReinSL-DT: Optuna's TPE sampler over m, K and the learning
rate, with ASHA stopping weak trials early at the evaluation points.

The Optuna study lives in an RDB storage: sqlite:///<project>/mlruns/optuna.db by default
(<storage>/optuna.db when the driver has no project dir, e.g. under `ray job submit` with
--storage), so that `optuna-dashboard sqlite:///mlruns/optuna.db` can open it; a resumed
search continues the same study, and --fresh starts a new one. That default file is on the
driver's (head's) local disk: on a cluster whose head is ephemeral (a KubeRay pod), pass
--optuna-storage with a database that outlives it (postgresql://..., or sqlite on a
persistent volume), or the study is lost with the head.

TPE learns only from finished trials, so --max-concurrent (default 4) caps how many run at
once: on a large cluster, without a cap, every trial would start before any result and the
search would be random.

    python sweeps/optuna_search.py --preset smoke --trials 6
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from sweeps import plan
from sweeps.driver import main_guard
from sweeps.options import RunSpec, SweepOptions, SweepSpec, make_config

M_RANGE = (0.7, 0.999)
K_CHOICES = [2, 5, 10, 20]
LR_RANGE = (5e-5, 1e-3)


DEFAULT_DATASETS = ["pointmaze-medium"]  # --datasets when none are given


def build(options: SweepOptions) -> SweepSpec:
    # deferred: optuna and ray are heavy, and only this build needs them
    import optuna
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    own = options.extra
    if own["trials"] < 1:
        raise SystemExit(f"sweep: error: --trials must be >= 1, got {own['trials']}")
    if own["max_concurrent"] < 1:
        raise SystemExit(
            f"sweep: error: --max-concurrent must be >= 1, got {own['max_concurrent']}"
        )
    dataset = options.datasets[0]
    # ASHA's rungs are every eval_every updates, so the search keeps the linear schedule
    # (and the preset's final episodes) instead of the paper preset's log-spaced one
    base = make_config(
        options, "gcreinsl-dt", dataset, 0, {"eval_schedule": "linear", "final_eval_episodes": None}
    )
    steps = base.resolved().steps
    eval_every = base.resolved().eval_every
    space = {
        "m": tune.uniform(*M_RANGE),
        "context": tune.choice(K_CHOICES),
        "lr": tune.loguniform(*LR_RANGE),
    }
    storage_url = own["optuna_storage"] or default_study_storage(options)
    if storage_url.startswith("sqlite:///"):
        Path(storage_url[len("sqlite:///") :]).parent.mkdir(parents=True, exist_ok=True)
    study = own["study"] or f"gcreinsl-dt-{dataset}-{options.preset}"
    if options.fresh:  # a new study, as --fresh makes a new Tune experiment
        study += f"-{int(time.time())}"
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
    run = RunSpec(base, series="gcreinsl-dt")
    return SweepSpec(
        name="optuna_search",
        swept="trial",
        runs=[run],
        search=search,
        space=space,
        scheduler=scheduler,
        num_samples=own["trials"],
        max_concurrent=own["max_concurrent"],
        options={
            "dataset": dataset,
            "trials": own["trials"],
            "study": study,
            "optuna_storage": storage_url,
        },
    )


def default_study_storage(options: SweepOptions) -> str:
    """sqlite under the project's mlruns/, else next to a local Tune storage."""
    project = plan.project_dir()
    if project is not None:
        return f"sqlite:///{project / 'mlruns' / 'optuna.db'}"
    storage = plan.resolve_paths(options).storage  # one-line error when neither is known
    if "://" in storage:
        raise SystemExit(
            f"sweep: error: --storage {storage} is remote, so there is no local default for "
            "the Optuna study; pass --optuna-storage (e.g. postgresql://...)"
        )
    return f"sqlite:///{Path(storage) / 'optuna.db'}"


def extend(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--trials", type=int, default=20, help="configurations to sample")
    parser.add_argument("--study", help="Optuna study name (default per dataset and preset)")
    parser.add_argument(
        "--optuna-storage",
        help="Optuna storage URL (default sqlite:///<project>/mlruns/optuna.db; use a database "
        "that outlives the head on a cluster)",
    )
    parser.add_argument(
        "--max-concurrent",
        type=int,
        default=4,
        help="trials at once (default 4): TPE learns only from finished trials",
    )


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], DEFAULT_DATASETS, extend)
