"""Table 1 laid out as the paper's: per D4RL antmaze-v2 dataset, DT, Reinformer and
GCReinSL-DT, the paper's normalized best score beside ours, best and last, mean +- std over
seeds, from committed sweep records (`python -m sweeps.report --json`).

    python -m sweeps.table1_report --records experiments/results/table1_*.json
    python -m sweeps.table1_report --records ... --json experiments/results/table1_summary.json

D4RL's normalized score of an antmaze policy is 100 x its success rate (gcrsl.d4rl). "best"
is the largest of a run's evaluations (every 5,000 updates, 100 episodes each, in the paper
preset): it selects on the evaluation task, as the paper's and Reinformer's "best score"
does. "last" is its final evaluation. A run counts when it finished at its last step.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gcrsl.d4rl import normalized_score
from gcrsl.files import atomic_write
from sweeps.report import _read_record

METHODS = ("dt", "reinformer", "gcreinsl-dt")
# Table 1 of the paper (mean +- std over seeds; DT and Reinformer quoted from Reinformer)
PAPER = {
    "antmaze-v2-umaze": {"dt": (64.5, 2.1), "reinformer": (84.4, 2.7), "gcreinsl-dt": (80.1, 5.3)},
    "antmaze-v2-umaze-diverse": {
        "dt": (60.5, 2.3), "reinformer": (65.8, 4.1), "gcreinsl-dt": (67.2, 5.3),
    },
    "antmaze-v2-medium-play": {
        "dt": (0.8, 0.4), "reinformer": (13.2, 6.1), "gcreinsl-dt": (49.0, 3.5),
    },
    "antmaze-v2-medium-diverse": {
        "dt": (0.5, 0.5), "reinformer": (10.6, 6.9), "gcreinsl-dt": (51.7, 4.4),
    },
    "antmaze-v2-large-play": {
        "dt": (0.0, 0.0), "reinformer": (0.4, 0.5), "gcreinsl-dt": (28.2, 1.8),
    },
    "antmaze-v2-large-diverse": {
        "dt": (0.0, 0.0), "reinformer": (0.4, 0.5), "gcreinsl-dt": (30.2, 2.4),
    },
}  # fmt: skip


def run_scores(run: dict) -> tuple[float, float] | None:
    """(best, last) normalized score of one finished run, else None."""
    finished = run.get("status") == "FINISHED" and run.get("reached_last_step")
    if not finished or run.get("final_success") is None or run.get("stopped_early"):
        return None
    values = [float(v) for _, v in run.get("curve", [])] + [float(run["final_success"])]
    return normalized_score(max(values)), normalized_score(float(run["final_success"]))


def summarise(records: list[dict]) -> dict:
    """{dataset: {method: {"best": [...], "last": [...], "seeds": [...], "steps": ...}}} over
    the records' finished runs; a run finished twice (in two records) is an error."""
    table: dict[str, dict[str, dict]] = {}
    seen: dict[tuple, str] = {}
    for record in records:
        for run in record["runs"]:
            scores = run_scores(run)
            if scores is None:
                continue
            params = run.get("params", {})
            dataset, method, seed = run.get("series"), run.get("value"), params.get("seed")
            if (dataset, method, seed) in seen:
                raise ValueError(f"run {run.get('name')!r} finished in two records")
            seen[(dataset, method, seed)] = record.get("_path", "?")
            row = table.setdefault(dataset, {}).setdefault(
                method, {"best": [], "last": [], "seeds": [], "steps": params.get("steps")}
            )
            row["best"].append(scores[0])
            row["last"].append(scores[1])
            row["seeds"].append(int(seed))
    return table


def _cell(values: list[float]) -> str:
    if not values:
        return "not run"
    return f"{np.mean(values):.1f} ± {np.std(values):.1f}"


def markdown(table: dict) -> str:
    """The table: one row per dataset, per method the paper's best, ours best and last."""
    head = ["dataset"]
    for m in METHODS:
        head += [f"{m} paper", f"{m} best", f"{m} last"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for dataset, paper in PAPER.items():
        cells = [dataset.removeprefix("antmaze-v2-")]
        for m in METHODS:
            row = table.get(dataset, {}).get(m, {"best": [], "last": [], "seeds": []})
            mean, std = paper[m]
            n = len(row["seeds"])
            cells += [
                f"{mean:.1f} ± {std:.1f}",
                _cell(row["best"]) + (f" (n={n})" if n else ""),
                _cell(row["last"]),
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--records", nargs="+", type=Path, required=True, help="sweep records")
    p.add_argument("--json", type=Path, help="also write the per-seed scores here")
    args = p.parse_args(argv)
    try:
        records = []
        for path in args.records:
            record = _read_record(path)
            record["_path"] = str(path)
            records.append(record)
        table = summarise(records)
    except ValueError as exc:
        sys.stderr.write(f"table1_report: error: {exc}\n")
        return 2
    sys.stdout.write(markdown(table))
    if args.json:
        summary = {"records": [str(p) for p in args.records], "scores": table, "paper": PAPER}
        atomic_write(args.json, json.dumps(summary, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
