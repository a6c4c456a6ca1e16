"""The committed records the page reads: where they are, which records make one report
(`REPORTS`), and lookups in an AblationReport (a row, its curves, pairs and seeds).

Sweep records are read and aggregated by the same code as `python -m sweeps.report --records`
(`report_from_records`, `borrowed_runs`, `AblationReport.pair_against`)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from sweeps.report import _read_record, borrowed_runs, report_from_records

ROOT = Path(__file__).resolve().parent.parent.parent
RESULTS = ROOT / "experiments" / "results"
PAGE = ROOT / "docs" / "reproduction.md"

MEDIUM_PARTS = tuple(f"reproduce_medium_part_{x}.json" for x in "abcd")
WALKER_C = (
    "fig5_antmaze_umaze_walker_c_baselines.json",
    "fig5_antmaze_umaze_walker_c_gcreinsl.json",
    "fig5_antmaze_umaze_walker_c_seed2.json",
)


# every committed controls sweep (one per dataset and seed, `--first-seed N --seeds 1`), and
# the first attempt whose one finished run counts too; the label descriptions are not sweeps
CONTROL_RECORDS = tuple(
    sorted(p.name for p in RESULTS.glob("controls_*.json") if not p.stem.endswith("_labels"))
)

# the validation-pair default selection, one record per cell (dataset, seed); read by
# sweeps.selection's rule, never by a report of reported numbers
SELECTION_RECORDS = tuple(
    sorted(
        p.name
        for p in RESULTS.glob("selection_validation_*.json")
        if not p.stem.endswith("_labels")  # the label sets' descriptions, not sweeps
    )
)


@dataclass(frozen=True)
class Source:
    """Committed sweep records reported as one (`python -m sweeps.report --records`)."""

    records: tuple[str, ...]
    borrow: tuple[str, ...] = ()
    paired_against: str | None = None


# name -> the records of one report; blocks and claims refer to these names
REPORTS: dict[str, Source] = {
    "umaze": Source(("reproduce_umaze.json",)),
    "medium": Source(MEDIUM_PARTS),
    "controls": Source(CONTROL_RECORDS, paired_against="gcreinsl-rvs"),
    "m": Source(("m_ablation_medium.json",), borrow=MEDIUM_PARTS),
    "fig5": Source(("fig5_antmaze_umaze.json",)),
    "fig5c": Source(WALKER_C),
    "long": Source(("reproduce_long_baselines.json", "reproduce_long_baselines_sgda.json")),
    "round1": Source(("selection_round1_umaze.json",)),
    "round2": Source(("selection_round2.json",)),
}


def read_records(paths: tuple[str, ...]) -> list[dict]:
    """The committed sweep records at `paths` (under RESULTS), each named by its path under
    the repo, as the page names them."""
    records = [_read_record(RESULTS / p) for p in paths]
    for rec in records:
        rec["_path"] = str(Path(rec["_path"]).relative_to(ROOT))
    return records


@cache
def report(name: str):
    source = REPORTS[name]
    records = read_records(source.records)
    borrowed = borrowed_runs(records, [_read_record(RESULTS / p) for p in source.borrow])
    rep = report_from_records(records, borrowed)
    if source.paired_against:
        rep.pair_against(source.paired_against)
    return rep


@cache
def record(path: str) -> Any:
    return json.loads((RESULTS / path).read_text())


# --- lookups in an AblationReport ---------------------------------------------------------


def _key(method: str, value: Any) -> str:
    return method if value is None else str(value)


def row(rep, key: str) -> dict:
    """The row of `key`: its value (a method of a comparison, an m of an ablation), the
    reference method's name, or "series/value" where two series have the value."""
    found = [
        r for r in rep.rows if key in (_key(r["method"], r["value"]), f"{r['method']}/{r['value']}")
    ]
    if len(found) != 1:
        raise KeyError(f"{len(found)} rows of {key!r} in the report")
    return found[0]


def paired(rep, r: dict) -> dict | None:
    """The paired comparison of row `r` (from `row`) against the report's reference arm,
    or None where it has none (the reference itself, an arm without a shared seed)."""
    for p in rep.paired:
        if (p["series"], str(p["value"])) == (r["method"], str(r["value"])):
            return p
    return None


def _runs(rep, key: str, table_: dict) -> list:
    r = row(rep, key)
    return table_[(r["method"], r["value"])]


def curve_means(rep, key: str) -> dict[int, float]:
    curves = [dict(c) for _, c in _runs(rep, key, rep.curves) if c]
    steps = sorted({s for c in curves for s in c})
    return {s: float(np.mean([c[s] for c in curves if s in c])) for s in steps}


def pair_means(rep, key: str) -> dict[str, float]:
    runs = _runs(rep, key, rep.per_pair)
    return {p: float(np.mean([r[p] for r in runs])) for p in sorted({p for r in runs for p in r})}


def seed_curve(rep, key: str, seed: int) -> dict[int, float]:
    return dict(next(c for s, c in _runs(rep, key, rep.curves) if s == seed))


def score(rep, key: str, seed: int) -> float:
    r = row(rep, key)
    return dict(zip(r["seed_list"], r["scores"], strict=True))[seed]
