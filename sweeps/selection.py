"""The default selection's decision rule, fixed before its runs: which GCReinSL variant, if
any, replaces a default, read from validation-pair sweep records alone.

    python sweeps/reproduce.py --variants --pairs validation --first-seed 100 --seeds 1 \
        --datasets pointmaze-umaze --json ...        # one cell of the design per sweep part
    python -m sweeps.selection --records experiments/results/selection_validation_*.json

The rule (docs/reproduction.md, *The selection protocol*; written down 2026-12-25, before any
validation-pair selection run). A *cell* is one (dataset, seed) where both the default and the
variant finished; the design is `DESIGN_DATASETS` x `DESIGN_SEEDS`, four cells. Per variant:
the paired differences (variant - default final success, same seed, same evaluation
episodes), their mean d, and the cells where the variant is higher (wins). With every cell
of the design run, the variant replaces the default when d >= `MARGIN` and it wins at least
`MIN_WINS` cells; otherwise the default stays. With fewer cells the verdict is provisional
and changes nothing. Two variants of one choice (no_augment and sgda; q_raw and q_max) that
both qualify: the larger d. Variants of different choices that both qualify were each tested
alone; their combination is run before it becomes the default.

Only runs scored on the validation pairs (`eval_pairs: validation`) at seeds that are never
reported (>= `FIRST_SELECTION_SEED`) are read; any other run in the records is an error, so a
test-pair number cannot enter a choice.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from gcrsl.files import atomic_write_json
from sweeps.report import _read_record, report_from_records

DEFAULT = "gcreinsl-rvs"  # the arm every variant is compared with
REFERENCES = ("rvs",)  # rows of the records that are baselines, not candidate defaults
DESIGN_DATASETS = ("pointmaze-umaze", "pointmaze-medium")
DESIGN_SEEDS = (100, 101)
MARGIN = 0.10  # twice the binomial s.e. (0.05) of one final over 100 episodes at p = 0.5
MIN_WINS = 3  # of the design's 4 cells: the seed-to-seed spread (0.2-0.4) dwarfs MARGIN
FIRST_SELECTION_SEED = 100  # seeds below it are, or may be, reported


@dataclass(frozen=True)
class Decision:
    variant: str
    cells: list[str]  # "dataset/seed" of every paired cell, in order
    differences: list[float]  # variant - default per cell
    mean_difference: float
    wins: int
    complete: bool  # every cell of the design was run
    verdict: str  # "replaces the default" | "default kept" | "provisional: ..."


def check_protocol(records: list[dict]) -> None:
    """Raise ValueError unless every run of `records` was scored on the validation pairs at
    a selection seed. Records made before runs recorded their pairs cannot show that."""
    for record in records:
        for run in record["runs"]:
            params = run.get("params", {})
            pairs = params.get("eval_pairs")
            if pairs != "validation":
                said = "does not record its pairs" if pairs is None else f"scored on {pairs!r}"
                raise ValueError(
                    f"run {run.get('name')!r} in {record['_path']} {said}; the selection reads "
                    "validation-pair runs only (--pairs validation)"
                )
            seed = int(params.get("seed", -1))
            if seed < FIRST_SELECTION_SEED:
                raise ValueError(
                    f"run {run.get('name')!r} in {record['_path']} has seed {seed}; the "
                    f"selection reads seeds >= {FIRST_SELECTION_SEED} only (never reported)"
                )


def decide(records: list[dict], default: str = DEFAULT) -> list[Decision]:
    """The rule applied to the finished runs of `records` (sweep records of
    `sweeps.report --json`, rows keyed by dataset and variant), one Decision per variant."""
    check_protocol(records)
    return _decide(report_from_records(records), default)


def _decide(rep, default: str) -> list[Decision]:
    """`decide` on the report of records that passed `check_protocol`."""
    # the report's own pairing (same series, same seed), pooled over the datasets per variant
    per_variant: dict[str, list[tuple[tuple[str, int], float]]] = {}
    for p in rep.pair_against(default):
        if str(p["value"]) in REFERENCES:
            continue
        cells = [(p["series"], int(s)) for s in p["seeds"]]
        per_variant.setdefault(str(p["value"]), []).extend(
            zip(cells, p["differences"], strict=True)
        )
    design = {(d, s) for d in DESIGN_DATASETS for s in DESIGN_SEEDS}
    out = []
    for variant, paired in per_variant.items():
        paired.sort()
        cells = [c for c, _ in paired]
        diffs = [x for _, x in paired]
        d = float(np.mean(diffs)) if diffs else math.nan
        wins = sum(x > 0 for x in diffs)
        complete = design <= set(cells)
        # finals move in steps of 0.01, so d can sit on the margin: compare with a tolerance
        leads = bool(diffs) and d >= MARGIN - 1e-9 and wins >= MIN_WINS * len(cells) / len(design)
        if complete:
            verdict = "replaces the default" if leads else "default kept"
        else:
            verdict = f"provisional ({len(cells)} of {len(design)} cells): " + (
                "leads" if leads else "does not lead"
            )
        out.append(
            Decision(variant, [f"{c[0]}/{c[1]}" for c in cells], diffs, d, wins, complete, verdict)
        )
    return out


def markdown(decisions: list[Decision], default: str = DEFAULT) -> str:
    head = f"| variant | cells | − {default} per cell | mean | wins | verdict |"
    lines = [head, "|---|---|---|---|---|---|"]
    for x in decisions:
        per = ", ".join(f"{c}: {v:+.2f}" for c, v in zip(x.cells, x.differences, strict=True))
        mean = "—" if math.isnan(x.mean_difference) else f"{x.mean_difference:+.2f}"
        lines.append(f"| {x.variant} | {len(x.cells)} | {per} | {mean} | {x.wins} | {x.verdict} |")
    return "\n".join(lines) + "\n"


def _signed(x: float) -> str:
    """+0.12 / −0.12 with a real minus sign and no "−0.00"; "—" for NaN."""
    if math.isnan(x):
        return "—"
    text = f"{x:+.2f}"
    return "+0.00" if text == "-0.00" else text.replace("-", "−")


def finals_table(records: list[dict], default: str = DEFAULT) -> str:
    """Every arm's final success at every cell of `records` (validation pairs), the default
    first and the references last, then the rule's verdict per variant (`decide`): the
    selection's whole evidence in one table, for docs/reproduction.md."""
    check_protocol(records)
    rep = report_from_records(records)
    decisions = {x.variant: x for x in _decide(rep, default)}
    by_arm: dict[str, dict[tuple[str, int], float]] = {}
    for r in rep.rows:
        cells = by_arm.setdefault(str(r["value"]), {})
        cells.update(
            {(r["method"], int(s)): x for s, x in zip(r["seed_list"], r["scores"], strict=True)}
        )
    # the design's dataset order (umaze first), then any other dataset
    order = {d: i for i, d in enumerate(DESIGN_DATASETS)}
    cells = sorted(
        {c for arm in by_arm.values() for c in arm}, key=lambda c: (order.get(c[0], 99), c)
    )
    arms = sorted(by_arm, key=lambda a: (a != default, a in REFERENCES, a))
    head = ["arm", *(f"{d.removeprefix('pointmaze-')} {s}" for d, s in cells)]
    lines = ["| " + " | ".join([*head, f"− {default}, mean", "higher in", "verdict"]) + " |"]
    lines.append("|" + "---|" * (len(head) + 3))
    for arm in arms:
        finals = [f"{by_arm[arm][c]:.2f}" if c in by_arm[arm] else "—" for c in cells]
        x = decisions.get(arm)
        if arm == default:
            tail = ["", "", "the default"]
        elif arm in REFERENCES:
            tail = ["", "", "a reference, not a candidate"]
        elif x is None:  # pair_against skips a dataset where the default has no run
            tail = ["", "", f"not paired: no {default} run in its dataset"]
        else:
            tail = [_signed(x.mean_difference), f"{x.wins} of {len(x.cells)}", x.verdict]
        lines.append(
            "| " + " | ".join([f"**{arm}**" if arm == default else arm, *finals, *tail]) + " |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sweeps.selection", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--records", type=Path, nargs="+", required=True, help="validation-pair sweep records"
    )
    parser.add_argument("--default", default=DEFAULT, help="the arm the variants are compared with")
    parser.add_argument("--json", type=Path, help="also write the decisions to this JSON file")
    args = parser.parse_args(argv)
    try:
        records = [_read_record(p) for p in args.records]
        decisions = decide(records, args.default)
    except ValueError as exc:
        sys.stderr.write(f"selection: error: {exc}\n")
        return 2
    if args.json:
        atomic_write_json(args.json, {"decisions": [asdict(x) for x in decisions]})
    print(finals_table(records, args.default))  # every arm's finals, then the differences
    print(markdown(decisions, args.default), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
