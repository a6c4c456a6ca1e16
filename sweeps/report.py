"""Rebuild a sweep's ablation report from the MLflow store alone, and attach it again.

    python -m sweeps.report --sweep m_ablation                # newest sweep of that name
    python -m sweeps.report --sweep <parent run id> --out /tmp/rep   # write files instead
    python -m sweeps.report --sweep 8285ec42 --out /tmp/rep   # a unique prefix of the id
    python -m sweeps.report --sweep reproduce --json experiments/results/reproduce.json
    python -m sweeps.report --records seeds0-2.json seeds3-4.json --out /tmp/rep
    python -m sweeps.report --records $(ls controls_*.json | grep -v _labels) \
        --paired-against gcreinsl-rvs --out DIR

`--records` rebuilds the report from committed `--json` records alone, no MLflow store:
one sweep split over machines or sessions (e.g. `--first-seed 3 --seeds 2` in a later
session) is reported as one. A run that finished in two records is an error; one killed in
one part and finished in another counts once, as the finished run. Seeds of different
configs in one row (other steps, dataset, precision, ...) are an error too.

`--borrow` adds runs of other sweeps' records that are exactly a run this sweep skipped:
the same recorded config as one of its series but for the swept parameter, at a value the
sweep did not run, on a seed it did. The m ablation leaves out m 0.99 because the
reproduction's gcreinsl-rvs on medium is that run; this puts it back in the table:

    python -m sweeps.report --records m_ablation.json --borrow reproduce_*.json --out DIR

The report is what the sweep attached when it ended: the table of final success per
(method, value) with per-seed scores and 95 % t-intervals, its figure and Parquet table.
Errors (no store, no such sweep, nothing finished yet) are one line, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from gcrsl.files import atomic_write_json
from sweeps.ablation_report import AblationReport, TrialOutcome, build_report
from sweeps.swept import parse_value
from sweeps.tracking_results import (
    child_runs,
    final_per_pair,
    find_sweep,
    publish_report,
    reached_last_step,
    report_from_mlflow,
    run_steps,
    success_curve,
)
from sweeps.tracking_store import (
    TAG_CAPTION,
    TAG_ORDER,
    TAG_REFERENCE,
    TAG_SERIES,
    TAG_STOPPED_EARLY,
    TAG_SWEPT,
    TAG_VALUE,
    sqlite_uri,
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sweeps.report",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--sweep",
        help="sweep name (its newest run), parent run id, or a unique prefix of the id "
        "(6 hex digits or more)",
    )
    source.add_argument(
        "--records",
        type=Path,
        nargs="+",
        help="committed --json records of one sweep's parts, reported together (needs --out)",
    )
    parser.add_argument(
        "--borrow",
        type=Path,
        nargs="+",
        default=[],
        help="with --records: other sweeps' records to take the skipped runs from (each the "
        "same config as a series of the sweep but for the swept parameter)",
    )
    parser.add_argument(
        "--tracking-uri",
        help="MLflow URI (default: $MLFLOW_TRACKING_URI, else sqlite:///./mlruns/mlflow.db)",
    )
    parser.add_argument("--out", type=Path, help="write the files here instead of into MLflow")
    parser.add_argument(
        "--paired-against",
        metavar="VALUE",
        help="add paired differences of every row against the row of this value in the same "
        "series (e.g. gcreinsl-rvs), with 95%% t-intervals, paired t-tests and Holm's "
        "correction; written to paired.json beside the table",
    )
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
    if args.paired_against and not args.out:
        raise ValueError("--paired-against writes files: give --out DIR")
    if args.borrow and not args.records:
        raise ValueError("--borrow adds to --records; give the sweep's records with --records")
    if args.records:
        if not args.out or args.json:
            raise ValueError("--records writes files: give --out DIR (and no --json)")
        records = [_read_record(p) for p in args.records]
        borrowed = borrowed_runs(records, [_read_record(p) for p in args.borrow])
        for run in borrowed:
            print(f"borrowed {run['name']} from {run['borrowed_from']} as {run['series']} "
                  f"{records[0]['swept']}={run['value']}")  # fmt: skip
        report = report_from_records(records, borrowed)
        if args.paired_against:
            report.pair_against(args.paired_against)
        paths = report.write(args.out)
        print(f"wrote {', '.join(str(p) for p in paths.values())}")
        print(report.markdown(), end="")
        return 0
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
        if args.paired_against:
            report.pair_against(args.paired_against)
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
                 "vae.label_precision", "final_eval_episodes", "eval_episodes", "condition",
                 "context", "transitions", "data", "eval_pairs")  # fmt: skip


def sweep_record(client, parent) -> dict:
    """The sweep as plain data: its params, and per child run its status, the config keys
    that tell the runs apart, the final success (per pair too) and eval/success per step."""
    runs = []
    for run in sorted(child_runs(client, parent), key=lambda r: int(r.data.tags.get(TAG_ORDER, 0))):
        metrics = run.data.metrics
        curve = success_curve(client, run.info.run_id)
        runs.append(
            {
                "name": run.info.run_name,
                "series": run.data.tags.get(TAG_SERIES),
                "value": run.data.tags.get(TAG_VALUE),
                "reference": run.data.tags.get(TAG_REFERENCE) == "true",
                "status": run.info.status,
                "reached_last_step": reached_last_step(run.data.params, curve),
                "stopped_early": run.data.tags.get(TAG_STOPPED_EARLY) == "true",
                "params": {k: run.data.params[k] for k in RECORD_PARAMS if k in run.data.params},
                "final_success": metrics.get("eval/success"),
                "final_per_pair": dict(final_per_pair(metrics)),
                "curve": [list(point) for point in curve],
                "trial_cpu_seconds": metrics.get("trial/cpu_seconds"),
                "trial_wall_seconds": metrics.get("trial/wall_seconds"),
            }
        )
    return {
        "sweep": parent.data.tags.get("gcrsl.sweep"),
        "swept": parent.data.tags.get(TAG_SWEPT, "value"),
        "parent_run_id": parent.info.run_id,
        "caption": parent.data.tags.get(TAG_CAPTION, ""),
        "status": parent.info.status,
        "params": dict(parent.data.params),
        "metrics": {k: v for k, v in parent.data.metrics.items() if k.startswith("sweep/")},
        "runs": runs,
    }


def _read_record(path: Path) -> dict:
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read the record {path}: {exc}") from None
    if not isinstance(record, dict) or not isinstance(record.get("runs"), list):
        raise ValueError(f"{path} is not a sweep record (python -m sweeps.report --json)")
    record["_path"] = str(path)
    return record


_OLD_SWEPT = {"reproduce": "method", "reproduce_variants": "method"}


def borrowed_runs(records: list[dict], others: list[dict]) -> list[dict]:
    """The runs of `others` (other sweeps' records) that are a run the sweep of `records`
    skipped: the recorded params of one of its non-reference series in everything but the
    swept parameter and the seed, a swept value that series did not run, a seed the sweep
    finished a run of. Each comes back as a run of that series and value, with `borrowed_from`."""
    if not others:
        return []
    swept = records[0].get("swept", "value")
    own = [run for record in records for run in record["runs"]]
    if not any(swept in run.get("params", {}) for run in own):
        raise ValueError(f"the records do not record their swept parameter {swept!r}")

    def rest(params: dict) -> dict:
        return {k: v for k, v in params.items() if k not in (swept, "seed")}

    series = {}  # series -> (its params but the swept one and the seed, its values)
    for run in own:
        if not run.get("reference"):
            params, values = series.setdefault(run["series"], (rest(run["params"]), set()))
            if rest(run["params"]) != params:
                raise ValueError(f"series {run['series']!r} mixes configs; cannot borrow")
            values.add(str(parse_value(swept, run["params"].get(swept))))
    seeds = {run.get("params", {}).get("seed") for run in own if run.get("status") == "FINISHED"}
    out = []
    for record in others:
        for run in record["runs"]:
            params = run.get("params", {})
            if run.get("status") != "FINISHED" or not run.get("reached_last_step"):
                continue  # only finished runs stand in for a skipped one
            value = str(parse_value(swept, params.get(swept)))
            for name, (fixed, values) in series.items():
                if rest(params) == fixed and value not in values and params.get("seed") in seeds:
                    out.append({**run, "series": name, "value": value, "reference": False,
                                "borrowed_from": record["_path"]})  # fmt: skip
    return out


def report_from_records(records: list[dict], borrowed: list[dict] = ()) -> AblationReport:
    """The report of the runs in `records` (sweep_record's output), as the sweep would have
    made it: FINISHED runs that reached their last step and were not stopped early; the
    others are counted as excluded, unless another record finished the same run (a part
    stopped and run again elsewhere). Two finished runs of one (series, value, seed) are an
    error. `borrowed`: runs from `borrowed_runs`, counted as the sweep's own."""
    # records made before the record kept its swept parameter: the reproduction's is "method"
    swept = {r.get("swept", _OLD_SWEPT.get(r.get("sweep"), "value")) for r in records}
    if len(swept) > 1:
        raise ValueError(f"the records sweep different parameters: {', '.join(sorted(swept))}")
    swept_name = next(iter(swept), "value")
    records = [*records, *({"_path": r["borrowed_from"], "runs": [r]} for r in borrowed)]
    outcomes, counted, unfinished = [], {}, []
    configs: dict[tuple, tuple[dict, str]] = {}  # (series, value) -> (first run's params, where)
    for record in records:
        for run in record["runs"]:
            # the records made before runs recorded their pairs hold test-pair runs only (no
            # validation-pair sweep was recorded before): say so, so that a row cannot
            # average test-pair and validation-pair seeds (_check_same_config)
            params = {"eval_pairs": "test", **run.get("params", {})}
            key = (run.get("series"), run.get("value"), params.get("seed"))
            ok = run.get("status") == "FINISHED" and run.get("final_success") is not None
            if not ok or not run.get("reached_last_step") or run.get("stopped_early"):
                why = str(run.get("status", "?")).lower()
                unfinished.append(
                    (key, "stopped before its last step" if why == "finished" else why)
                )
                continue
            if key in counted:
                raise ValueError(
                    f"run {run.get('name')!r} finished in both {counted[key]} and {record['_path']}"
                )
            counted[key] = record["_path"]
            _check_same_config(configs, key[:2], params, record["_path"], run.get("name"))
            value = None if run.get("reference") else parse_value(swept_name, run.get("value"))
            outcomes.append(
                TrialOutcome(
                    method=run.get("series") or params.get("algo", "?"),
                    value=value,
                    seed=int(params.get("seed", 0)),
                    success=float(run["final_success"]),
                    steps=run_steps(params),
                    curve=tuple((int(s), float(v)) for s, v in run.get("curve", [])),
                    per_pair=tuple(sorted(run.get("final_per_pair", {}).items())),
                )
            )
    if not outcomes:
        raise ValueError("the records hold no finished runs")
    excluded: dict[str, int] = {}
    for key, why in unfinished:
        if key not in counted:  # not superseded by a finished run of another part
            excluded[why] = excluded.get(why, 0) + 1
    report = build_report(outcomes, swept_name, excluded=excluded)
    # a smoke sweep's records say so; one part that does makes the whole report say it
    report.caption = next((r["caption"] for r in records if r.get("caption")), "")
    return report


def _check_same_config(
    configs: dict[tuple, tuple[dict, str]], group: tuple, params: dict, path: str, name
) -> None:
    """Raise unless `params` agree, but for the seed, with the first counted run of the same
    (series, value): seeds of different configs (steps, dataset, precision, ...) must not be
    averaged into one row. Keys that only one of the two records holds (an older record's
    format) are not compared."""
    first, where = configs.setdefault(group, (params, path))
    differ = sorted(
        k for k in first.keys() & params.keys() if k != "seed" and first[k] != params[k]
    )
    if differ:
        what = ", ".join(f"{k} {first[k]} in {where} but {params[k]}" for k in differ)
        raise ValueError(
            f"run {name!r} ({path}) is another config than the other seeds of its row: {what}"
        )


if __name__ == "__main__":
    raise SystemExit(main())
