"""A label set (fixed goals and their Q labels for every dataset row) and its target transforms.

numpy only: what the algorithms read (gcrsl.batches, gcrsl.algos), apart from how the
labels were estimated (gcrsl.labels.estimate) and stored (gcrsl.labels.cache).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

DESCRIBE_PERCENTILES = (1, 5, 25, 50, 75, 95, 99)  # of log p in LabelSet.describe
CEILING_MARGIN = 0.1  # nats: a label this close to the decoder's peak density is "at the ceiling"


@dataclass
class LabelSet:
    """Fixed goals and their Q labels for every dataset row. G = goal columns: the
    `hindsight_columns` segment relabellings first, then the augmented ones."""

    goal_rows: np.ndarray  # (G, N) int64: row j whose next xy is the goal
    log_density: np.ndarray  # (G, N) float32: log p(g | s, a), metres
    labels: np.ndarray  # (G, N) float32: clipped and standardised log density
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def hindsight_columns(self) -> int:
        return int(self.meta.get("vae", {}).get("goals_per_transition", len(self.goal_rows)))

    @property
    def augmented_columns(self) -> int:
        return len(self.goal_rows) - self.hindsight_columns

    def describe(self) -> dict[str, Any]:
        """What the labels look like, per goal kind ("hindsight": the segment relabellings;
        "augmented": the SGDA/TGDA columns, if any): the count, percentiles of log p(g | s, a)
        (DESCRIBE_PERCENTILES, metres), the share at or below the clip floor, the share
        within CEILING_MARGIN of the decoder's peak density (sets that record it), and the
        range of the training labels (the clamp bounds of `q_condition: clamp`); and what the
        computation cost (its seconds, threads and device)."""
        floor = float(self.meta.get("log_density", {}).get("floor", self.log_density.min()))
        ceiling = self.meta.get("log_density", {}).get("ceiling")
        kinds = {"hindsight": slice(0, self.hindsight_columns)}
        if self.augmented_columns:
            kinds["augmented"] = slice(self.hindsight_columns, None)
        out: dict[str, Any] = {}
        for kind, columns in kinds.items():
            log_p = self.log_density[columns].astype(np.float64).ravel()
            labels = self.labels[columns].ravel()
            out[kind] = {
                "labels": int(log_p.size),
                "log_density_percentiles": {
                    str(q): float(v)
                    for q, v in zip(
                        DESCRIBE_PERCENTILES,
                        np.percentile(log_p, DESCRIBE_PERCENTILES),
                        strict=True,
                    )
                },
                "share_at_floor": float((log_p <= floor).mean()),
                **(
                    {"share_near_ceiling": float((log_p >= ceiling - CEILING_MARGIN).mean())}
                    if ceiling is not None
                    else {}
                ),
                "label_min": float(labels.min()),
                "label_max": float(labels.max()),
            }
        return {
            "key": self.meta.get("key"),
            "dataset": self.meta.get("dataset"),
            "seed": self.meta.get("seed"),
            "augment": self.meta.get("vae", {}).get("augment"),
            "log_density_floor": floor,
            "log_density_ceiling": ceiling,
            "label_min": float(self.labels.min()),
            "label_max": float(self.labels.max()),
            # what computing it cost: {"vae", "labels"} seconds of wall time (the labels
            # this set estimated, not the columns it shares), on how many threads of what
            "seconds": self.meta.get("seconds"),
            "threads": self.meta.get("threads"),
            "device": self.meta.get("device"),
            **out,
        }


def transform_labels(labels: LabelSet, kind: str) -> LabelSet:
    """The label set with the training targets of `label_transform` `kind`:

    - "log": the cached labels, log p clipped below at its 1st percentile and standardised;
    - "density": p = exp(log p) divided by its 99th percentile and clipped to [0, 1], a
      bounded density (the paper's Q is a density, Theorem 3.1); the top 1 % share the
      label 1, so a few sharp peaks do not squeeze every other label towards 0.
    Both are monotone in log p, so the arg-max the expectile loss seeks is the same."""
    if kind == "log":
        return labels
    if kind != "density":
        raise ValueError(f"label_transform={kind!r} is not one of log, density")
    density = np.exp(labels.log_density.astype(np.float64))
    scale = float(np.percentile(density, 99))
    values = np.clip(density / max(scale, 1e-300), 0.0, 1.0).astype(np.float32)
    meta = {**labels.meta, "label_transform": {"kind": kind, "p99_density": scale}}
    return LabelSet(labels.goal_rows, labels.log_density, values, meta)


def q_input_labels(labels: LabelSet, kind: str) -> LabelSet:
    """The label set with the Q targets of `q_input` `kind`, on the same goal table:

    - "label": the labels as they are (GCReinSL);
    - "constant": 0 everywhere, so the actor is RvS/DT on GCReinSL's fixed goal table with
      no information in its Q input (the "same goals, no Q" control);
    - "flag": 1 for a hindsight goal, 0 for an augmented one: a switch with the order that
      hindsight and augmented labels mostly have, and no value in it (the "switch, not
      value" control). The value model fits it with the same expectile loss."""
    if kind == "label":
        return labels
    if kind == "constant":
        values = np.zeros_like(labels.labels)
    elif kind == "flag":
        values = np.zeros_like(labels.labels)
        values[: labels.hindsight_columns] = 1.0
    else:
        raise ValueError(f"q_input={kind!r} is not one of label, constant, flag")
    return LabelSet(labels.goal_rows, labels.log_density, values, {**labels.meta, "q_input": kind})
