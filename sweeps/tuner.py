"""Tune and MLflow for a sweep: the trials' param space, the Tuner, the MLflow parent run."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from sweeps.options import RunSpec, SweepOptions, SweepSpec
from sweeps.plan import trial_order
from sweeps.tracking import SweepTracker
from sweeps.tracking_store import TAG_CAPTION
from trainables.payload import SweepPaths, TrialParams, TrialRun

if TYPE_CHECKING:
    from ray.tune import Callback, Trial, Tuner


def open_parent_run(
    spec: SweepSpec, options: SweepOptions, paths: SweepPaths, experiment_path: str
) -> SweepTracker:
    """The sweep's MLflow parent run (found again on a resume), with its options as params."""
    tracker = SweepTracker(
        paths.tracking_uri,
        options.experiment or spec.name,
        sweep_key=experiment_path,
        sweep_name=spec.name,
        swept=spec.swept,
        params={
            **spec.options,
            "preset": options.preset,
            "seeds": options.seeds,
            "first_seed": options.first_seed,
            "storage": paths.storage,
            "trials": len(spec.runs),
        },
        tags={
            "gcrsl.experiment_path": experiment_path,
            **(
                {TAG_CAPTION: spec.caption, "mlflow.note.content": spec.caption}
                if spec.caption
                else {}
            ),
        },
    )
    print(
        f"sweep: {spec.name} ({spec.num_samples if spec.search else len(spec.runs)} runs) -> "
        f"{experiment_path}\n"
        f"sweep: MLflow parent run {tracker.parent_id} at {paths.tracking_uri}",
        flush=True,
    )
    return tracker


def trial_param_space(spec: SweepSpec, options: SweepOptions, paths: SweepPaths) -> dict[str, Any]:
    """Tune's param_space: a grid over the runs (as TrialRun dicts, in trial order), or
    the one base run and the space a searcher samples."""
    from ray import tune  # deferred: ray is heavy

    space: dict[str, Any] = {"paths": paths.to_dict()}
    if spec.search is not None:
        space["run"] = trial_run(spec.runs[0], 0).to_dict()
        space["space"] = spec.space
        return space
    fail_name, fail_step = options.fail_run.rsplit(":", 1) if options.fail_run else (None, None)
    runs = []
    for i in trial_order(spec.runs, options.trial_order):
        run = trial_run(spec.runs[i], i)
        if run.name == fail_name:
            run = dataclasses.replace(run, fail_at_step=int(fail_step))
        runs.append(run.to_dict())
    space["run"] = tune.grid_search(runs)
    return space


def trial_run(run: RunSpec, order: int) -> TrialRun:
    """The trial payload of a run, `order` its index in the sweep's list."""
    return TrialRun(
        train=run.config.to_dict(),
        name=run.name,
        series=run.series,
        value=run.value,
        reference=run.reference,
        order=order,
    )


def make_tuner(
    spec: SweepSpec,
    options: SweepOptions,
    paths: SweepPaths,
    name: str,
    path: str,
    callback: Callback,
) -> Tuner:
    """A new Tuner, or the restored one when this sweep's Tune state exists (a resume)."""
    from ray import tune  # deferred: ray is heavy

    from trainables.gcrsl_trainable import train_gcrsl  # imports ray

    trainable = tune.with_resources(
        train_gcrsl, {"cpu": options.cpus_per_trial, "gpu": options.gpus_per_trial}
    )
    space = trial_param_space(spec, options, paths)
    if tune.Tuner.can_restore(path):
        print("sweep: resuming the earlier run of this sweep", flush=True)
        # the callback Tune calls after this is the pickled one; it rebinds to `callback`
        return tune.Tuner.restore(path, trainable, resume_errored=True, param_space=space)
    searched = spec.search is not None or spec.scheduler is not None
    tune_config = tune.TuneConfig(
        reuse_actors=True,
        trial_name_creator=_trial_name,
        trial_dirname_creator=lambda t: f"{_trial_name(t)}-{t.trial_id}",
        search_alg=spec.search,
        scheduler=spec.scheduler,
        num_samples=spec.num_samples,
        metric=spec.metric if searched else None,
        mode="max" if searched else None,
        max_concurrent_trials=spec.max_concurrent or None,
    )
    run_config = tune.RunConfig(
        name=name,
        storage_path=paths.storage,
        failure_config=tune.FailureConfig(max_failures=options.max_failures),
        checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
        callbacks=[callback],
        verbose=0,  # the callback prints one line per evaluation instead
    )
    return tune.Tuner(trainable, param_space=space, tune_config=tune_config, run_config=run_config)


def _trial_name(trial: Trial) -> str:
    """A trial's name: its run's, or its series and what a searcher sampled."""
    params = TrialParams.from_tune(trial.config)
    if params.space:
        values = "-".join(
            f"{k}{v:.3g}" if isinstance(v, float) else f"{k}{v}"
            for k, v in sorted(params.space.items())
        )
        return f"{params.run.series}-{values}"
    return params.run.name
