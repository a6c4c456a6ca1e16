"""Formatting and the table renderers of docs/reproduction.md's blocks.

Intervals are formatted from the full-precision bounds, once (never from the three-decimal
report). Records of another shape (the inference probe, label-set descriptions, the decoder
scale, the selection rounds' unfinished runs) have small renderers of their own below."""

from __future__ import annotations

import math
import re

import numpy as np

from sweeps import selection
from sweeps.paper.sources import (
    REPORTS,
    SELECTION_RECORDS,
    curve_means,
    pair_means,
    paired,
    read_records,
    record,
    report,
    row,
    score,
    seed_curve,
)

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
    rows = []
    for r in sorted(rep.rows, key=lambda r: _dataset_first(r, against)):
        p = paired(rep, r)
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
    text += (
        f"\n\n− {against}: the mean difference over the seeds both arms finished (same seed, "
        "same evaluation episodes); its interval and Holm's p need two or more such seeds, and "
        "the p also needs the differences to vary across seeds (the same difference at every "
        "seed gives no t-test: —; Holm's family is the rows with a p)."
    )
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


_MAZE_ORDER = ("umaze", "medium", "large")  # the paper's order, smallest maze first


def _dataset_first(row: dict, against: str) -> tuple[int, bool]:
    """Sort key of a controls row: grouped by maze (the paper's order), the reference arm
    first in each; the rest keep the report's order (sorted() is stable)."""
    maze = _short(row["method"])
    rank = _MAZE_ORDER.index(maze) if maze in _MAZE_ORDER else len(_MAZE_ORDER)
    return rank, str(row["value"]) != against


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


def selection_validation() -> str:
    """The validation-pair default selection: every arm's finals per cell and the fixed
    rule's verdicts (`sweeps.selection`), from the committed selection_validation records."""
    if not SELECTION_RECORDS:
        return "No validation-pair selection record is committed yet."
    return selection.finals_table(read_records(SELECTION_RECORDS)).rstrip("\n")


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
