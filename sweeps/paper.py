"""Build every number table of docs/reproduction.md from the committed records.

    python -m sweeps.paper                 # rewrite the generated blocks of the page in place
    python -m sweeps.paper --check         # exit 1 naming the blocks that differ from the records
    python -m sweeps.paper --figures DIR   # one PNG per paper figure

The page marks each generated block with a pair of HTML comments,
`<!-- paper:NAME -->` ... `<!-- /paper:NAME -->`; the text between them is what `BLOCKS[NAME]`
renders from the records under experiments/results/, and nothing else. The prose around the
blocks is hand-written. Refresh after committing a record: `python -m sweeps.paper`, then
commit the page; tests/test_paper_page.py fails while the committed page differs.

Sweep records are read and aggregated by the same code as `python -m sweeps.report --records`
(`report_from_records`, `borrowed_runs`, `AblationReport.pair_against`): one report per entry
of `REPORTS`. Intervals are formatted from the full-precision bounds, once (never from the
three-decimal report). Records of another shape (the inference probe, label-set descriptions,
the decoder scale, the oracle's evaluation, the selection rounds' unfinished runs) have small
renderers of their own below.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from sweeps.report import _read_record, borrowed_runs, report_from_records

ROOT = Path(__file__).resolve().parent.parent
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


@cache
def report(name: str):
    source = REPORTS[name]
    records = [_read_record(RESULTS / p) for p in source.records]
    for record in records:  # the page names records by their path under the repo
        record["_path"] = str(Path(record["_path"]).relative_to(ROOT))
    borrowed = borrowed_runs(records, [_read_record(RESULTS / p) for p in source.borrow])
    rep = report_from_records(records, borrowed)
    if source.paired_against:
        rep.pair_against(source.paired_against)
    return rep


@cache
def record(path: str) -> Any:
    return json.loads((RESULTS / path).read_text())


# --- formatting -------------------------------------------------------------------------


def num(x: float, digits: int = 2, sign: bool = False) -> str:
    """x to `digits` decimals, rounded once, with a real minus sign; "—" for NaN."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    text = format(x, f"{'+' if sign else ''}.{digits}f")
    if text.lstrip("+-").strip("0.") == "":  # no "−0.00"
        text = text.replace("-", "+" if sign else "")
    return text.replace("-", "−")


def interval(lo: float, hi: float, sign: bool = False) -> str:
    return "—" if math.isnan(lo) else f"[{num(lo, sign=sign)}, {num(hi, sign=sign)}]"


def pair_name(pair: str) -> str:
    return pair.replace("-to-", "→")


def span(a: float, b: float, digits: int = 2) -> str:
    """Two bounds as "a … b", the one nearer 0 first."""
    a, b = sorted((a, b), key=abs)
    return f"{num(a, digits)} … {num(b, digits)}"


def steps_text(steps: list[int]) -> str:
    return f"{steps[0]:,}" if len(steps) == 1 else f"{steps[0]:,}–{steps[-1]:,}"


def table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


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


# --- renderers of sweep records ---------------------------------------------------------


def finals(
    name: str,
    labels: dict[str, str],
    head: str = "method",
    bold_mean: tuple[str, ...] = (),
    pairs: bool = False,
    mean_head: str = "mean",
    beside: tuple[str, str] | None = None,
    oracle: str | None = None,
) -> str:
    """Mean, 95 % t-interval and per-seed finals of each row in `labels` (key -> label),
    in that order; `pairs` adds the final success per test pair (mean over seeds);
    `beside` = (report, header) adds that report's per-seed finals and mean of the same
    key; `oracle` adds the antmaze oracle's row from its evaluation record."""
    rep = report(name)
    seeds = row(rep, next(iter(labels)))["seed_list"]
    cols = [head, mean_head, "95 % t-interval", f"per seed ({', '.join(map(str, seeds))})"]
    pair_cols = list(pair_means(rep, next(iter(labels)))) if pairs else []
    cols += [pair_name(p) for p in pair_cols] + ([beside[1]] if beside else [])
    rows = []
    for key, label in labels.items():
        r = row(rep, key)
        if r["seed_list"] != seeds:
            raise ValueError(f"{name}: {key} has seeds {r['seed_list']}, the table {seeds}")
        mean = num(r["success_mean"])
        cells = [label, f"**{mean}**" if key in bold_mean else mean]
        cells += [interval(r["success_ci_low"], r["success_ci_high"])]
        cells += [", ".join(num(x) for x in r["scores"])]
        cells += [num(pair_means(rep, key)[p]) for p in pair_cols]
        if beside:
            other = row(report(beside[0]), key)
            per_seed = ", ".join(num(x) for x in other["scores"])
            cells.append(f"{per_seed} ({num(other['success_mean'])})")
        rows.append(cells)
    if oracle:
        o = record(oracle)["oracle"][row(rep, next(iter(labels)))["method"]]
        cells = ["the oracle (planner + walker, mean action)", num(o["success"]), "", ""]
        cells += [num(o["success_per_pair"][p]) for p in pair_cols]
        rows.append([f"*{c}*" if c else c for c in cells])
    return table(cols, rows)


def curves(name: str, labels: dict[str, str], head: str = "method", dataset: bool = False) -> str:
    """Success against updates, the mean over the seeds at each evaluation, one row per key."""
    rep = report(name)
    means = {key: curve_means(rep, key) for key in labels}
    steps = sorted({s for m in means.values() for s in m})
    cols = (["dataset"] if dataset else []) + [head] + [str(s) for s in steps]
    rows = []
    for key, label in labels.items():
        cells = [_short(row(rep, key)["method"])] if dataset else []
        rows.append(
            cells + [label] + [num(means[key][s]) if s in means[key] else "" for s in steps]
        )
    return table(cols, rows)


def per_pair(name: str, labels: dict[str, str], head: str = "method") -> str:
    """Final success per test pair, the mean over seeds, one row per key."""
    rep = report(name)
    means = {key: pair_means(rep, key) for key in labels}
    pairs = list(next(iter(means.values())))
    rows = [[label] + [num(means[key][p]) for p in pairs] for key, label in labels.items()]
    return table([head] + [pair_name(p) for p in pairs], rows)


def controls(name: str) -> str:
    """Every control arm per dataset: its seeds' finals (mean, 95 % t-interval, per seed)
    and its paired difference against the reference arm (same seeds, same evaluation
    episodes) with the interval and Holm's p over the table's comparisons; then the arms
    the sweeps name that have no finished run yet."""
    rep = report(name)
    against = rep.paired[0]["against"]
    paired = {(p["series"], str(p["value"])): p for p in rep.paired}
    rows = []
    for r in rep.rows:
        p = paired.get((r["method"], str(r["value"])))
        per_seed = ", ".join(
            f"{s}: {num(x)}" for s, x in zip(r["seed_list"], r["scores"], strict=True)
        )
        diff = ["", "", ""]
        if p is not None and str(r["value"]) != against:
            diff = [
                num(p["mean_difference"], sign=True),
                interval(p["ci_low"], p["ci_high"], sign=True),
                num(p["p_holm"], 3),
            ]
        rows.append(
            [
                _short(r["method"]),
                f"**{r['value']}**" if str(r["value"]) == against else str(r["value"]),
                str(r["seeds"]),
                num(r["success_mean"]),
                interval(r["success_ci_low"], r["success_ci_high"]),
                per_seed,
                *diff,
            ]
        )
    head = ["dataset", "arm", "seeds", "final", "95 % t-CI", "per seed", f"− {against}"]
    head += ["95 % t-CI", "p (Holm)"]
    text = table(head, rows)
    named = {a for path in REPORTS[name].records for a in _arms(record(path))}
    finished = {str(r["value"]) for r in rep.rows}
    if named - finished:
        text += "\n\nNo finished run yet: " + ", ".join(sorted(named - finished)) + "."
    return text


def _arms(rec: dict) -> list[str]:
    """The control arms a controls sweep's record names (its `controls` parameter)."""
    return eval_list(rec["params"].get("controls", "[]"))


def eval_list(text: str) -> list[str]:
    """A list param as MLflow recorded it ("['a', 'b']")."""
    return re.findall(r"'([^']*)'", text)


def long_finals(name: str, labels: dict[str, str], paper: dict[str, str]) -> str:
    """Each long run's final beside the same seed at paper steps (the reports in `paper`,
    per dataset) and the best evaluation on its way there."""
    rep = report(name)
    rows = []
    for key, label in labels.items():
        r = row(rep, key)
        dataset, method = key.split("/")
        short = report(paper[dataset])
        at_paper = seed_curve(short, method, 0)
        curve = seed_curve(rep, key, 0)
        best = max(curve.values())
        steps = [s for s, v in curve.items() if v == best]
        rows.append(
            [
                _short(dataset),
                label,
                num(r["scores"][0]),
                f"{num(score(short, method, 0))} ({max(at_paper) // 1000}k)",
                f"{num(best)} ({steps_text(steps)})",
            ]
        )
    head = ["dataset", "method", "final at 2·10⁵", "seed 0 at paper steps"]
    return table([*head, "best evaluation on the way (updates)"], rows)


def _short(dataset: str) -> str:
    return dataset.removeprefix("pointmaze-")


# --- renderers of records of other shapes -------------------------------------------------


def probe(key: str) -> dict:
    return record("inference_probe.json")[key]


def probe_medium(keys: tuple[str, ...]) -> str:
    """The inference probe of the medium policies: v(s, g) per test pair (mean over the
    runs), success per pair under each Q conditioning, the test and demonstrated means."""
    runs = [probe(k) for k in keys]
    pairs = list(runs[0]["v_per_pair_test"])
    demo_v = {
        p: np.mean([r["v_per_pair_demonstrated"][p] for r in runs])
        for p in runs[0]["v_per_pair_demonstrated"]
    }
    rows = [
        [f"v(s, g), mean of {len(runs)} seeds"]
        + [num(np.mean([r["v_per_pair_test"][p] for r in runs])) for p in pairs]
        + ["", span(max(demo_v.values()), min(demo_v.values()))]
    ]
    for q in ("raw", "clamp", "max"):
        got = [r[f"q_condition={q}"] for r in runs]
        rows.append(
            [f"success, q {q}"]
            + [num(np.mean([g["test"]["per_pair"][p] for g in got])) for p in pairs]
            + [num(np.mean([g["test"]["success"] for g in got]))]
            + [num(np.mean([g["demonstrated"]["success"] for g in got]))]
        )
    return table(["", *map(pair_name, pairs), "test mean", "demonstrated pairs"], rows)


def label_range(keys: tuple[str, ...]) -> str:
    """The probed runs' training label ranges: floors, then tops, each as "a … b"."""
    floors = [probe(k)["label_range"][0] for k in keys]
    tops = [probe(k)["label_range"][1] for k in keys]
    return f"{span(max(floors), min(floors))} to {span(min(tops), max(tops))}"


def probe_umaze(labels: dict[str, str]) -> str:
    """The seed-100 umaze policies under each Q conditioning, v at the test starts (mean,
    min … max) and the training labels' range."""
    rows = []
    for key, label in labels.items():
        p = probe(key)
        q = {c: p[f"q_condition={c}"] for c in ("raw", "clamp", "max")}
        demo = {num(q[c]["demonstrated"]["success"]) for c in q}
        v = p["v_at_test_starts"]
        rows.append(
            [label]
            + [num(q[c]["test"]["success"]) for c in q]
            + [
                " / ".join(num(q[c]["demonstrated"]["success"]) for c in q)
                if len(demo) > 1
                else demo.pop(),
                f"{num(v['mean'], 1)} ({num(v['min'], 1)} … {num(v['max'], 1)})",
                f"{num(p['label_range'][0], 1)} … {num(p['label_range'][1], 1)}",
            ]
        )
    head = ["final policy (18k updates)", "test, raw", "test, clamp", "test, max"]
    return table([*head, "demonstrated (all three)", "v at the test starts", "label range"], rows)


def probe_antmaze(labels: dict[str, tuple[str, str]]) -> str:
    """The seed-0 antmaze policies on the test and the demonstrated pairs; labels maps a
    row label to (probe key, Q conditioning)."""
    rows, pairs = [], None
    for label, (key, q) in labels.items():
        got = probe(key)[f"q_condition={q}"]
        pairs = pairs or list(got["demonstrated"]["per_pair"])
        rows.append(
            [label, num(got["test"]["success"]), num(got["demonstrated"]["success"])]
            + [num(got["demonstrated"]["per_pair"][p]) for p in pairs]
        )
    return table(["seed-0 final", "test", "demonstrated", *map(pair_name, pairs)], rows)


def round1_curves(path: str, labels: dict[str, str]) -> str:
    """Every run of a selection sweep with its curve, the interrupted ones included (the
    report leaves out runs that did not reach their last step)."""
    runs = {r["value"]: r for r in record(path)["runs"]}
    steps = sorted({s for r in runs.values() for s, _ in r["curve"]})
    last = max(steps)
    head = ["method"] + [str(s) for s in steps[:-1]] + [f"{last} (final, 100 episodes)"]
    rows = []
    for key, label in labels.items():
        curve = dict(runs[key]["curve"])
        cells = [num(curve[s]) if s in curve else "" for s in steps]
        if not runs[key]["reached_last_step"]:
            cells[len(curve)] = "(interrupted)"
        rows.append([label, *cells])
    return table(head, rows)


def round2(path: str, labels: dict[str, tuple[str, str | None]], best: tuple[str, ...]) -> str:
    """The selection's finals (runs that reached their last step) beside the probe of the
    same weights; labels maps "dataset/value" to (label, probe key or None); `best` names
    the rows whose best evaluation on the way is said beside the final."""
    runs = {f"{r['series']}/{r['value']}": r for r in record(path)["runs"]}
    rows = []
    for key, (label, probe_key) in labels.items():
        run = runs[key]
        if not run["reached_last_step"]:
            raise ValueError(f"{path}: {key} did not reach its last step")
        final = num(run["final_success"])
        if key in best:
            curve = dict(run["curve"])
            top = max(curve.values())
            final += (
                f" ({num(top)} at {steps_text([s for s, v in curve.items() if v == top])} updates)"
            )
        cells = [_short(run["series"]), label, final]
        if probe_key:
            p = probe(probe_key)
            cells += [
                num(p[f"q_condition={q}"]["test"]["success"]) for q in ("raw", "clamp", "max")
            ]
            cells += [num(p["q_condition=raw"]["demonstrated"]["success"])]
        else:
            cells += ["", "", "", ""]
        rows.append(cells)
    head = ["dataset", "variant", "final", "probe: raw", "clamp", "max", "demonstrated"]
    return table(head, rows)


def decoder_scale() -> str:
    d = record("decoder_scale.json")
    sizes = ", ".join(
        f"{_short(name)} {num(v['decoder_sigma_m'][0])} × {num(v['decoder_sigma_m'][1])} m"
        for name, v in sorted(d["datasets"].items(), key=lambda kv: kv[1]["goal_std_m"][0])
    )  # the smallest maze first
    return (
        f"{num(d['decoder_sigma_standardised'], 3)} in standardised goal units (SPOT's β = "
        f"{d['beta']}, d_z = {d['latent_dim']}), i.e. {sizes}"
    )


def label_sets(path: str) -> str:
    """The hindsight and the augmented column of a labelled-TGDA set, as `gcrsl labels
    --json` described them."""
    sets = record(path)
    tgda = next(s for s in sets if s["augment"] == "tgda")
    hind, aug = tgda["hindsight"], tgda["augmented"]
    return (
        f"hindsight log p median {num(hind['log_density_percentiles']['50'], 3)} with "
        f"{100 * hind['share_near_ceiling']:.1f} % within 0.1 nats of the decoder's ceiling; "
        f"TGDA median {num(aug['log_density_percentiles']['50'], 3)}, "
        f"{100 * aug['share_near_ceiling']:.1f} % near it"
    )


# --- the claims table ---------------------------------------------------------------------

FIELD = re.compile(r"\{(\w+):([^:{}]+):(\w+)\}")


def fill(template: str) -> str:
    """Replace {report:key:field} by that number of the report's row `key`: mean, ci,
    mci (mean and interval), seeds (the per-seed finals), range (lowest–highest seed),
    n (the seeds), s<N> (seed N's final)."""

    def one(match: re.Match) -> str:
        name, key, what = match.groups()
        r = row(report(name), key)
        if what == "mean":
            return num(r["success_mean"])
        if what == "ci":
            return interval(r["success_ci_low"], r["success_ci_high"])
        if what == "mci":
            return f"{num(r['success_mean'])} {interval(r['success_ci_low'], r['success_ci_high'])}"
        if what == "seeds":
            return ", ".join(num(x) for x in r["scores"])
        if what == "range":
            return f"{num(min(r['scores']))}–{num(max(r['scores']))}"
        if what == "n":
            return str(r["seeds"])
        if what.startswith("s") and what[1:].isdigit():
            return num(score(report(name), key, int(what[1:])))
        raise KeyError(f"unknown field {what!r} in {match.group(0)}")

    return FIELD.sub(one, template)


# claim -> (our measurement, with {report:key:field} numbers; the verdict, hand-written)
CLAIMS: dict[str, tuple[str, str]] = {
    (
        "the gain is Q-maximisation, not the learning rate or the fixed goal table "
        "(*Where the gain comes from*)"
    ): (
        "umaze, seed 12 only (all ten arms): gcreinsl-rvs {controls:gcreinsl-rvs:s12}; same "
        "goal table with no Q {controls:goal-table-no-q:s12}, with a hindsight/augmented flag "
        "for Q {controls:goal-table-flag:s12}; GCReinSL at lr 10⁻³ "
        "{controls:gcreinsl-rvs@lr1e-3:s12}; the paper's density labels and raw Q "
        "{controls:gcreinsl-rvs-paper:s12}; rvs+tgda {controls:rvs+tgda:s12} at lr 10⁻³ and "
        "{controls:rvs+tgda@lr2e-4:s12} at GCReinSL's 2·10⁻⁴; rvs+sgda "
        "{controls:rvs+sgda:s12} and {controls:rvs+sgda@lr2e-4:s12}",
        "**not decided**: one seed, no interval, no test. On it the conditioning input is "
        "needed (no Q: 0) but a binary flag does as well as Q, which points to Q as a switch "
        "between own-trajectory and augmented goals rather than a maximised value; the "
        "lr-matched baselines do not close the gap. Five seeds on two datasets: about 15 h "
        "here",
    ),
    "Fig. 4: GCReinSL-RvS ≥ RvS, RvS+SGDA, RvS+TGDA on every pointmaze dataset": (
        "**umaze, 5 seeds, 18k updates, 100 final episodes per seed:** gcreinsl-rvs "
        "{umaze:gcreinsl-rvs:mci} against rvs {umaze:rvs:mci}, rvs+sgda {umaze:rvs+sgda:mci}, "
        "rvs+tgda {umaze:rvs+tgda:mci} (mean, 95 % t-interval). **medium, 5 seeds, 30k "
        "updates, 102 final episodes per seed:** gcreinsl-rvs {medium:gcreinsl-rvs:mci} "
        "against rvs {medium:rvs:mci}, rvs+sgda {medium:rvs+sgda:mci}, rvs+tgda "
        "{medium:rvs+tgda:mci}",
        "**holds on umaze** (above every baseline's mean; above rvs+tgda on 4 of 5 seeds, the "
        "intervals overlap with it); **holds on medium in the mean and per seed against RvS** "
        "(above every baseline's mean; above rvs and rvs+sgda on every seed, above rvs+tgda on "
        "4 of 5; the interval overlaps rvs's by 0.06 and rvs+tgda's; the margin over RvS is ≈ "
        "0.2, not Fig. 4's, and it solves other pairs than RvS, below)",
    ),
    "§5.2: the gain comes from sampling unseen (state, goal) combinations": (
        "seed 100, umaze: without cross-trajectory goals GCReinSL scores 0 on the test pairs "
        "under every Q conditioning while it reaches the goals its data demonstrates (1.0); "
        "with labelled SGDA/TGDA it scores 0.06–0.85 (below)",
        "holds (as a necessary condition)",
    ),
    "Fig. 6 right: success rises with m on medium": (
        "3 seeds, 30k updates, 102 final episodes per seed: m 0.7 {m:0.7:mci}, 0.9 "
        "{m:0.9:mci}, 0.99 {m:0.99:mci}, 0.999 {m:0.999:mci}; rvs {m:rvs:mci}",
        "partly: the means rise with m, by 0.03 in all, inside every interval (the seeds spread "
        "{m:0.7:range} at one m); every m is above RvS in the mean, none at 95 %",
    ),
    "Table 2: m = 0.9 for RvS on umaze, 0.99 on medium": (
        "umaze, 5 seeds: m 0.9 (Table 2) {umaze:gcreinsl-rvs:mci}, m 0.99 "
        "{umaze:gcreinsl-rvs_m0.99:mci}; seed 100: m 0.9 → {round1:gcreinsl-rvs+tgda:mean}, "
        "0.99 → {round2:pointmaze-umaze/tgda_m0.99:mean}, 0.999 → "
        "{round2:pointmaze-umaze/tgda_m0.999:mean}. medium, 3 seeds: m 0.99 {m:0.99:mci}, "
        "within 0.01 of the best mean, the narrowest interval",
        "partly: on medium 0.99 is not contradicted (no m is better); on umaze 0.99 is at least "
        "as good as Table 2's 0.9 (higher on 3 of 5 seeds, equal on 2), within the intervals",
    ),
    "Fig. 5: GCReinSL improves RvS on antmaze (and is below TGDA on medium)": (
        "**antmaze-umaze (the previous walker's data), 3 seeds, 60k updates, 100 final "
        "episodes per seed:** gcreinsl-rvs {fig5:gcreinsl-rvs:mci} against rvs {fig5:rvs:mci} "
        "and rvs+tgda {fig5:rvs+tgda:mci}. **On the shipped walker's data, 3 seeds (fp32):** "
        "gcreinsl-rvs {fig5c:gcreinsl-rvs:mci} ({fig5c:gcreinsl-rvs:seeds}) against rvs "
        "{fig5c:rvs:mci} ({fig5c:rvs:seeds}) and rvs+tgda {fig5c:rvs+tgda:mci} "
        "({fig5c:rvs+tgda:seeds})",
        "**partly:** on the previous data above RvS on every seed, as Fig. 5 says; on the "
        "shipped walker's data above RvS on seeds 0 and 1 and below it on seed 2 "
        "({fig5c:gcreinsl-rvs:s2} against {fig5c:rvs:s2}), means {fig5c:gcreinsl-rvs:mean} "
        "against {fig5c:rvs:mean}: not clearly reproduced. **Below or level with RvS + TGDA on "
        "every seed of both datasets** ({fig5:gcreinsl-rvs:s0} / {fig5:gcreinsl-rvs:s1} / "
        "{fig5:gcreinsl-rvs:s2} against {fig5:rvs+tgda:s0} / {fig5:rvs+tgda:s1} / "
        "{fig5:rvs+tgda:s2}; {fig5c:gcreinsl-rvs:s0} / {fig5c:gcreinsl-rvs:s1} / "
        "{fig5c:gcreinsl-rvs:s2} against {fig5c:rvs+tgda:s0} / {fig5c:rvs+tgda:s1} / "
        "{fig5c:rvs+tgda:s2}), which Fig. 5 reports for medium, not umaze. All three are far "
        "below the oracle (0.95). Medium and large not run",
    ),
    "reference baselines: RvS/DT fail to stitch, TGDA helps": (
        "umaze, 5 seeds: rvs {umaze:rvs:mean} at the end (1.00 at 100–178 updates on 4 of 5 "
        "seeds, then lost), TGDA {umaze:rvs+tgda:mean}, SGDA {umaze:rvs+sgda:mean}; medium, 5 "
        "seeds: rvs {medium:rvs:mean}, rvs+TGDA {medium:rvs+tgda:mean}, rvs+SGDA "
        "{medium:rvs+sgda:mean} final. At 2·10⁵ updates (seed 0): umaze rvs "
        "{long:pointmaze-umaze/rvs:mean}, rvs+SGDA {long:pointmaze-umaze/rvs+sgda:mean}, "
        "rvs+TGDA {long:pointmaze-umaze/rvs+tgda:mean}; medium rvs "
        "{long:pointmaze-medium/rvs:mean}, rvs+SGDA {long:pointmaze-medium/rvs+sgda:mean}, "
        "rvs+TGDA {long:pointmaze-medium/rvs+tgda:mean}",
        "holds on umaze; **does not hold on medium at 5 seeds**: TGDA is not above plain RvS "
        "({medium:rvs+tgda:mean} against {medium:rvs:mean}, above it on seed 0 only), SGDA is "
        "below it. Training 7–11× longer raises one baseline's final on its seed, umaze SGDA "
        "({umaze:rvs+sgda:s0} → {long:pointmaze-umaze/rvs+sgda:mean}, below GCReinSL's "
        "{umaze:gcreinsl-rvs:mean} mean), and no other (umaze TGDA falls to "
        "{long:pointmaze-umaze/rvs+tgda:mean}), so the rows are not undertrained except perhaps "
        "that one; DT was not run at a reference length",
    ),
}


def claims() -> str:
    rows = [[claim, fill(ours), fill(verdict)] for claim, (ours, verdict) in CLAIMS.items()]
    return table(["claim (paper)", "our measurement", "verdict"], rows)


# --- the manifest -------------------------------------------------------------------------

RVS4 = {"rvs": "rvs", "rvs+sgda": "rvs + SGDA", "rvs+tgda": "rvs + TGDA"}
ANT = {"rvs": "rvs", "rvs+tgda": "rvs + TGDA"}
M_ROWS = {"0.7": "0.7", "0.9": "0.9", "0.99": "0.99", "0.999": "0.999", "rvs": "rvs"}
LONG = {
    f"pointmaze-{d}/{k}": v for d in ("umaze", "medium") for k, v in RVS4.items()
}  # dataset/method -> label
MEDIUM_PROBES = tuple(f"medium-s{i}-gcreinsl-rvs-reported-final" for i in range(5))


@dataclass(frozen=True)
class Block:
    """One generated block of the page: `render()` is its text; `inline` blocks sit inside
    a sentence (no blank lines around them)."""

    render: Callable[[], str]
    records: tuple[str, ...] = field(default=())  # for the docs: which records it reads
    inline: bool = False


def _block(fn: Callable[..., str], *args, records=(), inline=False, bold=(), **kwargs) -> Block:
    """A block of `fn(*args, **kwargs)`; `bold`: (row label, column) cells to set in bold."""
    return Block(lambda: _bolden(fn(*args, **kwargs), bold), tuple(records), inline)


def _bolden(text: str, cells: tuple[tuple[str, int], ...]) -> str:
    lines = text.split("\n")
    for label, column in cells:
        at = [i for i, line in enumerate(lines) if line.startswith(f"| {label} |")]
        if len(at) != 1:
            raise ValueError(f"{len(at)} rows labelled {label!r} to set in bold")
        parts = lines[at[0]].split(" | ")
        parts[column] = f"**{parts[column]}**"
        lines[at[0]] = " | ".join(parts)
    return "\n".join(lines)


def _reports(*names: str) -> tuple[str, ...]:
    return tuple(p for n in names for p in REPORTS[n].records + REPORTS[n].borrow)


BLOCKS: dict[str, Block] = {
    "claims": Block(claims, _reports(*REPORTS)),
    "controls": _block(controls, "controls", records=_reports("controls")),
    "controls-labels": _block(
        label_sets,
        "controls_umaze_seed12_labels.json",
        inline=True,
        records=("controls_umaze_seed12_labels.json",),
    ),
    "umaze-finals": _block(
        finals,
        "umaze",
        records=_reports("umaze"),
        bold_mean=("gcreinsl-rvs",),
        labels={
            **RVS4,
            "gcreinsl-rvs": "**gcreinsl-rvs** (labelled TGDA, clamped Q, m 0.9)",
            "gcreinsl-rvs_m0.99": "gcreinsl-rvs, m 0.99",
        },
    ),
    "umaze-curves": _block(
        curves,
        "umaze",
        records=_reports("umaze"),
        labels={
            **RVS4,
            "gcreinsl-rvs": "gcreinsl-rvs",
            "gcreinsl-rvs_m0.99": "gcreinsl-rvs, m 0.99",
        },
    ),
    "medium-finals": _block(
        finals,
        "medium",
        records=_reports("medium"),
        bold_mean=("gcreinsl-rvs",),
        labels={**RVS4, "gcreinsl-rvs": "**gcreinsl-rvs** (labelled TGDA, clamped Q, m 0.99)"},
    ),
    "medium-curves": _block(
        curves,
        "medium",
        records=_reports("medium"),
        labels={**RVS4, "gcreinsl-rvs": "gcreinsl-rvs"},
    ),
    "medium-pairs": _block(
        per_pair,
        "medium",
        records=_reports("medium"),
        labels={**RVS4, "gcreinsl-rvs": "gcreinsl-rvs"},
    ),
    "long-finals": _block(
        long_finals,
        "long",
        LONG,
        {"pointmaze-umaze": "umaze", "pointmaze-medium": "medium"},
        records=_reports("long", "umaze", "medium"),
    ),
    "long-curves": _block(curves, "long", LONG, dataset=True, records=_reports("long")),
    "probe-medium": _block(probe_medium, MEDIUM_PROBES, records=("inference_probe.json",)),
    "probe-medium-range": _block(
        label_range, MEDIUM_PROBES, records=("inference_probe.json",), inline=True
    ),
    "m-finals": _block(
        finals, "m", {**M_ROWS, "0.99": "0.99 (Table 2's)"}, head="m", records=_reports("m")
    ),
    "m-curves": _block(curves, "m", M_ROWS, head="m", records=_reports("m")),
    "m-pairs": _block(per_pair, "m", M_ROWS, head="m", records=_reports("m")),
    "probe-umaze-s100": _block(
        probe_umaze,
        records=("inference_probe.json",),
        bold=(("gcreinsl-rvs + labelled TGDA", 2),),
        labels={
            "umaze-s100-gcreinsl-rvs-final": "gcreinsl-rvs (no augmentation)",
            "umaze-s100-vae_goals_discounted-final": "gcreinsl-rvs, VAE goals discounted (γ 0.99)",
            "umaze-s100-gcreinsl-rvs+sgda-final": "gcreinsl-rvs + labelled SGDA",
            "umaze-s100-gcreinsl-rvs+tgda-final": "gcreinsl-rvs + labelled TGDA",
        },
    ),
    "round1-curves": _block(
        round1_curves,
        "selection_round1_umaze.json",
        records=("selection_round1_umaze.json",),
        labels={
            "rvs": "rvs",
            "gcreinsl-rvs": "gcreinsl-rvs",
            "vae_goals_discounted": "gcreinsl-rvs, discounted VAE goals",
            "gcreinsl-rvs+sgda": "gcreinsl-rvs + SGDA",
            "gcreinsl-rvs+tgda": "gcreinsl-rvs + TGDA",
            "q_clamp": "q_clamp (trained as gcreinsl-rvs)",
        },
    ),
    "round2": _block(
        round2,
        "selection_round2.json",
        records=("selection_round2.json", "inference_probe.json"),
        best=("pointmaze-umaze/rvs",),
        bold=(
            ("umaze | gcreinsl-rvs + TGDA, m 0.99", 4),
            ("medium | gcreinsl-rvs + SGDA, m 0.99", 2),
        ),
        labels={
            "pointmaze-umaze/rvs": ("rvs", None),
            "pointmaze-umaze/sgda_m0.99": (
                "gcreinsl-rvs + SGDA, m 0.99",
                "umaze-s100-sgda_m0.99-final",
            ),
            "pointmaze-umaze/tgda_m0.99": (
                "gcreinsl-rvs + TGDA, m 0.99",
                "umaze-s100-tgda_m0.99-final",
            ),
            "pointmaze-umaze/tgda_m0.999": (
                "gcreinsl-rvs + TGDA, m 0.999",
                "umaze-s100-tgda_m0.999-final",
            ),
            "pointmaze-medium/rvs": ("rvs", None),
            "pointmaze-medium/sgda_m0.99": (
                "gcreinsl-rvs + SGDA, m 0.99",
                "medium-s100-sgda_m0.99-final",
            ),
            "pointmaze-medium/tgda_m0.99": (
                "gcreinsl-rvs + TGDA, m 0.99",
                "medium-s100-tgda_m0.99-final",
            ),
        },
    ),
    "decoder-scale": _block(decoder_scale, records=("decoder_scale.json",), inline=True),
    "fig5c-finals": _block(
        finals,
        "fig5c",
        records=_reports("fig5c", "fig5"),
        bold_mean=("gcreinsl-rvs",),
        mean_head="mean, seeds 0–2",
        pairs=True,
        beside=("fig5", "previous walker's data, seeds 0–2 (mean)"),
        labels={**ANT, "gcreinsl-rvs": "**gcreinsl-rvs**"},
    ),
    "fig5c-curves": _block(
        curves, "fig5c", {**ANT, "gcreinsl-rvs": "gcreinsl-rvs"}, records=_reports("fig5c")
    ),
    "fig5-finals": _block(
        finals,
        "fig5",
        records=(*_reports("fig5"), "ant_walker_fast/oracle_test50_mean.json"),
        bold_mean=("gcreinsl-rvs",),
        pairs=True,
        oracle="ant_walker_fast/oracle_test50_mean.json",
        labels={**ANT, "gcreinsl-rvs": "**gcreinsl-rvs** (labelled TGDA, clamped Q, m 0.99)"},
    ),
    "fig5-curves": _block(
        curves, "fig5", {**ANT, "gcreinsl-rvs": "gcreinsl-rvs"}, records=_reports("fig5")
    ),
    "probe-antmaze": _block(
        probe_antmaze,
        records=("inference_probe.json",),
        bold=(("rvs", 2),),
        labels={
            "rvs": ("antmaze-umaze/rvs/seed0/final", "None"),
            "rvs + TGDA": ("antmaze-umaze/rvs+tgda/seed0/final", "None"),
            "gcreinsl-rvs, Q clamped (the default)": (
                "antmaze-umaze/gcreinsl-rvs/seed0/final",
                "clamp",
            ),
            "gcreinsl-rvs, raw Q": ("antmaze-umaze/gcreinsl-rvs/seed0/final", "raw"),
            "gcreinsl-rvs, max Q": ("antmaze-umaze/gcreinsl-rvs/seed0/final", "max"),
        },
    ),
}


# --- rewriting the page -------------------------------------------------------------------

MARKER = re.compile(r"<!-- (/?)paper:([\w.-]+) -->")


class PageError(ValueError):
    pass


def rewrite(text: str, render: Callable[[str], str]) -> tuple[str, list[str]]:
    """The page with every block's content replaced by `render(name)`, and the names of
    the blocks whose content changed. A start marker without its end marker, an end
    marker without a start, an unknown name (`render` raises KeyError) and a block that
    appears twice are a PageError naming the block."""
    out, stale, seen, pos, skip = [], [], set(), 0, 0
    for match in MARKER.finditer(text):
        if match.start() < skip:
            continue  # the end marker of the block just handled
        closing, name = match.groups()
        line = text.count("\n", 0, match.start()) + 1
        if closing:
            raise PageError(f"block {name}: end marker on line {line} without a start marker")
        if name in seen:
            raise PageError(f"block {name}: on the page twice (line {line})")
        seen.add(name)
        end_marker = f"<!-- /paper:{name} -->"
        end = text.find(end_marker, match.end())
        other = MARKER.search(text, match.end())
        if end < 0 or (other and other.start() < end):
            raise PageError(f"block {name}: no end marker <!-- /paper:{name} --> after line {line}")
        try:
            body = render(name)
        except KeyError as exc:
            if exc.args and exc.args[0] == name:
                raise PageError(f"unknown block {name} on line {line}") from None
            raise
        out.append(text[pos : match.end()])
        if text[match.end() : end] != body:
            stale.append(name)
        out.append(body)
        pos, skip = end, end + len(end_marker)
    out.append(text[pos:])
    return "".join(out), stale


def render_block(name: str) -> str:
    block = BLOCKS[name]
    body = block.render()
    return body if block.inline else f"\n{body}\n"


def build(page: Path = PAGE) -> tuple[str, list[str], list[str]]:
    """(the regenerated page, the stale blocks, the manifest's blocks missing from it)."""
    text = page.read_text()
    new, stale = rewrite(text, render_block)
    present = set(MARKER.findall(text))
    missing = [n for n in BLOCKS if ("", n) not in present]
    return new, stale, missing


def write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# --- figures ------------------------------------------------------------------------------

# Values the paper's *text* states for a point of one of its figures (figure -> panel ->
# method -> value). Figs. 4-6 are bar and line charts whose values the text does not give
# (the OCR copy has only the axes' ticks, e.g. Fig. 5's 0.375), so there is none yet: a
# figure draws a published value only where it is entered here from the text.
PUBLISHED: dict[str, dict[str, dict[str, float]]] = {}

# figure -> (title, [(panel title, report, {key: label})])
FIGURES: dict[str, tuple[str, list[tuple[str, str, dict[str, str]]]]] = {
    "fig4_rvs": (
        "Fig. 4 (RvS panel): final success on the pointmazes",
        [
            ("pointmaze-umaze", "umaze", {**RVS4, "gcreinsl-rvs": "GCReinSL-RvS"}),
            ("pointmaze-medium", "medium", {**RVS4, "gcreinsl-rvs": "GCReinSL-RvS"}),
        ],
    ),
    "fig5": (
        "Fig. 5 (RvS panel): final success on antmaze-umaze",
        [
            ("previous walker's data", "fig5", {**ANT, "gcreinsl-rvs": "GCReinSL-RvS"}),
            ("shipped walker's data", "fig5c", {**ANT, "gcreinsl-rvs": "GCReinSL-RvS"}),
        ],
    ),
    "fig6_right": (
        "Fig. 6 (right): final success against m on pointmaze-medium",
        [
            (
                "pointmaze-medium",
                "m",
                {"0.7": "0.7", "0.9": "0.9", "0.99": "0.99", "0.999": "0.999", "rvs": "RvS"},
            )
        ],
    ),
}


def figures(folder: Path) -> list[Path]:
    """One PNG per paper figure: each seed's final a point, the mean with its 95 %
    t-interval a bar, and the paper's value (a cross) where `PUBLISHED` has one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, (title, panels) in FIGURES.items():
        fig, axes = plt.subplots(
            1, len(panels), figsize=(4.6 * len(panels), 3.8), squeeze=False, constrained_layout=True
        )
        for ax, (panel, rep_name, labels) in zip(axes[0], panels, strict=True):
            rep = report(rep_name)
            published = PUBLISHED.get(name, {}).get(panel, {})
            for x, (key, _label) in enumerate(labels.items()):
                r = row(rep, key)
                jitter = np.linspace(-0.12, 0.12, len(r["scores"]))
                ax.scatter(x + jitter, r["scores"], s=14, alpha=0.6, color="C0", zorder=3)
                lo, hi = r["success_ci_low"], r["success_ci_high"]
                err = (
                    None if math.isnan(lo) else [[r["success_mean"] - lo], [hi - r["success_mean"]]]
                )
                ax.errorbar(x, r["success_mean"], yerr=err, fmt="s", color="k", capsize=5, zorder=4)
                if key in published:
                    ax.scatter(x + 0.25, published[key], marker="x", s=40, color="C3", zorder=5)
            ax.set_xticks(range(len(labels)), list(labels.values()), rotation=20, ha="right")
            ax.set_ylim(-0.03, 1.03)
            ax.set_ylabel("final success rate")
            n = max(row(rep, k)["seeds"] for k in labels)
            ax.set_title(f"{panel} ({n} seeds)", fontsize=9)
            ax.grid(alpha=0.3, axis="y")
        note = "points: seeds; black: mean and 95 % t-interval"
        note += (
            "; red x: the paper's value"
            if PUBLISHED.get(name)
            else "; the paper's text gives no value"
        )
        fig.suptitle(f"{title}\n{note}", fontsize=9)
        path = folder / f"{name}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sweeps.paper", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--page", type=Path, default=PAGE)
    parser.add_argument("--check", action="store_true", help="exit 1 if any block is stale")
    parser.add_argument("--figures", type=Path, metavar="DIR", help="write one PNG per figure")
    args = parser.parse_args(argv)
    try:
        new, stale, missing = build(args.page)
    except (PageError, ValueError) as exc:
        sys.stderr.write(f"paper: error: {exc}\n")
        return 2
    if missing:
        sys.stderr.write(f"paper: error: blocks not on the page: {', '.join(missing)}\n")
        return 2
    if args.figures:
        for path in figures(args.figures):
            print(f"wrote {path}")
    if args.check:
        if stale:
            sys.stderr.write(
                f"paper: {args.page} is stale in {len(stale)} block(s): {', '.join(stale)}; "
                "run python -m sweeps.paper\n"
            )
            return 1
        print(f"{args.page}: {len(BLOCKS)} blocks agree with the records")
        return 0
    if stale:
        write_atomic(args.page, new)
    print(
        f"{args.page}: rewrote {len(stale)} of {len(BLOCKS)} blocks"
        + (f" ({', '.join(stale)})" if stale else "")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
