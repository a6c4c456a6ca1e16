"""MLflow bookkeeping of sweeps: the one place that writes to MLflow.

A sweep is one parent run; each trial is one child run, found again by its trial id on a
resumed sweep (tag `gcrsl.trial_id`), so a restored sweep never duplicates runs. The parent
carries the sweep's options as params and, at the end, the ablation report (figure, Parquet
and Markdown tables, aggregate metrics), which `report_from_mlflow` rebuilds from the
tracking store alone. Platform code: the method package `gcrsl` never imports it.

Every write goes through `_retry`, which waits out SQLite's "database is locked" (another
process such as the UI or `python -m sweeps.report` holding the file) instead of dropping metrics.
"""

from __future__ import annotations

import contextlib
import os
import random
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from sweeps.ablation_report import AblationReport, TrialOutcome, build_report
from sweeps.swept import parse_value

T = TypeVar("T")
TAG_ROLE = "gcrsl.role"  # "sweep" (parent) or "trial" (child)
TAG_SWEEP_KEY = "gcrsl.sweep_key"  # identity of a sweep (its experiment path)
TAG_SWEEP_NAME = "gcrsl.sweep"  # e.g. "m_ablation"
TAG_SWEPT = "gcrsl.swept"  # the swept parameter, on the parent
TAG_VALUE = "gcrsl.swept_value"  # the trial's value of it, on a child
TAG_REFERENCE = "gcrsl.reference"  # "true" on reference-method children
TAG_SERIES = "gcrsl.series"  # the report line a child belongs to (a method, or a dataset)
TAG_ORDER = "gcrsl.order"  # the run's place in the sweep's list: the report's x order
TAG_TRIAL = "gcrsl.trial_id"
TAG_STOPPED_EARLY = "gcrsl.stopped_early"  # "true": a scheduler (ASHA) stopped the trial
TAG_PARENT = "mlflow.parentRunId"
TAG_CAPTION = "gcrsl.caption"  # on the parent: what its report says first (e.g. "SMOKE RUN")
FINAL_METRIC = "eval/success"
MAX_NOTE_CHARS = 8000  # MLflow's limit on a tag value
NOTE_MORE = "\nThe curves and per-pair tables are in the `report/ablation.md` artifact.\n"
RETRY_SECONDS = 120.0


def sqlite_uri(db_path: Path | str) -> str:
    return f"sqlite:///{Path(db_path).expanduser().resolve()}"


def artifact_root(tracking_uri: str) -> str | None:
    """Artifacts next to a SQLite database (mlruns/artifacts); a server decides its own."""
    if tracking_uri.startswith("sqlite:///"):
        db = Path(tracking_uri[len("sqlite:///") :])
        return (db.parent / "artifacts").as_uri()
    return None


def init_sqlite_store(tracking_uri: str) -> None:
    """Create a new SQLite store with its artifact root next to it. Left to MLflow, the first
    client would give the store's Default experiment an artifact root under the current
    directory, which under `ray job submit` is Ray's temporary copy of the project."""
    db = Path(tracking_uri[len("sqlite:///") :])
    db.parent.mkdir(parents=True, exist_ok=True)
    if db.exists():
        return
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    SqlAlchemyStore(tracking_uri, artifact_root(tracking_uri))


def _retry(fn: Callable[[], T], what: str) -> T:
    deadline = time.monotonic() + RETRY_SECONDS
    delay = 0.05
    while True:
        try:
            return fn()
        except Exception as exc:  # sqlite3 / SQLAlchemy OperationalError, wrapped by mlflow
            if "locked" not in str(exc).lower() or time.monotonic() > deadline:
                raise
            time.sleep(delay * (1 + random.random()))
            delay = min(delay * 2, 2.0)


def versions() -> dict[str, str]:
    """Library versions and the code version, as run tags."""
    from importlib.metadata import PackageNotFoundError, version

    tags = {"gcrsl.python": sys.version.split()[0]}
    for package in (
        "gcrsl",
        "torch",
        "numpy",
        "ray",
        "mlflow",
        "optuna",
        "mujoco",
        "gymnasium",
        "gymnasium-robotics",
        "scikit-learn",
        "pyarrow",
    ):
        with contextlib.suppress(PackageNotFoundError):
            tags[f"gcrsl.version.{package}"] = version(package)
    tags.update(code_version())
    return tags


def source_tags() -> dict[str, str]:
    """MLflow's own provenance tags: who ran it and from which entry point."""
    import getpass

    tags = {"mlflow.source.type": "JOB" if os.environ.get("RAY_JOB_ID") else "LOCAL"}
    with contextlib.suppress(Exception):  # no user name in some containers
        tags["mlflow.user"] = getpass.getuser()
    if sys.argv and sys.argv[0]:
        tags["mlflow.source.name"] = Path(sys.argv[0]).name
    return tags


def code_version() -> dict[str, str]:
    """sha256 of the project's Python sources (always), and the git commit when known."""
    import hashlib

    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for folder in ("gcrsl", "trainables", "sweeps"):
        for path in sorted((root / folder).rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
    out = {"gcrsl.code_sha256": digest.hexdigest()[:16]}
    for where in (os.environ.get("GCRSL_PROJECT_DIR"), str(root)):
        if not where:
            continue
        try:
            commit = subprocess.run(
                ["git", "-C", where, "rev-parse", "HEAD"],
                capture_output=True,
                text=True,
                timeout=5,
                check=True,
            ).stdout.strip()
            dirty = subprocess.run(
                [
                    "git",
                    "-C",
                    where,
                    "status",
                    "--porcelain",
                    "--",
                    "gcrsl",
                    "trainables",
                    "sweeps",
                ],
                capture_output=True,
                text=True,
                timeout=5,
            ).stdout.strip()
            out["mlflow.source.git.commit"] = commit
            out["gcrsl.git_dirty"] = "true" if dirty else "false"
            break
        except (OSError, subprocess.SubprocessError):
            continue
    return out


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
        from mlflow import MlflowClient

        self.tracking_uri = tracking_uri
        if tracking_uri.startswith("sqlite:///"):
            init_sqlite_store(tracking_uri)
        self.client = MlflowClient(tracking_uri=tracking_uri)
        existing = _retry(lambda: self.client.get_experiment_by_name(experiment), "experiment")
        if existing is None:
            self.experiment_id = _retry(
                lambda: self.client.create_experiment(
                    experiment, artifact_location=artifact_root(tracking_uri)
                ),
                "experiment",
            )
        else:
            self.experiment_id = existing.experiment_id
        # the UI opens an experiment of this kind on its runs, not on the GenAI trace view
        _retry(
            lambda: self.client.set_experiment_tag(
                self.experiment_id, "mlflow.experimentKind", "custom_model_development"
            ),
            "experiment",
        )
        self.sweep_key = sweep_key
        found = self._search(
            f"tags.`{TAG_SWEEP_KEY}` = '{_quote(sweep_key)}' and tags.`{TAG_ROLE}` = 'sweep'"
        )
        if found:
            self.parent_id = found[0].info.run_id
            self.resumed = True
            _retry(lambda: self.client.update_run(self.parent_id, status="RUNNING"), "parent")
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
            run = _retry(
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
            page = _retry(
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
            f"tags.`{TAG_PARENT}` = '{self.parent_id}' and "
            f"tags.`{TAG_TRIAL}` = '{_quote(trial_id)}'"
        )
        if found:
            run_id = found[0].info.run_id
            if found[0].info.status != "FINISHED":
                _retry(lambda: self.client.update_run(run_id, status="RUNNING"), "child")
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
            run = _retry(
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
        import warnings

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
        _retry(lambda: self.client.log_inputs(run_id, datasets=[entity]), "dataset")

    def log_artifact(self, run_id: str, path: str, folder: str) -> None:
        _retry(lambda: self.client.log_artifact(run_id, path, folder), "artifact")

    def log_params(self, run_id: str, params: dict[str, Any]) -> None:
        from mlflow.entities import Param

        items = [Param(k, "None" if v is None else str(v)) for k, v in sorted(params.items())]
        for lo in range(0, len(items), 100):
            batch = items[lo : lo + 100]
            _retry(lambda b=batch: self.client.log_batch(run_id, params=b), "params")

    def log_metrics(self, run_id: str, metrics: dict[str, float], step: int) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [
            Metric(k, float(v), now, step)
            for k, v in sorted(metrics.items())
            if isinstance(v, int | float) and not isinstance(v, bool)
        ]
        for lo in range(0, len(items), 500):
            batch = items[lo : lo + 500]
            _retry(lambda b=batch: self.client.log_batch(run_id, metrics=b), "metrics")

    def set_tags(self, run_id: str, tags: dict[str, str]) -> None:
        from mlflow.entities import RunTag

        items = [RunTag(k, str(v)) for k, v in tags.items()]
        _retry(lambda: self.client.log_batch(run_id, tags=items), "tags")

    def end(self, run_id: str, status: str, error: str | None = None) -> None:
        """End a run FINISHED, FAILED or KILLED; a failure's error goes into a tag. After
        `close` the statuses are final and this does nothing."""
        if self.closed:
            return
        if error:
            self.set_tags(run_id, {"gcrsl.error": error[-4000:]})
        _retry(lambda: self.client.set_terminated(run_id, status=status), "end")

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


# -- reports from the store alone ----------------------------------------------------------
def outcomes_from_runs(
    children: list, client, swept: str
) -> tuple[list[TrialOutcome], dict[str, int]]:
    """Child runs of a sweep over `swept` (sweeps.swept) -> (the outcomes of those that
    count: method, swept value, seed, final success and eval/success curve, in the order
    the sweep listed its runs; how many were left out, by why). A run counts if it FINISHED
    with its last evaluation at its last update and was not stopped early: a FINISHED run
    that ended before its last step (a driver stopped before its statuses were fixed) has
    no final score."""
    outcomes, excluded = [], excluded_runs(children)
    children = sorted(
        children, key=lambda r: (int(r.data.tags.get(TAG_ORDER, 0)), r.info.start_time or 0)
    )
    for run in children:
        if run.info.status != "FINISHED" or run.data.tags.get(TAG_STOPPED_EARLY) == "true":
            continue  # counted in excluded_runs; a stopped run's score is not a final one
        params, tags = run.data.params, run.data.tags
        curve = success_curve(client, run.info.run_id)
        if FINAL_METRIC not in run.data.metrics or not reached_last_step(params, curve):
            why = "stopped before its last step"
            excluded[why] = excluded.get(why, 0) + 1
            continue
        method = tags.get(TAG_SERIES)
        if method is None:  # a run not made by a sweep: name it by its algorithm
            method = params.get("algo", "?")
            if params.get("augment", "none") not in ("none", "None"):
                method = f"{method}+{params['augment']}"
        value = (
            None if tags.get(TAG_REFERENCE) == "true" else parse_value(swept, tags.get(TAG_VALUE))
        )
        outcomes.append(
            TrialOutcome(
                method=method,
                value=value,
                seed=int(params.get("seed", 0)),
                success=float(run.data.metrics[FINAL_METRIC]),
                steps=run_steps(params),
                curve=curve,
                per_pair=final_per_pair(run.data.metrics),
            )
        )
    return outcomes, excluded


def run_steps(params: dict[str, str]) -> int:
    """A run's updates, from its MLflow params (0 where it does not record them)."""
    return int(float(params.get("steps", 0) or 0))


def reached_last_step(params: dict[str, str], curve: tuple[tuple[int, float], ...]) -> bool:
    """Whether a run's evaluations reach its last update: only then is its last eval/success
    a final score (False for a run that ended early, whatever its status says, e.g. one a
    driver stopped with Ctrl-C before the SIGINT fix)."""
    steps = run_steps(params)
    return steps > 0 and max((step for step, _ in curve), default=0) >= steps


def final_per_pair(metrics: dict[str, float]) -> tuple[tuple[str, float], ...]:
    """(test pair, final success on it) from a run's eval/success/<pair> metrics, by name."""
    prefix = f"{FINAL_METRIC}/"
    return tuple(sorted((k[len(prefix) :], v) for k, v in metrics.items() if k.startswith(prefix)))


def success_curve(client, run_id: str) -> tuple[tuple[int, float], ...]:
    """(update, eval/success) of every evaluation of a run, in update order."""
    history = _retry(lambda: client.get_metric_history(run_id, FINAL_METRIC), "history")
    return tuple((int(m.step), float(m.value)) for m in sorted(history, key=lambda m: m.step))


def find_sweep(client, name_or_run_id: str):
    """The parent run with this run id, else the newest parent run of a sweep by this name."""
    from mlflow.exceptions import MlflowException

    try:
        run = client.get_run(name_or_run_id)
        if run.data.tags.get(TAG_ROLE) == "sweep":
            return run
    except MlflowException:
        pass
    experiments = [e.experiment_id for e in client.search_experiments()]
    runs = client.search_runs(
        experiments,
        f"tags.`{TAG_ROLE}` = 'sweep' and tags.`{TAG_SWEEP_NAME}` = '{_quote(name_or_run_id)}'",
        order_by=["attributes.start_time DESC"],
        max_results=1,
    )
    if not runs:
        raise ValueError(f"no sweep named or with run id {name_or_run_id!r} in this store")
    return runs[0]


def child_runs(client, parent) -> list:
    """Every child run of a sweep's parent run (all pages)."""
    children, token = [], None
    while True:
        page = client.search_runs(
            [parent.info.experiment_id],
            f"tags.`{TAG_PARENT}` = '{parent.info.run_id}'",
            page_token=token,
            max_results=1000,
        )
        children.extend(page)
        token = page.token
        if not token:
            return children


def report_from_mlflow(client, parent) -> AblationReport:
    swept = parent.data.tags.get(TAG_SWEPT, "value")
    outcomes, excluded = outcomes_from_runs(child_runs(client, parent), client, swept)
    report = build_report(outcomes, swept, excluded=excluded)
    report.caption = parent.data.tags.get(TAG_CAPTION, "")
    return report


def excluded_runs(children: list) -> dict[str, int]:
    """How many child runs the report leaves out, by why (no entry when none)."""
    reasons = {
        "stopped early by the scheduler": sum(
            r.info.status == "FINISHED" and r.data.tags.get(TAG_STOPPED_EARLY) == "true"
            for r in children
        ),
        "killed": sum(r.info.status == "KILLED" for r in children),
        "failed": sum(r.info.status == "FAILED" for r in children),
        "still running": sum(r.info.status == "RUNNING" for r in children),
    }
    return {k: v for k, v in reasons.items() if v}


def publish_report(client, parent_id: str) -> AblationReport | None:
    """(Re)build the ablation report of a sweep and log it to its parent run."""
    parent = _retry(lambda: client.get_run(parent_id), "report")
    report = report_from_mlflow(client, parent)
    if not report.rows:
        return None
    # the report is the parent run's description, shown on its page in the UI; MLflow cuts
    # a tag at 8,000 characters, so a long one keeps the main table and points to the file
    note = report.markdown()
    if len(note) > MAX_NOTE_CHARS:
        note = report.markdown(tables=False) + NOTE_MORE
    _retry(lambda: client.set_tag(parent_id, "mlflow.note.content", note), "report")
    with tempfile.TemporaryDirectory() as tmp:
        paths = report.write(tmp)
        for path in paths.values():
            _retry(lambda p=path: client.log_artifact(parent_id, str(p), "report"), "artifact")
    from mlflow.entities import Metric

    now = int(time.time() * 1000)
    metrics = [Metric(k, float(v), now, 0) for k, v in report.metrics().items()]
    for lo in range(0, len(metrics), 500):
        _retry(lambda b=metrics[lo : lo + 500]: client.log_batch(parent_id, metrics=b), "report")
    return report


def _quote(text: str) -> str:
    return text.replace("'", "\\'")
