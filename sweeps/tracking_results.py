"""Reading a sweep's results back from the tracking store alone: the child runs that count,
their outcomes and curves, and the ablation report built from them and logged to the parent."""

from __future__ import annotations

import tempfile
import time

from sweeps.ablation_report import AblationReport, TrialOutcome, build_report
from sweeps.swept import parse_value
from sweeps.tracking_store import (
    FINAL_METRIC,
    MAX_NOTE_CHARS,
    NOTE_MORE,
    TAG_CAPTION,
    TAG_ORDER,
    TAG_PARENT,
    TAG_REFERENCE,
    TAG_ROLE,
    TAG_SERIES,
    TAG_STOPPED_EARLY,
    TAG_SWEEP_NAME,
    TAG_SWEPT,
    TAG_VALUE,
    quote,
    retry,
)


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
    history = retry(lambda: client.get_metric_history(run_id, FINAL_METRIC), "history")
    return tuple((int(m.step), float(m.value)) for m in sorted(history, key=lambda m: m.step))


MIN_RUN_ID_PREFIX = 6  # hex digits of a parent run id that name it (16.7 million values)


def find_sweep(client, name_or_run_id: str):
    """The parent run with this run id or a unique prefix of it (the records and commit
    messages cite 8 hex digits), else the newest parent run of a sweep by this name."""
    # deferred: mlflow loads only where a store is used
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
        f"tags.`{TAG_ROLE}` = 'sweep' and tags.`{TAG_SWEEP_NAME}` = '{quote(name_or_run_id)}'",
        order_by=["attributes.start_time DESC"],
        max_results=1,
    )
    if runs:
        return runs[0]
    prefix = name_or_run_id.lower()
    if MIN_RUN_ID_PREFIX <= len(prefix) < 32 and all(c in "0123456789abcdef" for c in prefix):
        matches = [
            r for r in _sweep_parents(client, experiments) if r.info.run_id.startswith(prefix)
        ]
        if len(matches) == 1:
            return matches[0]
        if matches:
            ids = ", ".join(sorted(r.info.run_id for r in matches))
            raise ValueError(f"run id prefix {name_or_run_id!r} names {len(matches)} sweeps: {ids}")
    raise ValueError(
        f"no sweep named or with run id {name_or_run_id!r} in this store (give a sweep's "
        f"name, its parent run id, or at least {MIN_RUN_ID_PREFIX} of its first hex digits)"
    )


def _sweep_parents(client, experiments: list[str]) -> list:
    """Every sweep's parent run in these experiments (all pages)."""
    parents, token = [], None
    while True:
        page = client.search_runs(
            experiments, f"tags.`{TAG_ROLE}` = 'sweep'", max_results=1000, page_token=token
        )
        parents += list(page)
        token = page.token
        if not token:
            return parents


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
    parent = retry(lambda: client.get_run(parent_id), "report")
    report = report_from_mlflow(client, parent)
    if not report.rows:
        return None
    # the report is the parent run's description, shown on its page in the UI; MLflow cuts
    # a tag at 8,000 characters, so a long one keeps the main table and points to the file
    note = report.markdown()
    if len(note) > MAX_NOTE_CHARS:
        note = report.markdown(tables=False) + NOTE_MORE
    retry(lambda: client.set_tag(parent_id, "mlflow.note.content", note), "report")
    with tempfile.TemporaryDirectory() as tmp:
        paths = report.write(tmp)
        for path in paths.values():
            retry(lambda p=path: client.log_artifact(parent_id, str(p), "report"), "artifact")
    # deferred: mlflow loads only where a store is used
    from mlflow.entities import Metric

    now = int(time.time() * 1000)
    metrics = [Metric(k, float(v), now, 0) for k, v in report.metrics().items()]
    for lo in range(0, len(metrics), 500):
        retry(lambda b=metrics[lo : lo + 500]: client.log_batch(parent_id, metrics=b), "report")
    return report
