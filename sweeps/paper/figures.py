"""The paper's figures as PNGs from the same reports as the page's tables."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sweeps.paper.manifest import ANT, RVS4
from sweeps.paper.sources import report, row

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
    import matplotlib  # deferred: only drawing figures needs matplotlib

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
