"""Q labels: the CVAE estimator, label sets, their identity and their cache.

The public names are re-exported here and imported on first use, so that importing a
light submodule (gcrsl.labels.vae_config, by gcrsl.config) does not import torch-heavy ones.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gcrsl.labels.cache import LabelCache, default_cache_dir
    from gcrsl.labels.estimate import (
        augmented_noise_seed,
        compute_labels,
        estimate_log_density,
    )
    from gcrsl.labels.identity import LABEL_VERSION, dataset_fingerprint, label_key
    from gcrsl.labels.labelset import (
        CEILING_MARGIN,
        LabelSet,
        q_input_labels,
        transform_labels,
    )
    from gcrsl.labels.progress import ColumnProgress, LabelProgress
    from gcrsl.labels.vae import ConditionalVAE, train_vae, vae_stats
    from gcrsl.labels.vae_config import VAEConfig

_SOURCES = {
    "LabelCache": "cache",
    "default_cache_dir": "cache",
    "augmented_noise_seed": "estimate",
    "compute_labels": "estimate",
    "estimate_log_density": "estimate",
    "LABEL_VERSION": "identity",
    "dataset_fingerprint": "identity",
    "label_key": "identity",
    "CEILING_MARGIN": "labelset",
    "LabelSet": "labelset",
    "q_input_labels": "labelset",
    "transform_labels": "labelset",
    "ColumnProgress": "progress",
    "LabelProgress": "progress",
    "ConditionalVAE": "vae",
    "train_vae": "vae",
    "vae_stats": "vae",
    "VAEConfig": "vae_config",
}
__all__ = [
    "CEILING_MARGIN",
    "LABEL_VERSION",
    "ColumnProgress",
    "ConditionalVAE",
    "LabelCache",
    "LabelProgress",
    "LabelSet",
    "VAEConfig",
    "augmented_noise_seed",
    "compute_labels",
    "dataset_fingerprint",
    "default_cache_dir",
    "estimate_log_density",
    "label_key",
    "q_input_labels",
    "train_vae",
    "transform_labels",
    "vae_stats",
]


def __getattr__(name: str) -> Any:
    if name not in _SOURCES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_SOURCES[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
