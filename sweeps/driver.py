"""Running a sweep end to end: `main_guard` parses, `run_sweep` checks, runs and closes it.

A stop (SIGTERM from `ray job stop`, or Ctrl-C) marks the open MLflow runs KILLED and
leaves through `SweepStopped`; `--dry-run` prints the trials and the expected wall time.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from sweeps.budget import MissingMeasurement, estimate_sweep
from sweeps.cluster import Cluster, connect
from sweeps.options import (
    Build,
    SweepOptions,
    SweepSpec,
    base_parser,
    parse_options,
    platform_config,
)
from sweeps.plan import (
    LabelsDone,
    check_datasets,
    label_cache_state,
    label_identity,
    missing_datasets,
    precompute_labels,
    resolve_paths,
    trial_order,
)
from sweeps.tracking import SweepTracker
from sweeps.tuner import make_tuner, open_parent_run
from trainables.payload import SweepPaths

if TYPE_CHECKING:
    from ray.tune import ResultGrid

    from sweeps.mlflow_callback import MLflowSweepCallback


def run_sweep(spec: SweepSpec, options: SweepOptions) -> int:
    """Run (or resume) the sweep, log it to MLflow, attach the report. Returns the number
    of trials that failed for good.

    In order: paths and platform options (checked before Ray starts), the cluster, the
    expected wall time, the MLflow parent run and the signal handlers, label sets (only with
    --precompute-labels), Tune (new or restored), and the books closed at the end."""
    from sweeps.mlflow_callback import MLflowSweepCallback  # imports ray

    paths = resolve_paths(options)
    spec.runs = [
        dataclasses.replace(r, config=platform_config(r.config, options)) for r in spec.runs
    ]
    check_datasets(spec, paths)
    if spec.search is not None and options.trial_order != "labels":
        raise SystemExit(
            f"sweep: error: --trial-order {options.trial_order} needs a grid of runs; a "
            "searcher's trials are not known in advance"
        )
    name = f"{spec.name}-{options.preset}-{spec.key()}"
    if options.trial_order != "labels":  # another grid order is another Tune experiment to resume
        name += f"-by-{options.trial_order}"
    started = time.time()
    if options.fresh:
        name += f"-{int(started)}"
    experiment_path = f"{paths.storage.rstrip('/')}/{name}"
    if options.dry_run:
        return dry_run(spec, options, paths, experiment_path)
    cluster = connect(options)
    print_budget(spec, cluster.cpus, options.cpus_per_trial, options.trial_order, paths)
    tracker = open_parent_run(spec, options, paths, experiment_path)
    _end_on_signals(tracker)
    try:
        label_jobs = []
        if options.precompute_labels:
            label_jobs = precompute_labels(spec, paths, options.gpus_per_trial)
        callback = MLflowSweepCallback(tracker, spec)
        tuner = make_tuner(spec, options, paths, name, experiment_path, callback)
        results = tuner.fit()
        if _STOPPED:  # Tune swallowed the stop: the runs are already KILLED
            raise SweepStopped(128 + _STOPPED[0])
        return close_sweep(spec, tracker, callback, results, label_jobs, started, cluster)
    except BaseException as exc:
        if _STOPPED:  # whatever the stop turned into on its way out, the runs stay KILLED
            raise SweepStopped(128 + _STOPPED[0]) from exc
        tracker.end_open_children("FAILED", f"sweep driver stopped: {exc!r}")
        tracker.end(tracker.parent_id, "FAILED", error=repr(exc))
        raise


def smoke_caption(spec: SweepSpec, build: Build, options: SweepOptions) -> str:
    """What a smoke sweep's report says first: what the smoke preset shrank, that it cannot
    show the method's effect, and the paper preset's command with its expected wall time
    on this machine's CPUs (sweeps.budget)."""
    cfgs = [r.config.resolved() for r in spec.runs]
    steps = sorted({c.steps for c in cfgs})
    transitions = sorted({c.transitions for c in cfgs})
    paper_options = dataclasses.replace(options, preset="paper")
    paper = build(paper_options)
    configs = [platform_config(r.config, paper_options) for r in paper.runs]
    command = f"python sweeps/{Path(sys.argv[0]).name} --preset paper"
    try:
        cpus = os.cpu_count() or 1
        hours = estimate_sweep(configs, cpus, options.cpus_per_trial).wall_seconds / 3600
        cost = f"about {hours:.0f} h on {cpus} CPUs here"
    except MissingMeasurement as exc:
        cost = f"no estimate: {exc}"
    return (
        f"SMOKE RUN: {'/'.join(map(str, steps))} updates per run on "
        f"{'/'.join(f'{t:,}' for t in transitions)}-transition datasets, small networks and "
        "one small label set per dataset. It shows the platform working end to end; it "
        "cannot show the method's effect, so read nothing into these numbers. The paper's "
        f"settings: `{command}` ({cost})."
    )


def dry_run(spec: SweepSpec, options: SweepOptions, paths: SweepPaths, experiment_path: str) -> int:
    """What `run_sweep` would start, printed; starts nothing. Returns 0 (no trial failed)."""
    address = options.address or os.environ.get("RAY_ADDRESS")
    cpus = connect(options).cpus if address and address != "local" else os.cpu_count() or 1
    if spec.search is not None:
        print(
            f"sweep: {spec.name}: {spec.num_samples} trials drawn by {type(spec.search).__name__}"
        )
    else:
        order = trial_order(spec.runs, options.trial_order)
        print(f"sweep: {spec.name}: {len(order)} trials, in the order they would start:")
        for k, i in enumerate(order, 1):
            cfg = spec.runs[i].config.resolved()
            print(f"  {k:3d}. {spec.runs[i].name}  {cfg.dataset}, {cfg.steps} updates")
    state = "a new one" if options.fresh else "resumed if it exists"
    print(f"sweep: Tune experiment {experiment_path} ({state})")
    print(f"sweep: datasets in {paths.data_dir or '$GCRSL_DATA_DIR on each node'}")
    print_budget(spec, cpus, options.cpus_per_trial, options.trial_order, paths)
    if spec.caption:
        print(f"sweep: {spec.caption}")
    print("sweep: dry run, nothing started", flush=True)
    return 0


def print_budget(
    spec: SweepSpec,
    cpus: int,
    cpus_per_trial: int,
    order: str = "labels",
    paths: SweepPaths | None = None,
) -> None:
    """Print the expected wall time (sweeps.budget), or why there is none; label sets
    already in the sweep's label cache cost nothing, datasets not yet in its local data
    dir cost their collection."""
    if spec.search is not None:
        return  # a searcher's trials are not known in advance
    configs = [spec.runs[i].config for i in trial_order(spec.runs, order)]
    cached: set[str] = set()
    partial: dict[str, LabelsDone] = {}
    if paths is not None:
        try:
            cached, partial = label_cache_state(configs, paths)
        except Exception as exc:  # an estimate must never stop a sweep (e.g. remote storage)
            print(f"sweep: the estimate counts every label set (cache unreadable: {exc})")
    missing = missing_datasets(configs, paths) if paths is not None else set()
    try:
        estimate = estimate_sweep(
            configs, cpus, cpus_per_trial, cached=cached, missing_data=missing, partial=partial
        )
    except MissingMeasurement as exc:
        print(f"sweep: no time estimate ({exc})", flush=True)
        return
    print(f"sweep: {estimate.summary()}", flush=True)


def close_sweep(
    spec: SweepSpec,
    tracker: SweepTracker,
    callback: MLflowSweepCallback,
    results: ResultGrid,
    label_jobs: list[dict],
    started: float,
    cluster: Cluster,
) -> int:
    """End every child run by its trial's final state, attach the report and the sweep's
    totals to the parent run, end it. Returns the number of trials that failed for good."""
    failed = callback.reconcile(results)
    report = tracker.publish_report()
    wall = time.time() - started
    summary = {
        "sweep/wall_seconds": wall,
        "sweep/trials": len(results),
        "sweep/failed_trials": failed,
        "sweep/label_cpu_seconds": sum(j["cpu_seconds"] for j in label_jobs),
        # label work done inside trials is part of the trials' CPU seconds
        "sweep/label_sets": len({label_identity(r.config) for r in spec.runs} - {None}),
        "sweep/trial_cpu_seconds": callback.trial_cpu_seconds(),
        "sweep/cluster_cpus": cluster.cpus,
    }
    summary["sweep/cpu_busy_fraction"] = (
        summary["sweep/trial_cpu_seconds"] + summary["sweep/label_cpu_seconds"]
    ) / (cluster.cpus * wall)
    tracker.log_metrics(tracker.parent_id, summary, step=0)
    tracker.end(
        tracker.parent_id,
        "FAILED" if failed else "FINISHED",
        error=f"{failed} trial(s) failed" if failed else None,
    )
    if report is not None:
        print(report.markdown(), flush=True)
    page = f"#/experiments/{tracker.experiment_id}/runs/{tracker.parent_id}"
    print(
        f"sweep: done in {wall:.0f} s; {failed} failed. Open the results with\n"
        f"  mlflow ui --backend-store-uri {tracker.tracking_uri}\n"
        f"and the sweep's run at http://127.0.0.1:5000/{page}?workflowType=machine_learning",
        flush=True,
    )
    return failed


class SweepStopped(SystemExit):
    """Raised in the driver on SIGTERM (ray job stop) after the open runs were marked KILLED."""


_STOPPED: list[int] = []  # signals received; once set, nothing may mark the runs otherwise


def _end_on_signals(tracker: SweepTracker) -> None:
    """SIGTERM (`ray job stop`) and SIGINT (Ctrl-C) alike: mark the open runs KILLED, then
    leave through SystemExit so that Ray's own shutdown still runs. Tune's own SIGINT
    handler is switched off: it stops the trials and lets `fit` return normally, after
    which interrupted trials would look finished, with a mid-training score as "final"."""
    os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = "1"

    def handler(signum, frame):
        signal.signal(signum, signal.SIG_DFL)  # a second signal ends the process at once
        _STOPPED.append(signum)
        tracker.close("KILLED", f"sweep driver got signal {signal.Signals(signum).name}")
        raise SweepStopped(128 + signum)

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def main_guard(
    build: Build,
    description: str,
    default_datasets: list[str],
    extend: Callable[[argparse.ArgumentParser], None] | None = None,
) -> None:
    """Parse and check the options (once), build the spec, run it. `extend(parser)` adds
    the sweep's own options (SweepOptions.extra)."""
    parser = base_parser(description, default_datasets)
    if extend:
        extend(parser)
    options = parse_options(parser)
    spec = build(options)
    if options.preset == "smoke":
        spec.caption = smoke_caption(spec, build, options)
    failed = run_sweep(spec, options)
    sys.stdout.flush()
    if failed:
        raise SystemExit(f"sweep: {failed} trial(s) failed; their MLflow runs hold the errors")
