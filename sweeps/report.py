"""Rebuild a sweep's ablation report from the MLflow store alone, and attach it again.

    python -m sweeps.report --sweep m_ablation                # newest sweep of that name
    python -m sweeps.report --sweep <parent run id> --out /tmp/rep   # write files instead
    python -m sweeps.report --sweep reproduce --json experiments/results/reproduce.json

The report is what the sweep attached when it ended: the table of final success per
(method, value) with per-seed scores and 95 % t-intervals, its figure and Parquet table.
Errors (no store, no such sweep, nothing finished yet) are one line, exit status 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from gcrsl.files import atomic_write_json
from sweeps.tracking import (
    TAG_ORDER,
    TAG_SERIES,
    TAG_STOPPED_EARLY,
    TAG_VALUE,
    child_runs,
    find_sweep,
    publish_report,
    report_from_mlflow,
    sqlite_uri,
    success_curve,
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sweeps.report",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--sweep", required=True, help="sweep name (its newest run) or run id")
    parser.add_argument(
        "--tracking-uri",
        help="MLflow URI (default: $MLFLOW_TRACKING_URI, else sqlite:///./mlruns/mlflow.db)",
    )
    parser.add_argument("--out", type=Path, help="write the files here instead of into MLflow")
    parser.add_argument(
        "--json",
        type=Path,
        help="also write every child run (status, config keys, final success, learning curve) "
        "to this JSON file: the record to commit",
    )
    args = parser.parse_args(argv)
    try:
        return _report(args)
    except ValueError as exc:
        sys.stderr.write(f"report: error: {exc}\n")
        return 2


def _report(args: argparse.Namespace) -> int:
    from mlflow import MlflowClient

    uri = args.tracking_uri or os.environ.get("MLFLOW_TRACKING_URI")
    if not uri:
        db = Path("mlruns/mlflow.db")
        if not db.exists():
            raise ValueError(f"no MLflow store at {db.resolve()}; pass --tracking-uri")
        uri = sqlite_uri(db)
    client = MlflowClient(tracking_uri=uri)
    parent = find_sweep(client, args.sweep)
    if args.json:
        record = sweep_record(client, parent)
        atomic_write_json(args.json, record)
        print(f"wrote {args.json} ({len(record['runs'])} runs)")
    if args.out:
        report = report_from_mlflow(client, parent)
        if not report.rows:
            raise ValueError(f"sweep {args.sweep!r} has no finished runs yet")
        paths = report.write(args.out)
        print(f"wrote {', '.join(str(p) for p in paths.values())}")
    else:
        report = publish_report(client, parent.info.run_id)
        if report is None:
            raise ValueError(f"sweep {args.sweep!r} has no finished runs yet")
        print(f"attached the report to run {parent.info.run_id}")
    print(report.markdown(), end="")
    return 0


RECORD_PARAMS = ("algo", "dataset", "seed", "steps", "augment", "m", "q_condition",
                 "label_transform", "sampling", "precision", "vae.goal_discount", "vae.precision",
                 "vae.label_precision", "final_eval_episodes", "eval_episodes")  # fmt: skip


def sweep_record(client, parent) -> dict:
    """The sweep as plain data: its params, and per child run its status, the config keys
    that tell the runs apart, the final success (per pair too) and eval/success per step."""
    runs = []
    for run in sorted(child_runs(client, parent), key=lambda r: int(r.data.tags.get(TAG_ORDER, 0))):
        metrics = run.data.metrics
        curve = success_curve(client, run.info.run_id)
        steps = int(float(run.data.params.get("steps", 0) or 0))
        last = max((step for step, _ in curve), default=0)
        runs.append(
            {
                "name": run.info.run_name,
                "series": run.data.tags.get(TAG_SERIES),
                "value": run.data.tags.get(TAG_VALUE),
                "status": run.info.status,
                # False for a run that ended before its last step, whatever its status says
                # (e.g. a sweep stopped with Ctrl-C before the SIGINT fix)
                "reached_last_step": steps > 0 and last >= steps,
                "stopped_early": run.data.tags.get(TAG_STOPPED_EARLY) == "true",
                "params": {k: run.data.params[k] for k in RECORD_PARAMS if k in run.data.params},
                "final_success": metrics.get("eval/success"),
                "final_per_pair": {
                    k.split("/", 2)[2]: v
                    for k, v in metrics.items()
                    if k.startswith("eval/success/")
                },
                "curve": [list(point) for point in curve],
                "trial_cpu_seconds": metrics.get("trial/cpu_seconds"),
                "trial_wall_seconds": metrics.get("trial/wall_seconds"),
            }
        )
    return {
        "sweep": parent.data.tags.get("gcrsl.sweep"),
        "parent_run_id": parent.info.run_id,
        "status": parent.info.status,
        "params": dict(parent.data.params),
        "metrics": {k: v for k, v in parent.data.metrics.items() if k.startswith("sweep/")},
        "runs": runs,
    }


if __name__ == "__main__":
    raise SystemExit(main())
