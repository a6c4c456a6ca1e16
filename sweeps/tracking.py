"""MLflow bookkeeping of sweeps: with sweeps.tracking_results, the one place that writes to MLflow.

A sweep is one parent run; each trial is one child run, found again by its trial id on a
resumed sweep (tag `gcrsl.trial_id`), so a restored sweep never duplicates runs. The parent
carries the sweep's options as params and, at the end, the ablation report (figure, Parquet
and Markdown tables, aggregate metrics), which `report_from_mlflow` rebuilds from the
tracking store alone. Platform code: the method package `gcrsl` never imports it.
Store set-up, tags and `retry` (which waits out SQLite's "database is locked") are in
sweeps.tracking_store; reading results back is sweeps.tracking_results.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

from sweeps.ablation_report import AblationReport
from sweeps.tracking_results import publish_report
from sweeps.tracking_store import (
    TAG_PARENT,
    TAG_ROLE,
    TAG_SWEEP_KEY,
    TAG_SWEEP_NAME,
    TAG_SWEPT,
    TAG_TRIAL,
    artifact_root,
    init_sqlite_store,
    quote,
    retry,
    source_tags,
    versions,
)


class SweepTracker:
    """Parent run of one sweep plus its child runs, in one MLflow experiment."""

    def __init__(
        self,
        tracking_uri: str,
        experiment: str,
        sweep_key: str,
        sweep_name: str,
        swept: str,
        params: dict[str, Any],
        tags: dict[str, str] | None = None,
    ):
        # deferred: mlflow loads only where a store is used
        from mlflow import MlflowClient

        self.tracking_uri = tracking_uri
        if tracking_uri.startswith("sqlite:///"):
            init_sqlite_store(tracking_uri)
        self.client = MlflowClient(tracking_uri=tracking_uri)
        existing = retry(lambda: self.client.get_experiment_by_name(experiment), "experiment")
        if existing is None:
            self.experiment_id = retry(
                lambda: self.client.create_experiment(
                    experiment, artifact_location=artifact_root(tracking_uri)
                ),
                "experiment",
            )
        else:
            self.experiment_id = existing.experiment_id
        # the UI opens an experiment of this kind on its runs, not on the GenAI trace view
        retry(
            lambda: self.client.set_experiment_tag(
                self.experiment_id, "mlflow.experimentKind", "custom_model_development"
            ),
            "experiment",
        )
        self.sweep_key = sweep_key
        found = self._search(
            f"tags.`{TAG_SWEEP_KEY}` = '{quote(sweep_key)}' and tags.`{TAG_ROLE}` = 'sweep'"
        )
        if found:
            self.parent_id = found[0].info.run_id
            self.resumed = True
            retry(lambda: self.client.update_run(self.parent_id, status="RUNNING"), "parent")
        else:
            all_tags = {
                TAG_ROLE: "sweep",
                TAG_SWEEP_KEY: sweep_key,
                TAG_SWEEP_NAME: sweep_name,
                TAG_SWEPT: swept,
                **versions(),
                **source_tags(),
                **(tags or {}),
            }
            run = retry(
                lambda: self.client.create_run(
                    self.experiment_id, tags=all_tags, run_name=sweep_name
                ),
                "parent",
            )
            self.parent_id = run.info.run_id
            self.resumed = False
            self.log_params(self.parent_id, params)
        self._children: dict[str, str] = {}  # trial id -> child run id
        self.closed = False

    def _search(self, filter_string: str) -> list:
        runs, token = [], None
        while True:
            page = retry(
                lambda t=token: self.client.search_runs(
                    [self.experiment_id], filter_string, page_token=t, max_results=1000
                ),
                "search",
            )
            runs.extend(page)
            token = page.token
            if not token:
                return runs

    # -- children -----------------------------------------------------------------------
    def child(
        self, trial_id: str, run_name: str, params: dict[str, Any], tags: dict[str, str]
    ) -> str:
        """The child run of a trial: the existing one after a resume, else a new one."""
        if trial_id in self._children:
            return self._children[trial_id]
        found = self._search(
            f"tags.`{TAG_PARENT}` = '{self.parent_id}' and tags.`{TAG_TRIAL}` = '{quote(trial_id)}'"
        )
        if found:
            run_id = found[0].info.run_id
            if found[0].info.status != "FINISHED":
                retry(lambda: self.client.update_run(run_id, status="RUNNING"), "child")
        else:
            all_tags = {
                TAG_ROLE: "trial",
                TAG_PARENT: self.parent_id,
                TAG_TRIAL: trial_id,
                TAG_SWEEP_KEY: self.sweep_key,
                **versions(),
                **source_tags(),
                **tags,
            }
            run = retry(
                lambda: self.client.create_run(
                    self.experiment_id, tags=all_tags, run_name=run_name
                ),
                "child",
            )
            run_id = run.info.run_id
            self.log_params(run_id, params)
        self._children[trial_id] = run_id
        return run_id

    def log_dataset(self, run_id: str, name: str, path: str, sha256: str) -> None:
        """Record a run's training dataset as an MLflow dataset input (name, sha256, file)."""
        # deferred: mlflow loads only where a store is used
        from mlflow.data.dataset_source_registry import resolve_dataset_source
        from mlflow.data.meta_dataset import MetaDataset
        from mlflow.entities import DatasetInput, InputTag

        with warnings.catch_warnings():  # two registered local sources both match a path
            warnings.simplefilter("ignore", UserWarning)
            source = resolve_dataset_source(path)  # the file on the trial's node
        dataset = MetaDataset(source, name=name, digest=sha256[:36])
        entity = DatasetInput(
            dataset._to_mlflow_entity(), tags=[InputTag("mlflow.data.context", "training")]
        )
        retry(lambda: self.client.log_inputs(run_id, datasets=[entity]), "dataset")

    def log_artifact(self, run_id: str, path: str, folder: str) -> None:
        retry(lambda: self.client.log_artifact(run_id, path, folder), "artifact")

    def log_params(self, run_id: str, params: dict[str, Any]) -> None:
        # deferred: mlflow loads only where a store is used
        from mlflow.entities import Param

        items = [Param(k, "None" if v is None else str(v)) for k, v in sorted(params.items())]
        for lo in range(0, len(items), 100):
            batch = items[lo : lo + 100]
            retry(lambda b=batch: self.client.log_batch(run_id, params=b), "params")

    def log_metrics(self, run_id: str, metrics: dict[str, float], step: int) -> None:
        # deferred: mlflow loads only where a store is used
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [
            Metric(k, float(v), now, step)
            for k, v in sorted(metrics.items())
            if isinstance(v, int | float) and not isinstance(v, bool)
        ]
        for lo in range(0, len(items), 500):
            batch = items[lo : lo + 500]
            retry(lambda b=batch: self.client.log_batch(run_id, metrics=b), "metrics")

    def set_tags(self, run_id: str, tags: dict[str, str]) -> None:
        # deferred: mlflow loads only where a store is used
        from mlflow.entities import RunTag

        items = [RunTag(k, str(v)) for k, v in tags.items()]
        retry(lambda: self.client.log_batch(run_id, tags=items), "tags")

    def end(self, run_id: str, status: str, error: str | None = None) -> None:
        """End a run FINISHED, FAILED or KILLED; a failure's error goes into a tag. After
        `close` the statuses are final and this does nothing."""
        if self.closed:
            return
        if error:
            self.set_tags(run_id, {"gcrsl.error": error[-4000:]})
        retry(lambda: self.client.set_terminated(run_id, status=status), "end")

    def close(self, status: str, reason: str) -> None:
        """End the sweep now (the driver is being stopped): every open child and the parent
        get `status`, and later calls to `end` leave them so."""
        self.end_open_children(status, reason)
        self.end(self.parent_id, status, error=reason)
        self.closed = True

    def end_open_children(self, status: str, reason: str) -> int:
        """End every child still RUNNING (the driver is going away); returns how many."""
        open_runs = [r for r in self.children() if r.info.status == "RUNNING"]
        for run in open_runs:
            self.end(run.info.run_id, status, error=reason)
        return len(open_runs)

    def children(self) -> list:
        return self._search(f"tags.`{TAG_PARENT}` = '{self.parent_id}'")

    def publish_report(self) -> AblationReport | None:
        """Build the report from this sweep's child runs and attach it to the parent."""
        return publish_report(self.client, self.parent_id)
