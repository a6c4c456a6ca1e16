"""The four algorithms, one file each: rvs, dt, gcreinsl_rvs, gcreinsl_dt."""

from __future__ import annotations

import torch

from gcrsl.algos.base import Algorithm
from gcrsl.config import TrainConfig
from gcrsl.datasets import Dataset
from gcrsl.labels.labelset import LabelSet


def build_algorithm(
    config: TrainConfig,
    data: Dataset,
    labels: LabelSet | None,
    device: torch.device | str = "cpu",
) -> Algorithm:
    """The algorithm of a resolved config on `device`; GCReinSL algorithms need labels."""
    return _build(config, data, labels).move_to(torch.device(device))


def _build(config: TrainConfig, data: Dataset, labels: LabelSet | None) -> Algorithm:
    from gcrsl.algos.dt import DecisionTransformer
    from gcrsl.algos.gcreinsl_dt import GCReinSLDT
    from gcrsl.algos.gcreinsl_rvs import GCReinSLRvS
    from gcrsl.algos.rvs import RvS

    if config.uses_labels and labels is None:
        raise ValueError(f"{config.algo} needs Q labels")
    if config.algo == "rvs":
        return RvS(config, data)
    if config.algo == "dt":
        return DecisionTransformer(config, data)
    if config.algo == "gcreinsl-rvs":
        return GCReinSLRvS(config, data, labels)
    if config.algo == "gcreinsl-dt":
        return GCReinSLDT(config, data, labels)
    raise ValueError(f"unknown algorithm {config.algo!r}")


__all__ = ["Algorithm", "build_algorithm"]
