"""Rebuild a sweep's ablation report from the MLflow store alone, and attach it again.

    python -m sweeps.report --sweep m_ablation                # newest sweep of that name
    python -m sweeps.report --sweep <parent run id> --out /tmp/rep   # write files instead

The report is what the sweep attached when it ended: the table of final success per
(method, value) with per-seed scores and 95 % t-intervals, its figure and Parquet table.
Errors (no store, no such sweep, nothing finished yet) are one line, exit status 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from sweeps.tracking import find_sweep, publish_report, report_from_mlflow, sqlite_uri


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


if __name__ == "__main__":
    raise SystemExit(main())
