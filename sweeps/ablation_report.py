"""Ablation reports: per-config aggregates over seeds, t-intervals, figure, tables.

Input is one `TrialOutcome` per finished run: which method it was, the value of the swept
parameter (None for the reference method), its seed and its final success. The report is a
table (one row per method and value), a figure (success against the swept value, each seed
a point, the mean with a 95% Student-t interval, the reference drawn across), and flat
aggregate metrics. The interval is a t-interval because sweeps run about five seeds: a
percentile bootstrap of five numbers is too narrow (it cannot reach past the sample's own
range, and its coverage at n = 5 is well under 95 %).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gcrsl.files import atomic_write, atomic_write_json
from sweeps import ablation_figures
from sweeps.ablation_figures import save_png
from sweeps.stats import CONFIDENCE, holm, paired_t_p, t_interval

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "CONFIDENCE",
    "AblationReport",
    "TrialOutcome",
    "build_report",
    "holm",
    "paired_t_p",
    "t_interval",
]


@dataclass(frozen=True)
class TrialOutcome:
    method: str  # e.g. "gcreinsl-rvs" or "rvs"
    value: Any  # the swept parameter's value; None for a reference method
    seed: int
    success: float  # final eval/success
    steps: int = 0
    curve: tuple[tuple[int, float], ...] = ()  # (update, eval/success) at every evaluation
    per_pair: tuple[tuple[str, float], ...] = ()  # (test pair, final success on it)


@dataclass
class AblationReport:
    swept: str  # the swept parameter, e.g. "m"
    rows: list[dict[str, Any]] = field(default_factory=list)  # one per (method, value)
    reference: str | None = None  # the reference method's name, if any
    excluded: dict[str, int] = field(default_factory=dict)  # runs left out, by why
    # (method, value) -> [(seed, curve)]: success against updates, per run
    curves: dict[tuple[str, Any], list[tuple[int, tuple]]] = field(default_factory=dict)
    # (method, value) -> [{test pair: final success}], one per run that has them
    per_pair: dict[tuple[str, Any], list[dict[str, float]]] = field(default_factory=dict)
    caption: str = ""  # said before the table and on the figure (a smoke run says so)
    paired: list[dict[str, Any]] = field(default_factory=list)  # from `pair_against`

    def pair_against(self, against: str) -> list[dict[str, Any]]:
        """Paired differences of every row against the row of value `against` in the same
        series (e.g. each control arm against gcreinsl-rvs on its dataset), kept in
        `paired`. Runs pair by seed: the same seed means the same dataset and evaluation
        episodes (eval_seed), so the seed-to-seed noise both share cancels. Each row: the
        seeds paired, the mean difference (row - `against`) with its 95 % t-interval, the
        two-sided paired t-test's p, and Holm's p over all rows (the family of comparisons
        the report makes). Raises ValueError when no series has a row of that value."""
        if not any(str(r["value"]) == against for r in self.rows):
            values = sorted({str(r["value"]) for r in self.rows})
            raise ValueError(f"no row of value {against!r} to pair against; values: {values}")
        by_key = {(r["method"], str(r["value"])): r for r in self.rows}
        out = []
        for r in self.rows:
            base = by_key.get((r["method"], against))
            if base is None or base is r:
                continue
            theirs = dict(zip(base["seed_list"], base["scores"], strict=True))
            seeds = [s for s in r["seed_list"] if s in theirs]
            mine = dict(zip(r["seed_list"], r["scores"], strict=True))
            diffs = [mine[s] - theirs[s] for s in seeds]
            low, high = t_interval(diffs, bounds=(-1.0, 1.0))
            out.append(
                {
                    "series": r["method"],
                    "value": r["value"],
                    "against": against,
                    "seeds": seeds,
                    "differences": diffs,
                    "mean_difference": float(np.mean(diffs)) if diffs else math.nan,
                    "ci_low": low,
                    "ci_high": high,
                    "p": paired_t_p(diffs),
                }
            )
        for row, adjusted in zip(out, holm([row["p"] for row in out]), strict=True):
            row["p_holm"] = adjusted
        self.paired = out
        return out

    def metrics(self) -> dict[str, float]:
        """Flat aggregates: report/<method>/<swept>_<value>/success_{mean,ci_low,ci_high,std}
        (MLflow metric names allow letters, digits, and _ - . : / and spaces)."""
        out: dict[str, float] = {}
        for row in self.rows:
            prefix = f"report/{_metric_safe(row['method'])}"
            if row["value"] is not None:
                value = row["value"]
                prefix += "/" + _metric_safe(f"{self.swept}_{value}")
            for key in ("mean", "ci_low", "ci_high", "std"):
                out[f"{prefix}/success_{key}"] = row[f"success_{key}"]
            out[f"{prefix}/seeds"] = float(row["seeds"])
        swept = [r for r in self.rows if r["value"] is not None]
        if swept:
            best = max(swept, key=lambda r: r["success_mean"])
            out[_metric_safe(f"report/best/{self.swept}_success_mean")] = best["success_mean"]
        return out

    def best_value(self) -> Any:
        swept = [r for r in self.rows if r["value"] is not None]
        return max(swept, key=lambda r: r["success_mean"])["value"] if swept else None

    def markdown(self, tables: bool = True) -> str:
        # the first column is the runs' series: the method in an ablation, the dataset in
        # a comparison of methods (reproduce.py, main_comparison.py)
        series = "dataset" if self.swept == "method" else "method"
        header = f"| {series} | {self.swept} | seeds | success mean | 95% t-CI | std | per seed |"
        lines = [f"**{self.caption}**", ""] if self.caption else []
        lines += [header, "|---|---|---|---|---|---|---|"]
        for r in self.rows:
            value = "—" if r["value"] is None else r["value"]
            per_seed = ", ".join(
                f"{s}: {x:.2f}" for s, x in zip(r["seed_list"], r["scores"], strict=True)
            )
            interval = (
                "—"
                if math.isnan(r["success_ci_low"])
                else f"[{r['success_ci_low']:.3f}, {r['success_ci_high']:.3f}]"
            )
            std = "—" if math.isnan(r["success_std"]) else f"{r['success_std']:.3f}"
            lines.append(
                f"| {r['method']} | {value} | {r['seeds']} | {r['success_mean']:.3f} | "
                f"{interval} | {std} | {per_seed} |"
            )
        lines += ["", "95% t-CI: Student-t over the seeds (ddof 1), clipped to [0, 1]."]
        if self.excluded:
            left_out = ", ".join(f"{n} {why}" for why, n in self.excluded.items())
            lines += ["", f"Not in the table (no final score): {left_out}."]
        if self.paired:
            lines += self._paired_table()
        if tables:
            lines += self._curve_tables() + self._pair_tables()
        return "\n".join(lines) + "\n"

    def _paired_table(self) -> list[str]:
        against = self.paired[0]["against"]
        lines = [
            "",
            f"Paired against {against} (same seeds, same evaluation episodes; "
            f"difference = row - {against}):",
            "",
            "| series | value | seeds paired | mean difference | 95% t-CI | p (paired t) | "
            "p (Holm) |",
            "|---|---|---|---|---|---|---|",
        ]

        def num(x: float, fmt: str) -> str:
            return "—" if math.isnan(x) else format(x, fmt)

        for r in self.paired:
            interval = (
                "—" if math.isnan(r["ci_low"]) else f"[{r['ci_low']:+.3f}, {r['ci_high']:+.3f}]"
            )
            lines.append(
                f"| {r['series']} | {r['value']} | "
                f"{len(r['seeds'])} | {num(r['mean_difference'], '+.3f')} | {interval} | "
                f"{num(r['p'], '.4f')} | {num(r['p_holm'], '.4f')} |"
            )
        lines += [
            "",
            f"Holm's correction is over the {len(self.paired)} comparisons of this table; "
            "one paired seed has no interval and no test.",
        ]
        return lines

    def _curve_tables(self) -> list[str]:
        """Success against updates, the mean over seeds at each evaluation: one table per
        evaluation schedule (datasets of different lengths have different ones)."""
        runs = {key: [dict(c) for _, c in curves if c] for key, curves in self.curves.items()}
        title = "Success against updates (mean over the seeds that reached each):"
        return self._mean_tables(title, runs, seeds_column=False)

    def _pair_tables(self) -> list[str]:
        """Final success on each test pair, the mean over seeds: one table per set of pairs
        (each dataset has its own)."""
        title = "Final success per test pair (mean over seeds):"
        return self._mean_tables(title, self.per_pair, seeds_column=True)

    def _mean_tables(
        self, title: str, runs: dict[tuple[str, Any], list[dict]], seeds_column: bool
    ) -> list[str]:
        """Markdown tables of the mean over runs of each column, one row per (method,
        value); rows with the same set of columns share a table."""
        by_columns: dict[tuple, list[tuple[tuple[str, Any], list[dict]]]] = {}
        for key, members in runs.items():
            if members:
                columns = tuple(sorted({c for r in members for c in r}))
                by_columns.setdefault(columns, []).append((key, members))
        series = "dataset" if self.swept == "method" else "method"
        lines: list[str] = []
        for columns, groups in by_columns.items():
            head = (
                [series, self.swept] + (["seeds"] if seeds_column else []) + list(map(str, columns))
            )
            lines += ["", title, "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for (method, value), members in groups:
                cells = [method, "—" if value is None else str(value)]
                cells += [str(len(members))] if seeds_column else []
                for column in columns:
                    at = [r[column] for r in members if column in r]
                    cells.append(f"{np.mean(at):.2f}" if at else "—")
                lines.append("| " + " | ".join(cells) + " |")
        return lines

    def arrow_table(self) -> pa.Table:
        return pa.table(
            {
                "method": [r["method"] for r in self.rows],
                "swept": [self.swept] * len(self.rows),
                "value": [None if r["value"] is None else str(r["value"]) for r in self.rows],
                "seeds": [r["seeds"] for r in self.rows],
                "success_mean": [r["success_mean"] for r in self.rows],
                "success_ci_low": [r["success_ci_low"] for r in self.rows],
                "success_ci_high": [r["success_ci_high"] for r in self.rows],
                "success_std": [r["success_std"] for r in self.rows],
                "seed_list": [r["seed_list"] for r in self.rows],
                "scores": [r["scores"] for r in self.rows],
            }
        )

    def write(self, folder: Path | str, name: str = "ablation") -> dict[str, Path]:
        """Write <name>.png, <name>.parquet and <name>.md into folder (atomically each),
        and curves.png (success against updates per method) when the runs have curves."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        paths = {
            "figure": folder / f"{name}.png",
            "parquet": folder / f"{name}.parquet",
            "markdown": folder / f"{name}.md",
        }
        atomic_write(paths["figure"], lambda f: save_png(self.figure(), f))
        atomic_write(paths["parquet"], lambda f: pq.write_table(self.arrow_table(), f))
        atomic_write(paths["markdown"], self.markdown())
        if self.paired:
            paths["paired"] = folder / "paired.json"
            # strict JSON: an interval or a p that one seed cannot give is null, not NaN
            rows = [
                {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()}
                for r in self.paired
            ]
            atomic_write_json(paths["paired"], {"paired": rows})
        if any(curve for runs in self.curves.values() for _, curve in runs):
            paths["curves"] = folder / "curves.png"
            atomic_write(paths["curves"], lambda f: save_png(self.curves_figure(), f))
        return paths

    def curves_figure(self) -> Figure:
        """Success against updates (sweeps.ablation_figures.curves_figure)."""
        return ablation_figures.curves_figure(self)

    def figure(self) -> Figure:
        """Final success against the swept value (sweeps.ablation_figures.figure)."""
        return ablation_figures.figure(self)


def build_report(
    outcomes: list[TrialOutcome], swept: str, excluded: dict[str, int] | None = None
) -> AblationReport:
    """Aggregate outcomes by (method, value); swept values keep their first-seen order.
    `excluded` counts the runs left out, by why; the markdown says so under the table."""
    groups: dict[tuple[str, Any], list[TrialOutcome]] = {}
    for o in outcomes:
        groups.setdefault((o.method, o.value), []).append(o)
    rows, reference = [], None
    for (method, value), members in groups.items():
        members = sorted(members, key=lambda o: o.seed)
        scores = [o.success for o in members]
        lo, hi = t_interval(scores)
        rows.append(
            {
                "method": method,
                "value": value,
                "seeds": len(scores),
                "success_mean": float(np.mean(scores)),
                "success_ci_low": lo,
                "success_ci_high": hi,
                # NaN for one seed, like the interval: one number has no spread
                "success_std": float(np.std(scores, ddof=1)) if len(scores) > 1 else math.nan,
                "seed_list": [o.seed for o in members],
                "scores": scores,
            }
        )
        if value is None:
            reference = method
    # numeric values in order; categorical ones (methods) as the sweep listed them
    first_seen = {o.value: i for i, o in reversed(list(enumerate(outcomes)))}
    rows.sort(key=lambda r: (r["value"] is None, _sort_key(r["value"], first_seen), r["method"]))
    curves: dict[tuple[str, Any], list[tuple[int, tuple]]] = {}
    per_pair: dict[tuple[str, Any], list[dict[str, float]]] = {}
    for o in sorted(outcomes, key=lambda o: o.seed):
        curves.setdefault((o.method, o.value), []).append((o.seed, o.curve))
        if o.per_pair:
            per_pair.setdefault((o.method, o.value), []).append(dict(o.per_pair))
    order = {(r["method"], r["value"]): i for i, r in enumerate(rows)}  # the table's order
    return AblationReport(
        swept=swept,
        rows=rows,
        reference=reference,
        excluded=excluded or {},
        curves=dict(sorted(curves.items(), key=lambda kv: order[kv[0]])),
        per_pair=dict(sorted(per_pair.items(), key=lambda kv: order[kv[0]])),
    )


def _metric_safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_\-.:/ ]", "_", str(text))


def _sort_key(value: Any, first_seen: dict) -> tuple:
    if isinstance(value, int | float):
        return (0, float(value))
    return (1, float(first_seen.get(value, 0)))
