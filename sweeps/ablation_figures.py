"""The ablation report's figures: final success against the swept value, and success against
updates per series (sweeps.ablation_report draws them through these)."""

from __future__ import annotations

import textwrap
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from sweeps.ablation_report import AblationReport


def curves_figure(report: AblationReport) -> Figure:
    """Success against updates (log x), one panel per series: each run a thin line, the
    mean over seeds at each evaluation a thick one. The final point is what the table
    reports; the rest says whether that number is a peak, a plateau or a decline."""
    import matplotlib  # deferred: only drawing needs matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(m for m, _ in report.curves))
    fig, axes = plt.subplots(
        1, len(methods), figsize=(5.2 * len(methods), 3.8), squeeze=False,
        constrained_layout=True,
    )  # fmt: skip
    for ax, method in zip(axes[0], methods, strict=True):
        for (m, value), runs in report.curves.items():
            if m != method or not runs:
                continue
            label = method if value is None else str(value)
            steps = sorted({s for _, c in runs for s, _ in c})
            mean = [np.mean([v for _, c in runs for s2, v in c if s2 == s]) for s in steps]
            (line,) = ax.plot(steps, mean, lw=2, label=f"{label} ({len(runs)} seeds)")
            for _, c in runs:
                ax.plot([s for s, _ in c], [v for _, v in c], lw=0.7, alpha=0.35,
                        color=line.get_color())  # fmt: skip
        ax.set_xscale("log")
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("updates")
        ax.set_ylabel("success rate")
        ax.set_title(method)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return fig


def figure(report: AblationReport) -> Figure:
    """Final success against the swept value: each seed a point, each method's mean with its
    95 % t-interval, the reference method's mean and interval drawn across."""
    import matplotlib  # deferred: only drawing needs matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    swept_rows = [r for r in report.rows if r["value"] is not None]
    methods = list(dict.fromkeys(r["method"] for r in swept_rows))
    values = list(dict.fromkeys(r["value"] for r in swept_rows))
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    jitter = np.random.default_rng(0)
    numeric = all(isinstance(v, int | float) for v in values)  # else: no joining lines
    for k, method in enumerate(methods):
        shift = (k - (len(methods) - 1) / 2) * 0.12
        rows = {r["value"]: r for r in swept_rows if r["method"] == method}
        xs = [i + shift for i, v in enumerate(values) if v in rows]
        means = [rows[v]["success_mean"] for v in values if v in rows]
        lo = [rows[v]["success_mean"] - rows[v]["success_ci_low"] for v in values if v in rows]
        hi = [rows[v]["success_ci_high"] - rows[v]["success_mean"] for v in values if v in rows]
        line = ax.errorbar(
            xs,
            means,
            yerr=[lo, hi],
            fmt="o-" if numeric else "o",
            capsize=4,
            lw=1.5,
            label=f"{method} (mean, 95% CI)",
            zorder=3,
        )
        for x, v in zip(xs, [v for v in values if v in rows], strict=True):
            scores = rows[v]["scores"]
            ax.scatter(
                x + jitter.uniform(-0.04, 0.04, len(scores)),
                scores,
                s=14,
                alpha=0.5,
                color=line[0].get_color(),
                zorder=2,
            )
    for r in report.rows:
        if r["value"] is None:
            ax.axhline(
                r["success_mean"],
                ls="--",
                color="gray",
                lw=1.2,
                label=f"{r['method']} (reference, mean)",
            )
            ax.axhspan(r["success_ci_low"], r["success_ci_high"], color="gray", alpha=0.15)
    long_labels = max((len(str(v)) for v in values), default=0) > 8
    ax.set_xticks(
        range(len(values)),
        [str(v) for v in values],
        rotation=30 if long_labels else 0,
        ha="right" if long_labels else "center",
    )
    ax.set_xlim(-0.5, max(len(values), 1) - 0.5)
    ax.set_xlabel(report.swept)
    ax.set_ylabel("success rate (final)")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    n = max((r["seeds"] for r in report.rows), default=0)
    kind = "ablation" if numeric else "comparison"
    smoke = "SMOKE RUN (no effect to read): " if report.caption.startswith("SMOKE") else ""
    ax.set_title(f"{smoke}{report.swept} {kind} ({n} seeds per point)", fontsize=10)
    if report.caption:
        fig.supxlabel(textwrap.fill(report.caption, 120), fontsize=6)
    return fig


def save_png(fig: Figure, f: BinaryIO) -> None:
    """Write `fig` as a PNG into the open file `f` and close it."""
    import matplotlib.pyplot as plt  # deferred: only drawing needs matplotlib

    try:
        fig.savefig(f, dpi=120, format="png")
    finally:
        plt.close(fig)
